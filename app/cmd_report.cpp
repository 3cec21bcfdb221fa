// `ironcal report LOG [--cal CAL] -o report.html`: the calibration of a log as one self-contained
// HTML page (src/report/html_report.hpp, docs/report.md). Without --cal it calibrates first, with
// calibrate's flags (a log it refuses gets the page of its motion and the reason, and exit 3);
// with --cal it shows that calibration file on the log.
#include "calibrate_flags.hpp"
#include "commands.hpp"
#include "io/calibration_json.hpp"
#include "io/files.hpp"
#include "log_flags.hpp"
#include "report/html_report.hpp"
#include "util/errors.hpp"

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
      // --cal: the log read as that calibration's was, unless a flag says otherwise.
      std::optional<CalibrationFile> cal;
      if (!a->cal.empty()) cal = read_calibration(a->cal);
      if (cal && cal->reading && a->flags.forward.empty()) ropt.attitude.forward_body = parse_forward(cal->reading->forward);
      const LogReport r = !cal ? report_log(a->log, a->log_flags.options(), opt, ropt)
                               : report_log_with_calibration(a->log, a->log_flags.options_for(*cal), a->cal, ropt);
      write_file_atomic(a->out, r.html, {a->log, a->cal});
      if (!r.refusal.empty()) throw DegenerateData(r.refusal);  // the page shows why: exit 3 all the same
      if (!cal) a->log_flags.print(r.calibration.warnings, r.calibration.notes);
    };
  });
}

}  // namespace ironcal::cli
