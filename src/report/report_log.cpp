// report_log, report_log_with_calibration (html_report.hpp): the log read and calibrated as
// `calibrate` does, then drawn whole, so the CLI and any other front end give one page.
#include "io/calibration_json.hpp"
#include "io/files.hpp"
#include "pipeline/current_comp.hpp"
#include "report/html_report.hpp"
#include "util/errors.hpp"

namespace ironcal::app {

namespace {

/// The whole log: the attitude is integrated from its start, whatever --from/--to chose.
Log read_whole_log(const std::string& path, LogOptions o) {
  o.window.reset();
  return read_log(path, o);
}

/// The whole log as the calibration's S expects it, read as any consumer of the calibration file
/// (apply, evaluate) reads it: the report's one place that applies a calibration to a log.
Log log_for_calibration(const std::string& path, const LogOptions& log_opt, const CalibrationFile& cal) {
  return field_for_calibration(cal, read_whole_log(path, log_opt));
}

}  // namespace

LogReport report_log(const std::string& path, const LogOptions& log_opt, const CalibrateOptions& opt, ReportOptions ropt) {
  LogReport out;
  ropt.attitude = opt.attitude;
  ropt.calibrated_on = opt.attitude_source;
  // calibrate_log's reading, once: the ground truth, which calibrate does not use unless it is
  // the attitude, stays in for the page.
  LogOptions read_opt = log_opt;
  read_opt.check_window = log_opt.window;  // the rate is judged where the calibration looks
  read_opt.window.reset();
  read_opt.read_ground_truth = read_opt.read_ground_truth || opt.attitude_source == AttitudeSource::GroundTruth;
  CalibrateOptions window_opt = opt;
  window_opt.window = log_opt.window;
  Log log;
  try {
    log = read_log(path, read_opt);
    out.calibration = calibrate(log, window_opt);
  } catch (const DegenerateData& e) {
    out.refusal = e.what();
    read_opt.keep_degenerate = true;  // a refusal found while reading: the log as read all the same
    Log refused = read_log(path, read_opt);
    if (opt.forward_from_log) ropt.attitude.forward_body = parse_forward(refused.reading.forward);
    out.html = html_refused_report(refused, out.refusal, ropt);
    return out;
  }
  ropt.attitude.forward_body = parse_forward(out.calibration.reading.forward);  // the axis calibrate used
  const std::string& chosen = out.calibration.attitude_source.chosen;  // what Auto resolved to
  if (chosen == "gyro") ropt.calibrated_on = AttitudeSource::Strapdown;
  if (chosen == "log") ropt.calibrated_on = AttitudeSource::FlightController;
  const CalibrationFile cal = calibration_from_json(calibration_to_json(out.calibration), path);
  out.html = html_report(field_for_calibration(cal, std::move(log)), out.calibration, ropt);
  return out;
}

LogReport report_log_with_calibration(const std::string& path, const LogOptions& log_opt, const std::string& cal_path,
                                      const ReportOptions& ropt) {
  const std::string text = read_file(cal_path);
  LogReport out;
  out.calibration = result_from_calibration_json(text, cal_path);
  out.html = html_report(log_for_calibration(path, log_opt, calibration_from_json(text, cal_path)), out.calibration, ropt);
  return out;
}

}  // namespace ironcal::app
