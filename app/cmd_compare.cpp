// `ironcal compare LOG [--truth TRUTH.json] [--json]`: every method on one log, one table.
#include "calibrate_flags.hpp"
#include "commands.hpp"
#include "io/files.hpp"
#include "ironcal/distortion.hpp"
#include "log_flags.hpp"
#include "pipeline/calibrate.hpp"
#include "pipeline/compass_agreement.hpp"
#include "pipeline/current_comp.hpp"
#include "report/html_report.hpp"
#include "report/report.hpp"
#include "report/report_data.hpp"
#include "sim/evaluate.hpp"
#include "sim/quality.hpp"
#include "util/errors.hpp"

#include <nlohmann/json.hpp>
#include <cstdio>
#include <iostream>
#include <optional>
#include <utility>
#include <vector>

namespace ironcal::cli {

using namespace ironcal::app;

namespace {

/// The field S applies to: without the battery current's where the calibration estimated it.
Log field_of(const Log& log, const CalibrationResult& r) {
  return r.current ? without_current_field(log, r.current->per_ampere) : log;
}

/// The log's magnetometer replaced, for one row's scoring, by the samples the row scores: those
/// inside --from/--to, read when they were measured (field_for_calibration's time offset). The
/// rest of the log is not copied; the samples come back when the scope ends.
class ScoredMagnetometer {
 public:
  ScoredMagnetometer(Log& log, const std::optional<TimeWindow>& window, double time_offset_s) : log_(log) {
    if (!window && time_offset_s == 0) return;
    std::vector<MagSample> mag;
    mag.reserve(log.mag.size());
    for (const MagSample& m : log.mag)
      if (!window || window->contains(m.t)) mag.push_back({m.t - time_offset_s, m.mag, m.line});
    kept_ = std::exchange(log.mag, std::move(mag));
  }
  ~ScoredMagnetometer() {
    if (kept_) log_.mag = std::move(*kept_);
  }
  ScoredMagnetometer(const ScoredMagnetometer&) = delete;
  ScoredMagnetometer& operator=(const ScoredMagnetometer&) = delete;

 private:
  Log& log_;
  std::optional<std::vector<MagSample>> kept_;
};

/// The compasses of a log with several: each other instance against the one compared, as logged
/// and through the default method's calibration of each (`refined` of the first, when it has one).
std::vector<CompassAgreement> compare_compasses(const std::string& path, const LogOptions& log_opt, const Log& log,
                                                const std::optional<CalibrationResult>& refined,
                                                const CalibrateOptions& opt, std::string& table) {
  const std::vector<Log> others = other_magnetometer_logs(path, log_opt, log);
  if (others.empty()) return {};
  const Eigen::Vector3d fwd = parse_forward(log.reading.forward);
  std::vector<CompassAgreement> all = compasses_as_logged(log, others, fwd);
  for (const Log& o : others) {
    if (!refined) break;
    try {
      const CalibrationResult r = calibrate(o, opt);
      all.push_back(compass_agreement(field_of(log, *refined), field_of(o, r), refined->S, r.S, fwd, true));
    } catch (const std::runtime_error& e) {  // DegenerateData or InputError: a row, not the end
      table += "compass instance " + std::to_string(o.mag_instance) + ": cannot calibrate: " + e.what() + "\n";
    }
  }
  table += "compasses (tilt-compensated heading, each against instance " + std::to_string(log.mag_instance) +
           "; calibrated: refined):\n";
  for (const CompassAgreement& c : all) table += "  " + format_compass_agreement(c) + "\n";
  return all;
}

}  // namespace

void add_compare(CLI::App& app, Runner& run) {
  auto* cmd = app.add_subcommand("compare", "run every method on one log and compare their heading errors and, from the log alone, their quality");
  struct Args {
    std::string log, truth, html;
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
  cmd->add_option("--html", a->html, "also write the methods side by side as an HTML page (docs/report.md)");
  a->flags.add_to(cmd);
  cmd->callback([&run, a] {
    run = [a] {
      // --from/--to as in calibrate: the whole log carries the attitude, the window's
      // magnetometer samples are calibrated and scored.
      LogOptions log_opt = a->flags.options();
      const std::optional<TimeWindow> window = log_opt.window;
      check_time_window(window);
      log_opt.check_window = window;  // the rate is judged in the window
      log_opt.window.reset();
      Log log = read_log(a->log, log_opt);  // its magnetometer stands in for a row's scored samples (ScoredMagnetometer)
      a->flags.print(log.warnings, log.notes);
      // Every row scores the samples the HTML page draws and measures (report_stride: every k-th
      // above RefinedOptions::thin_above, as the calibration thins them).
      QualityParams quality;
      quality.mag_stride = report_stride(log);
      std::optional<SimTruth> truth;
      if (!a->truth.empty()) truth = truth_from_json(read_file(a->truth), a->truth);
      const bool log_truth = !truth && log.truth.size() >= 2;  // the log's gt_q* columns
      nlohmann::json out = nlohmann::json::object();
      std::string table = truth       ? "method       tilt0 max/std   tilt30 max/std   tilt60 max/std"
                          : log_truth ? "method         RMS      p95      max"
                                      : "method    ";
      table += quality_header() + "   (|m| spread in %, the rest deg; true error against " +
               (truth ? "--truth" : log_truth ? "the log's ground truth" : "nothing: no ground truth") + ")\n";
      std::vector<std::pair<std::string, LogQuality>> rows;
      std::vector<ComparedMethod> side_by_side;
      auto add_row = [&](const std::string& name, const Eigen::Matrix<double, 3, 4>& S, const HeadingPrediction& pred,
                         double time_offset_s) {
        const ScoredMagnetometer scored(log, window, time_offset_s);
        const Log& scored_at = log;
        char line[200];
        if (truth) {
          const HeadingTest t = heading_test(S, *truth);
          std::snprintf(line, sizeof line, "%-10s %7.3f/%-7.3f  %7.3f/%-7.3f  %7.3f/%-7.3f", name.c_str(), t.tilts[0].max_abs_deg,
                        t.tilts[0].std_deg, t.tilts[1].max_abs_deg, t.tilts[1].std_deg, t.tilts[2].max_abs_deg, t.tilts[2].std_deg);
          for (const TiltResult& r : t.tilts)
            out[name][std::to_string(static_cast<int>(r.tilt_deg))] = {{"max_deg", r.max_abs_deg}, {"std_deg", r.std_deg}, {"rms_deg", r.rms_deg}};
        } else if (log_truth) {
          const GroundTruthEvaluation g = evaluate_against_ground_truth(S, scored_at, quality.mag_stride);
          std::snprintf(line, sizeof line, "%-10s %7.3f  %7.3f  %7.3f", name.c_str(), g.rms_deg, g.p95_deg, g.max_deg);
          out[name] = {{"rms_deg", g.rms_deg}, {"p95_deg", g.p95_deg}, {"max_deg", g.max_deg}, {"samples", g.samples}};
        } else {
          std::snprintf(line, sizeof line, "%-10s", name.c_str());
        }
        const LogQuality q = evaluate_log_quality(S, scored_at, quality);
        out[name]["quality"] = quality_json(q, pred);
        table += line + format_quality(q, pred) + "\n";
        rows.emplace_back(name, q);
      };
      add_row("none", identity_calibration<double>(), HeadingPrediction{}, 0.0);
      std::optional<CalibrationResult> refined;
      CalibrateOptions refined_opt;
      for (Method m : {Method::Refined, Method::Ekf14, Method::Kf12, Method::Ellipsoid, Method::Sphere}) {
        CalibrateOptions opt;
        opt.method = m;
        opt.window = window;
        opt.forward_from_log = true;
        opt.accept_poor = true;  // a poor method is a row with its predicted error, not a refusal
        if (!std::isnan(a->inclination)) opt.inclination = deg2rad(a->inclination);
        if (!std::isnan(a->heading0)) opt.heading0 = deg2rad(a->heading0);
        try {
          const CalibrationResult r = calibrate(log, opt);
          if (m == Method::Refined) refined = r, refined_opt = opt;
          add_row(to_string(m), r.S, r.prediction, r.magnetometer_time_offset_s.value_or(0));
          side_by_side.push_back({to_string(m), r, "", rows.back().second});
        } catch (const DegenerateData& e) {  // one method's failure is a row, not the end
          table += std::string(to_string(m)) + "  cannot calibrate: " + e.what() + "\n";
          out[to_string(m)] = {{"error", e.what()}};
          side_by_side.push_back({to_string(m), std::nullopt, e.what(), LogQuality{}});
        }
      }
      const std::vector<CompassAgreement> compasses = compare_compasses(a->log, log_opt, log, refined, refined_opt, table);
      if (!compasses.empty()) out["compasses"] = compass_agreement_json(compasses);
      const Verdict v = favoured_method(rows);
      if (v.index >= 0) {
        table += "favoured: " + rows[v.index].first + ": " + v.reason + "\n";
        out["favoured"] = {{"method", rows[v.index].first}, {"reason", v.reason}};
      }
      if (!a->html.empty()) {
        const std::string favoured = v.index >= 0 ? rows[v.index].first + ": " + v.reason : "";
        write_file_atomic(a->html, html_compare(log, side_by_side, favoured), {a->log, a->truth});
      }
      std::cout << (a->json ? out.dump(2) + "\n" : table);
    };
  });
}

}  // namespace ironcal::cli
