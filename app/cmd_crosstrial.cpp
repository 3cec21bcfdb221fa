// `ironcal crosstrial LOG[@FROM[:TO]] LOG... [--distortion default|none] [--json OUT.json]`: each log's
// calibration applied to every other log, heading against its ground truth relative to the
// factory calibration (docs/accuracy.md, "Cross-trial").
#include "calibrate_flags.hpp"
#include "commands.hpp"
#include "io/files.hpp"
#include "log_flags.hpp"
#include "sim/cross_trial.hpp"

#include <algorithm>
#include <filesystem>
#include <iostream>

namespace ironcal::cli {

using namespace ironcal::app;

namespace {

/// "path@FROM[:TO]" (s): the magnetometer window of that log; a plain path: the flags' --from/--to.
CrossTrialLog read_spec(const std::string& spec, const LogFlags& flags) {
  std::string path = spec;
  std::optional<TimeWindow> window = time_window(flags.from, flags.to);
  const std::size_t at = spec.rfind('@');
  if (at != std::string::npos && !std::filesystem::exists(spec)) {
    path = spec.substr(0, at);
    const std::string range = spec.substr(at + 1);
    const std::size_t colon = range.find(':');
    try {
      std::size_t used = 0;
      TimeWindow w;
      if (colon != 0) w.from = std::stod(range.substr(0, colon), &used);
      if (colon != 0 && used != range.substr(0, colon).size()) throw std::invalid_argument("from");
      if (colon != std::string::npos) w.to = std::stod(range.substr(colon + 1), &used);
      if (colon != std::string::npos && used != range.size() - colon - 1) throw std::invalid_argument("to");
      window = w;
    } catch (const std::exception&) {
      throw InputError(spec + ": expected LOG@FROM[:TO] with FROM and TO in seconds");
    }
  }
  LogOptions lo = flags.options();
  lo.window.reset();  // the whole log, so the attitude runs from its first rest
  CrossTrialLog l;
  l.name = std::filesystem::path(path).filename().string();
  l.log = read_log(path, lo);
  l.window = window;
  return l;
}

/// Each log named by its file name up to the first '_' ("01" of 01_slow_rotation.csv) where
/// those are distinct, else by its file name.
void short_names(std::vector<CrossTrialLog>& logs) {
  std::vector<std::string> names;
  for (const CrossTrialLog& l : logs) names.push_back(l.name.substr(0, l.name.find('_')));
  std::vector<std::string> sorted = names;
  std::sort(sorted.begin(), sorted.end());
  if (std::adjacent_find(sorted.begin(), sorted.end()) != sorted.end()) return;
  for (std::size_t i = 0; i < logs.size(); ++i) logs[i].name = names[i];
}

}  // namespace

void add_crosstrial(CLI::App& app, Runner& run) {
  auto* cmd = app.add_subcommand("crosstrial",
                                 "each log's calibration applied to the other logs, heading vs their ground truth, × factory");
  struct Args {
    std::vector<std::string> logs;
    std::string distortion = "default", json, unused_output;
    double table_field = 14.6, table_inclination = 70;
    LogFlags flags;
    CalibrateFlags cal;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("logs", a->logs, "logs with ground truth (gt_q*), LOG@FROM[:TO] for a window of one")->required()->expected(2, -1);
  cmd->add_option("--distortion", a->distortion,
                  "default: inject tests/test_broad.cpp's distortion (b in µT) into every log | none: inject nothing, "
                  "the logs as they are (the factory calibration is then the identity)")
      ->capture_default_str()->check(CLI::IsMember({"default", "none"}));
  cmd->add_option("--json", a->json, "also write the table as JSON to this file");
  cmd->add_option("--table-field", a->table_field, "horizontal field of the rotation-table test, log units")->capture_default_str();
  cmd->add_option("--table-inclination", a->table_inclination, "inclination of the rotation-table test, deg")->capture_default_str();
  a->flags.add_to(cmd);
  a->cal.add_to(cmd, a->unused_output);
  cmd->remove_option(cmd->get_option("--output"));  // calibrate's flags, without its output
  cmd->callback([&run, a] {
    run = [a] {
      CrossTrialOptions opt;
      opt.calibrate = a->cal.options();
      if (a->distortion == "none") opt.distortion = InjectedDistortion{};
      else opt.distortion = default_test_distortion();
      opt.table_horizontal_field = a->table_field;
      opt.table_inclination = deg2rad(a->table_inclination);
      std::vector<CrossTrialLog> logs;
      for (const std::string& spec : a->logs) {
        CrossTrialLog l = read_spec(spec, a->flags);
        l.log = with_distortion(std::move(l.log), opt.distortion);
        logs.push_back(std::move(l));
      }
      short_names(logs);
      const CrossTrialTable t = cross_trial(logs, opt);
      std::cout << format_cross_trial(t);
      std::vector<std::string> inputs;
      for (const CrossTrialLog& l : logs) inputs.push_back(l.log.path);
      if (!a->json.empty()) write_file_atomic(a->json, cross_trial_json(t), inputs);
    };
  });
}

}  // namespace ironcal::cli
