// report_log, report_log_with_calibration (html_report.hpp): the log read and calibrated as
// `calibrate` does, then drawn whole, so the CLI and any other front end give one page.
#include "io/calibration_json.hpp"
#include "io/files.hpp"
#include "pipeline/current_comp.hpp"
#include "sim/html_report.hpp"

namespace ironcal::app {

namespace {

/// The whole log: the attitude is integrated from its start, whatever --from/--to chose.
Log read_whole_log(const std::string& path, LogOptions o) {
  o.window.reset();
  return read_log(path, o);
}

}  // namespace

LogReport report_log(const std::string& path, const LogOptions& log_opt, const CalibrateOptions& opt, ReportOptions ropt) {
  LogReport out;
  out.calibration = calibrate_log(path, log_opt, opt);
  Log log = read_whole_log(path, log_opt);
  if (out.calibration.current) log = without_current_field(log, out.calibration.current->per_ampere);
  log = with_magnetometer_time_offset(std::move(log), out.calibration.magnetometer_time_offset_s.value_or(0));
  ropt.attitude = opt.attitude;
  ropt.calibrated_on = opt.attitude_source;
  out.html = html_report(log, out.calibration, ropt);
  return out;
}

LogReport report_log_with_calibration(const std::string& path, const LogOptions& log_opt, const std::string& cal_path,
                                      const ReportOptions& ropt) {
  const std::string text = read_file(cal_path);
  LogReport out;
  out.calibration = result_from_calibration_json(text, cal_path);
  const Log log = field_for_calibration(calibration_from_json(text, cal_path), read_whole_log(path, log_opt));
  out.html = html_report(log, out.calibration, ropt);
  return out;
}

}  // namespace ironcal::app
