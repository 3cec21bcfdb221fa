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
  // calibrate_log's reading, once: the ground truth, which calibrate does not use unless it is
  // the attitude, stays in for the page.
  LogOptions read_opt = log_opt;
  read_opt.read_ground_truth = read_opt.read_ground_truth || opt.attitude_source == AttitudeSource::GroundTruth;
  Log log = read_whole_log(path, read_opt);
  CalibrateOptions window_opt = opt;
  window_opt.window = log_opt.window;
  LogReport out;
  out.calibration = calibrate(log, window_opt);
  if (out.calibration.current) log = without_current_field(log, out.calibration.current->per_ampere);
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
