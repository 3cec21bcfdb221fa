// `ironcal report LOG [--cal CAL] -o report.html`: the calibration of a log as one self-contained
// HTML page (src/sim/html_report.hpp, docs/report.md). Without --cal it calibrates first, with
// calibrate's flags; with --cal it shows that calibration file on the log.
#include "calibrate.hpp"
#include "calibrate_flags.hpp"
#include "calibration_json.hpp"
#include "commands.hpp"
#include "io_util.hpp"
#include "log_flags.hpp"
#include "sim/html_report.hpp"

#include <iostream>

namespace ironcal::cli {

using namespace ironcal::app;

void add_report(CLI::App& app, Runner& run) {
  auto* cmd = app.add_subcommand("report", "an HTML report of a calibration on its log: samples, field, dip, heading, numbers");
  struct Args {
    std::string log, out, cal;
    int max_points = ReportOptions{}.max_points_per_plot;
    CalibrateFlags flags;
    LogFlags log_flags;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("log", a->log, "log (CSV, ULog, DataFlash)")->required();
  cmd->add_option("--cal", a->cal, "calibration JSON to show (default: calibrate the log with the flags below)");
  cmd->add_option("--max-points", a->max_points, "points drawn per plot at most (the display only)")
      ->capture_default_str()->check(CLI::PositiveNumber);
  a->flags.add_to(cmd, a->out);
  cmd->get_option("-o")->description("HTML file to write ('-' for stdout)");
  a->log_flags.add_to(cmd);
  cmd->callback([&run, a] {
    run = [a] {
      const CalibrateOptions opt = a->flags.options();
      ReportOptions ropt;
      ropt.max_points_per_plot = a->max_points;
      ropt.attitude = opt.attitude;
      ropt.calibrated_on = opt.attitude_source;
      std::string html;
      if (a->cal.empty()) {
        const CalibrationResult r = calibrate_log(a->log, a->log_flags.options(), opt);
        LogOptions whole = a->log_flags.options();  // the attitude integrates from the log's start
        whole.from = -1e300, whole.to = 1e300;
        Log log = read_log(a->log, whole);
        if (r.current) log = without_current_field(log, r.current->per_ampere);
        html = html_report(log, r, ropt);
        for (const std::string& w : r.warnings) std::cerr << "ironcal: warning: " << w << "\n";
      } else {
        const std::string text = read_file(a->cal);
        const CalibrationResult r = result_from_calibration_json(text, a->cal);
        LogOptions whole = a->log_flags.options();
        whole.from = -1e300, whole.to = 1e300;
        const Log log = field_for_calibration(calibration_from_json(text, a->cal), read_log(a->log, whole));
        html = html_report(log, r, ropt);
      }
      write_file_atomic(a->out, html, {a->log, a->cal});
    };
  });
}

}  // namespace ironcal::cli
