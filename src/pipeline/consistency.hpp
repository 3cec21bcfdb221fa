// The check of a calibration against the log's own attitude (docs/derivation.md, "The honest
// prediction"): a covariance alone trusts the method's model, so a filter that trusted a wrong
// heading, or a fit that cannot see the magnetometer-to-IMU rotation, predicts a small error and
// makes a large one. With S fixed, the field (ψ0, θ, m0) is fitted to the compensated samples in
// the strapdown frame; the misfit, the S the attitude prefers (Gauss–Newton of the refinement's
// model from S) and an unmodelled battery-current field are what the prediction then adds.
#pragma once

#include "io/log.hpp"
#include "pipeline/attitude.hpp"

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

namespace ironcal::app {

struct AttitudeCheck {
  /// The field fitted with S fixed: the mean compensated field in the strapdown frame.
  double heading0 = 0, inclination = 0, m0 = 1;
  double residual_rms = 0;              ///< per axis, S's units, about that field
  double heading_residual_rms = 0;      ///< rad: azimuth of each compensated sample about the field's
  /// The S the log's attitude prefers, from S (field, S and the gyro bias free), its covariance
  /// (a-posteriori noise, inflated for correlated residuals) and residual; unset when the
  /// reference was not asked for. `degenerate`: its information matrix is singular.
  std::optional<Eigen::Matrix<double, 3, 4>> S_ref;
  Eigen::Matrix<double, 12, 12> S_ref_cov = Eigen::Matrix<double, 12, 12>::Zero();
  double ref_m0 = 1, ref_inclination = 0, ref_residual_rms = 0;
  bool degenerate = false;
  /// The battery current's field the residual follows (raw units per A) and the current's mean
  /// square about 0 A (A²): the field c·(I − Ī) S leaves is as large at 0 A (c·Ī, the bench, the
  /// heading test) as over the log (σ_I); set when the current varies and the method does not
  /// model it. The reference is then fitted on the field without c·(I − Ī).
  std::optional<Eigen::Vector3d> current_per_ampere;
  double amps_mean_square = 0, amps_sigma = 0;
};

struct AttitudeCheckOptions {
  bool reference = true;         ///< compute S_ref (the refined method, its own reference, does not)
  bool current_modelled = false; ///< the method estimated the current's field: no regression
  /// σ of the reference's prior on the gyro-bias change (rad/s); unset: the bias is held.
  std::optional<Eigen::Vector3d> gyro_bias_sigma;
};

/// True when the log's current varies enough (σ ≥ 1 A) for its field to be seen.
bool current_field_visible(const Log& log);

/// Checks S against the observations' attitude (obs: the log's, chains aligned).
AttitudeCheck check_against_attitude(const Log& log, const std::vector<Observation>& obs,
                                     const Eigen::Matrix<double, 3, 4>& S, const AttitudeCheckOptions& opt);

}  // namespace ironcal::app
