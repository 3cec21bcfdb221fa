// Current compensation (issue 12; docs/derivation.md "Current compensation"): the motors' and
// wires' field follows the battery current, b(t) = b + c·I(t), so the raw field is corrected
// to m − c·I before S applies. c is estimated with the refinement by alternation: with the
// attitude, heading, inclination and bias of the last refinement held, each axis of the
// calibrated field is a linear least-squares problem in (row of S, d) with regressors
// [1, m, I]; c = −A⁻¹·d (A = S's 3×3 part) is added to the correction and the refinement runs
// again on the corrected field, until the step is below 0.1 % of c.
#pragma once

#include "io/calibration.hpp"
#include "io/calibration_json.hpp"
#include "io/log.hpp"
#include "pipeline/attitude.hpp"

#include <Eigen/Core>
#include <vector>

namespace ironcal::app {

/// The current at each observation, linear between the log's current samples (ends held).
/// Throws InputError when the log has no current stream.
std::vector<double> current_at(const Log& log, const std::vector<Observation>& obs);

/// The current at time t of a log with a current stream (as current_at).
double current_at(const Log& log, double t);

/// True when the log's current, at its magnetometer samples, has a standard deviation of at least
/// min_sigma_a (A).
bool current_varies(const Log& log, double min_sigma_a);

/// The log with c·I(t) taken off its magnetometer samples (for apply and evaluate).
Log without_current_field(Log log, const Eigen::Vector3d& per_ampere);

/// The quaternions of obs re-expressed with the gyro bias changed by db (strapdown.hpp),
/// each attitude chain restarting the correction.
std::vector<Eigen::Quaterniond> attitude_at_bias(const std::vector<Observation>& obs, const Eigen::Vector3d& db,
                                              const GyroCorrection<double>& ds = GyroCorrection<double>::Zero());

/// One alternation step: the increment of c that the held attitude and field explain, and its σ.
/// `target[i]` is the field the calibration should give at observation i (body axes, log
/// units). Samples whose residual exceeds 4× the RMS are left out. Throws DegenerateData when the
/// current hardly varies (its spread below min_spread_a): c cannot be told from the hard iron.
struct CurrentStep {
  Eigen::Vector3d c = Eigen::Vector3d::Zero(), sigma = Eigen::Vector3d::Zero();
};
CurrentStep fit_current_step(const std::vector<Observation>& obs, const std::vector<double>& amps,
                             const std::vector<Eigen::Vector3d>& target, const Eigen::Matrix<double, 3, 4>& S,
                             const std::string& path, double min_spread_a = 0.5);

/// The log with each magnetometer sample stamped when it was measured: t − offset_s
/// ("magnetometer_time_offset_s"), so the attitude and the truth are read at that time.
Log with_magnetometer_time_offset(Log log, double offset_s);

/// The log as the calibration's S expects it: with c·I(t) taken off the magnetometer where the
/// calibration has a current coupling (InputError when the log has no current), and its
/// magnetometer stamped by the calibration's time offset (with_magnetometer_time_offset).
Log field_for_calibration(const CalibrationFile& cal, Log log);

}  // namespace ironcal::app
