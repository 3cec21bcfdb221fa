// calibrate_log (calibrate.hpp): its own file, so that calibrate.o needs no log reader (the
// fuzz targets of the Makefile link calibrate.o without them).
#include "pipeline/calibrate.hpp"

namespace ironcal::app {

CalibrationResult calibrate_log(const std::string& path, LogOptions log_opt, CalibrateOptions opt) {
  opt.window = log_opt.window;
  log_opt.check_window = log_opt.window;  // the rate is judged where the calibration looks
  log_opt.window.reset();
  log_opt.read_ground_truth = opt.attitude_source == AttitudeSource::GroundTruth;
  return calibrate(read_log(path, log_opt), opt);
}

}  // namespace ironcal::app
