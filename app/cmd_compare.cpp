// `ironcal compare LOG [--truth TRUTH.json] [--json]`: every method on one log, one table.
#include "calibrate.hpp"
#include "commands.hpp"
#include "evaluate.hpp"
#include "io_util.hpp"
#include "ironcal/distortion.hpp"
#include "log_flags.hpp"

#include <nlohmann/json.hpp>
#include <cstdio>
#include <iostream>

namespace ironcal::cli {

using namespace ironcal::app;

void add_compare(CLI::App& app, Runner& run) {
  auto* cmd = app.add_subcommand("compare", "run every method on one log and compare their heading errors");
  struct Args {
    std::string log, truth;
    bool json = false;
    double inclination = NAN, heading0 = NAN;
    LogFlags flags;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("log", a->log, "log CSV")->required();
  cmd->add_option("--truth", a->truth, "truth JSON of a simulation (else the log's gt_q* columns are used)");
  cmd->add_option("--inclination", a->inclination, "guess of the inclination, deg, for the methods that take one");
  cmd->add_option("--heading0", a->heading0, "guess of the initial heading, deg");
  cmd->add_flag("--json", a->json, "print JSON instead of a table");
  a->flags.add_to(cmd);
  cmd->callback([&run, a] {
    run = [a] {
      const Log log = read_log(a->log, a->flags.options());
      std::optional<SimTruth> truth;
      if (!a->truth.empty()) truth = truth_from_json(read_file(a->truth), a->truth);
      nlohmann::json out = nlohmann::json::object();
      std::string table = truth ? "method      tilt0 max/std     tilt30 max/std    tilt60 max/std   (deg)\n"
                                : "method      RMS      p95      max     (deg, against the log's ground truth)\n";
      auto add_row = [&](const std::string& name, const Eigen::Matrix<double, 3, 4>& S) {
        char line[200];
        if (truth) {
          const HeadingTest t = heading_test(S, *truth);
          std::snprintf(line, sizeof line, "%-10s %7.3f/%-7.3f  %7.3f/%-7.3f  %7.3f/%-7.3f\n", name.c_str(), t.tilts[0].max_abs_deg,
                        t.tilts[0].std_deg, t.tilts[1].max_abs_deg, t.tilts[1].std_deg, t.tilts[2].max_abs_deg, t.tilts[2].std_deg);
          for (const TiltResult& r : t.tilts)
            out[name][std::to_string(static_cast<int>(r.tilt_deg))] = {{"max_deg", r.max_abs_deg}, {"std_deg", r.std_deg}, {"rms_deg", r.rms_deg}};
        } else {
          const GroundTruthEvaluation g = evaluate_against_ground_truth(S, log);
          std::snprintf(line, sizeof line, "%-10s %7.3f  %7.3f  %7.3f\n", name.c_str(), g.rms_deg, g.p95_deg, g.max_deg);
          out[name] = {{"rms_deg", g.rms_deg}, {"p95_deg", g.p95_deg}, {"max_deg", g.max_deg}, {"samples", g.samples}};
        }
        table += line;
      };
      add_row("none", identity_calibration<double>());
      for (Method m : {Method::Refined, Method::Ekf14, Method::Kf12, Method::Ellipsoid, Method::Sphere}) {
        CalibrateOptions opt;
        opt.method = m;
        if (!std::isnan(a->inclination)) opt.inclination_deg = a->inclination;
        if (!std::isnan(a->heading0)) opt.heading0_deg = a->heading0;
        try {
          add_row(to_string(m), calibrate(log, opt).S);
        } catch (const DegenerateData& e) {  // one method's failure is a row, not the end
          table += std::string(to_string(m)) + "  cannot calibrate: " + e.what() + "\n";
          out[to_string(m)] = {{"error", e.what()}};
        }
      }
      std::cout << (a->json ? out.dump(2) + "\n" : table);
    };
  });
}

}  // namespace ironcal::cli
