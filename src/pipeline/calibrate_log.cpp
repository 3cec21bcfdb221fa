// calibrate_log (calibrate.hpp): its own file, so that calibrate.o needs no log reader (the
// fuzz targets of the Makefile link calibrate.o without them).
#include "pipeline/calibrate.hpp"

#include "util/errors.hpp"

#include <optional>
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

// ψ0 belongs to the attitude (one IMU, one field), not to a compass: a compass other than the
// log's default one is calibrated with the default one's ψ0 (refined, no --heading0 given), so that
// in a level flight, where S's rotation about the vertical trades against ψ0, the compasses agree.
bool shares_heading0(const CalibrateOptions& opt) { return opt.method == Method::Refined && !opt.heading0; }

void share_heading0(const CalibrationResult& ref, int instance, CalibrateOptions& opt) {
  if (!shares_heading0(opt) || !ref.heading0_sigma) return;
  opt.shared_heading0 = CalibrateOptions::SharedHeading0{ref.heading0, *ref.heading0_sigma, instance, ref.attitude_source.chosen};
}

// The calibration with the shared ψ0, or without it where the attitude was chosen otherwise than
// the default compass's (ψ0 is then another frame's heading).
CalibrationResult calibrate_sharing(const Log& log, CalibrateOptions opt) {
  CalibrationResult r = calibrate(log, opt);
  if (opt.shared_heading0 && r.attitude_source.chosen != opt.shared_heading0->attitude) {
    opt.shared_heading0.reset();
    r = calibrate(log, opt);
  }
  return r;
}
}  // namespace

CalibrationResult calibrate_log(const std::string& path, LogOptions log_opt, CalibrateOptions opt) {
  log_opt = whole_log(std::move(log_opt), opt);
  Log log = read_log(path, log_opt);
  if (shares_heading0(opt) && log_opt.mag_instance >= 0 && log.mag_instances.size() > 1) {
    LogOptions default_opt = log_opt;
    default_opt.mag_instance = -1;
    try {
      const Log ref = read_log(path, default_opt);
      if (ref.mag_instance != log.mag_instance) share_heading0(calibrate(ref, opt), ref.mag_instance, opt);
    } catch (const DegenerateData&) {  // the default compass cannot be calibrated: this one stands alone
    } catch (const InputError&) {
    }
  }
  return calibrate_sharing(log, opt);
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
  std::optional<CalibrationResult> default_result;  // the default compass first: the others share its ψ0
  std::optional<std::string> default_error;
  bool default_degenerate = false;
  if (first.refusal.empty()) {
    try {
      default_result = calibrate(first, opt);
    } catch (const DegenerateData& e) {
      default_error = e.what(), default_degenerate = true;
    } catch (const InputError& e) {
      default_error = e.what();
    }
  }
  CalibrateOptions others = opt;
  if (default_result) share_heading0(*default_result, first.mag_instance, others);
  for (const int i : first.mag_instances) {
    InstanceCalibration c;
    c.instance = i;
    try {
      if (i == first.mag_instance && first.refusal.empty()) {
        if (default_error) {
          c.error = *default_error;
          c.degenerate = default_degenerate;
        } else {
          c.result = *default_result;
        }
      } else {
        LogOptions one = log_opt;
        one.mag_instance = i;
        c.result = calibrate_sharing(read_log(path, one), others);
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
