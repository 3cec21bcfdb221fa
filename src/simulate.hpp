// Simulator of the paper's calibration procedure (section V.A): a static period, one level turn
// about the vertical, a tilt about a horizontal body axis, one more turn. Sensors: gyro with
// white noise and a constant bias, accelerometer with noise, magnetometer with a distortion
// (k, b) of eq. (1) and white noise.
#pragma once

#include "log.hpp"

#include <Eigen/Core>
#include <cstdint>
#include <string>

namespace ironcal::app {

enum class TiltAxis { X, Y };

struct SimConfig {
  std::uint64_t seed = 1;
  double rate_hz = 100;
  double static_s = 10, turn_s = 30, tilt_s = 4, end_static_s = 2;
  double tilt_deg = 30;
  TiltAxis tilt_axis = TiltAxis::X;
  double inclination_deg = 56.8;       ///< the paper's site
  double heading0_deg = 0;             ///< true initial heading of the body +y axis
  double horizontal_field = 0.3;       ///< m0, gauss (the log's units)
  double mag_noise = 0.001;            ///< σ per axis, gauss (the paper's 1 mGauss)
  double gyro_noise = 0.001;           ///< σ per sample, rad/s
  double gyro_bias_max = 0.01;         ///< each axis uniform in ±this, rad/s
  double accel_noise = 0.02;           ///< σ per axis, m/s²
  double hard_iron_max = 0.4;          ///< each axis uniform in ±this × |field|
  double soft_scale_max = 0.15;        ///< diagonal of k uniform in 1 ± this
  double soft_cross_max = 0.05;        ///< symmetric off-diagonal uniform in ±this
  double misalignment_max_deg = 3;     ///< rotation of the magnetometer axes, random axis
  /// A magnet attached for a while: the raw readings gain magnet_b (gauss) for
  /// magnet_from ≤ t < magnet_to (s), a step change of the hard iron.
  double magnet_from = 0, magnet_to = 0;
  Eigen::Vector3d magnet_b = Eigen::Vector3d::Zero();
};

struct SimTruth {
  Eigen::Matrix3d k;
  Eigen::Vector3d b;
  Eigen::Matrix<double, 3, 4> S;       ///< eq. (2) scaled so that the horizontal field is m0
  Eigen::Vector3d gyro_bias;
  SimConfig config;
};

/// Draws the distortion and the sensor errors of `config.seed` and simulates the procedure.
/// The log carries ground-truth quaternions (gt_q*) at every IMU sample.
Log simulate(const SimConfig& config, SimTruth* truth);

/// Truth as JSON ("ironcal.truth.v1"): k, b, S, inclination, initial heading, m0, noise levels.
std::string truth_to_json(const SimTruth& truth);
SimTruth truth_from_json(const std::string& text, const std::string& name);

}  // namespace ironcal::app
