// calibrate_log (calibrate.hpp): its own file, so that calibrate.o needs no log reader (the
// fuzz targets of the Makefile link calibrate.o without them).
#include "pipeline/calibrate.hpp"

#include "util/errors.hpp"

#include <utility>

namespace ironcal::app {

namespace {
// What calibrate_log reads: the whole log (the window goes to the calibration), ground truth only
// where the attitude comes from it.
LogOptions whole_log(LogOptions log_opt, CalibrateOptions& opt) {
  opt.window = log_opt.window;
  log_opt.check_window = log_opt.window;  // the rate is judged where the calibration looks
  log_opt.window.reset();
  log_opt.read_ground_truth = opt.attitude_source == AttitudeSource::GroundTruth;
  return log_opt;
}
}  // namespace

CalibrationResult calibrate_log(const std::string& path, LogOptions log_opt, CalibrateOptions opt) {
  log_opt = whole_log(std::move(log_opt), opt);
  return calibrate(read_log(path, log_opt), opt);
}

std::vector<InstanceCalibration> calibrate_log_instances(const std::string& path, LogOptions log_opt,
                                                         const CalibrateOptions& opt_in) {
  CalibrateOptions opt = opt_in;
  log_opt = whole_log(std::move(log_opt), opt);
  log_opt.mag_instance = -1;
  log_opt.keep_degenerate = true;  // a first instance empty or too short must not hide the others
  Log first = read_log(path, log_opt);
  if (first.mag_instances.empty())
    throw InputError(path + ": --mag all: this log has one magnetometer stream (a log CSV); leave --mag out");
  log_opt.keep_degenerate = false;
  std::vector<InstanceCalibration> out;
  for (const int i : first.mag_instances) {
    InstanceCalibration c;
    c.instance = i;
    try {
      if (i == first.mag_instance && first.refusal.empty()) {
        c.result = calibrate(first, opt);
      } else {
        LogOptions one = log_opt;
        one.mag_instance = i;
        c.result = calibrate(read_log(path, one), opt);
      }
    } catch (const DegenerateData& e) {
      c.error = e.what();
      c.degenerate = true;
    } catch (const InputError& e) {
      c.error = e.what();
    }
    out.push_back(std::move(c));
  }
  return out;
}

}  // namespace ironcal::app
