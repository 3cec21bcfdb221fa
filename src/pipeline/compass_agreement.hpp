// How well two compasses of one log agree: the tilt-compensated heading of each, as logged or
// through its calibration, compared sample by sample (`info` and `compare` on a log with several
// magnetometer instances).
#pragma once

#include "io/log.hpp"
#include "io/log_csv.hpp"

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <limits>
#include <string>
#include <vector>

namespace ironcal::app {

struct CompassAgreement {
  int a = -1, b = -1;   ///< the instances compared (Log::mag_instance)
  bool calibrated = false;  ///< through each compass's calibration, else as logged
  long samples = 0;     ///< samples of `a` with a sample of `b` within 0.1 s
  double mean_deg = std::numeric_limits<double>::quiet_NaN();  ///< mean of heading(a) − heading(b), wrapped
  double rms_deg = std::numeric_limits<double>::quiet_NaN();   ///< RMS of that difference
};

/// heading(a) − heading(b) over the samples of `a`: each compass's field through its S (the
/// identity calibration: as logged), roll and pitch from the nearest accelerometer sample of `a`,
/// the forward axis `forward_body`; b's nearest sample within 0.1 s stands for it. Both logs
/// share the IMU (two instances of one log).
CompassAgreement compass_agreement(const Log& a, const Log& b, const Eigen::Matrix<double, 3, 4>& Sa,
                                   const Eigen::Matrix<double, 3, 4>& Sb, const Eigen::Vector3d& forward_body,
                                   bool calibrated);

/// The log at `path` read once per magnetometer instance in `read`.mag_instances other than the
/// one `read` holds, with `opt` (its mag_instance replaced). An instance that cannot be read (no
/// data, too few samples) is left out; keep_degenerate logs without samples too.
std::vector<Log> other_magnetometer_logs(const std::string& path, LogOptions opt, const Log& read);

/// The agreement of `first` with each log of `others`, as logged (identity calibrations).
std::vector<CompassAgreement> compasses_as_logged(const Log& first, const std::vector<Log>& others,
                                                  const Eigen::Vector3d& forward_body);

/// [{"a", "b", "calibrated", "samples", "mean_deg", "rms_deg"}, ...] (null where no samples).
nlohmann::json compass_agreement_json(const std::vector<CompassAgreement>& all);

/// "instance 0 vs 1 (as logged): mean +3.2°, RMS 4.1° over 5012 samples".
std::string format_compass_agreement(const CompassAgreement& c);

}  // namespace ironcal::app
