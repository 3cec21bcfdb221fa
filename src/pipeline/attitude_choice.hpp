// calibrate()'s choice of attitude source when none is forced (AttitudeSource::Auto): the
// gyro's integral where it can be trusted (it is independent of the compass), the flight
// controller's attitude (Log::fc_attitude) where the IMU is missing or disagrees with it.
#pragma once

#include "io/calibration.hpp"
#include "io/log.hpp"

#include <string>
#include <vector>

namespace ironcal::app {

/// s; a flight controller logs its attitude at 10-50 Hz: observations slerp across up to this.
constexpr double kFcAttitudeMaxGap = 0.5;

/// The check of the gyro against the log's attitude: windows of this length, and the RMS of the
/// relative rotation's disagreement (after the mean gyro bias) that still counts as agreement.
struct AttitudeChoiceOptions {
  double window_s = 5.0;
  double agree_rotation_rad = 0.0175;  ///< 1° per window
  int min_windows = 3;                ///< fewer: nothing to judge by, keep the gyro
};

/// The choice and what supports it; use_log: take Log::fc_attitude. Warnings name the reason
/// when the log's attitude is taken; notes give the agreement figures.
struct AttitudeChoice {
  bool use_log = false;
  AttitudeSourceRecord record;
  std::vector<std::string> warnings, notes;
};

/// Picks the source for `log` (see AttitudeChoiceOptions). A log without an IMU and without
/// fc_attitude keeps the gyro (calibrate then reports what is missing).
AttitudeChoice choose_attitude(const Log& log, const AttitudeChoiceOptions& opt = {});

/// What a warning says whenever the log's attitude is used: where its heading came from.
std::string fc_attitude_heading_caveat();

}  // namespace ironcal::app
