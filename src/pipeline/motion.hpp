// Is there enough motion to calibrate? Coverage of the turn and the tilt, and the model residual.
#pragma once

#include "pipeline/attitude.hpp"

#include <string>
#include <vector>

namespace ironcal::app {

struct MotionSummary {
  double heading_swept_deg = 0;  ///< total |heading change| of the body about the vertical
  double max_tilt_deg = 0;       ///< largest angle between the body's up axis at rest and later
  double tilted_turn_deg = 0;    ///< heading swept while tilted more than 10°
};

MotionSummary summarize_motion(const std::vector<Observation>& obs);

/// What the user must do for the missing motion, as one sentence (empty when nothing is missing).
std::string describe_missing_motion(const std::vector<Observation>& obs);

/// Throws DegenerateData (exit 3) naming the missing motion when a calibration cannot be had;
/// with `prior` (the log's calibration stands in for what the motion leaves open) and an
/// inclination prior (`inclination_known`: the World Magnetic Model's, or a guess) only too few
/// samples are refused. A prior without the inclination: the missing motion is refused, saying
/// so, since nothing then checks the prior's vertical axis.
void require_calibration_motion(const std::string& path, const std::vector<Observation>& obs, bool prior = false,
                                bool inclination_known = false);

/// Throws DegenerateData (exit 3) when the magnetometer's spread over the motion is within a few
/// times its noise at rest (the alignment's static period): a stuck or disconnected sensor, or the
/// wrong columns. Runs before anything that would read that noise as changes of the distortion.
void require_magnetometer_follows(const Log& log, const Alignment& al, const std::vector<Observation>& obs);

/// The magnetometer's noise per axis (log units) from the steps between consecutive readings in
/// the alignment's rest; NaN without a rest of 10 readings.
double magnetometer_noise_at_rest(const Log& log, const Alignment& al);

/// Per-axis variance of zero-mean 3-vectors from the median of their squared norms (|r|²/σ² is
/// χ²(3), median 2.366), so outliers do not count; 1 when empty, never below 1e-30.
double robust_axis_variance(std::vector<double> squared_norms);

/// RMS per axis of the navigation-frame field residual of a calibration (log units).
double model_residual_rms(const std::vector<Observation>& obs, const Eigen::Matrix<double, 3, 4>& S,
                          double heading0, double inclination, double m0);

}  // namespace ironcal::app
