// Simulator of the paper's calibration procedure (section V.A): a static period, one level turn
// about the vertical, a tilt about a horizontal body axis, one more turn; or of a multicopter
// flight (sim/flight.hpp). Sensors: gyro with white noise and a constant bias, accelerometer with
// noise, magnetometer with a distortion (k, b) of eq. (1), the field of the battery current
// (c·I), and white noise; a battery monitor; a GNSS fix at a fixed place.
#pragma once

#include "io/log.hpp"

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <string>

namespace ironcal::app {

enum class TiltAxis { X, Y };
enum class SimProfile { Procedure, Flight };

/// The battery current (Log::current) and what it draws in each phase.
struct BatteryProfile {
  /// Readings per second; unset: 10 in the flight, none in the procedure (done by hand, and a
  /// current stream would change what calibrate does with the log); 0: none.
  std::optional<double> rate_hz;
  double noise_a = 0.05;   ///< σ of a reading, A
  double idle_a = 0.5;     ///< motors stopped: the whole procedure, the flight on the ground
  double spin_a = 4;       ///< flight: motors spinning on the ground (and the least in the air)
  double hover_a = 16;     ///< flight: level hover; climbs, turns and stops scale it (sim/flight.hpp)
};

/// Where and when the GNSS fixes (Log::position) put the device. The simulated field comes from
/// inclination_deg and horizontal_field, not from a model; the default place and date are where
/// the World Magnetic Model 2025 gives the default field (56.79°, 0.298 gauss against 56.8° and
/// 0.3), so that calibrate's model prior from the log's GNSS agrees with the simulation.
struct GnssSite {
  /// Fixes per second; unset: 5 in the flight, none in the procedure (with fixes, calibrate takes
  /// its field prior from the model at the site); 0: none.
  std::optional<double> rate_hz;
  double lat_deg = 37.0, lon_deg = 109.0;
  double alt_m = 1000;     ///< above the WGS-84 ellipsoid
  double unix_s = 1767225600;  ///< UTC at t = 0 (2026-01-01T00:00:00Z); NaN: the fixes carry no time
};

struct SimConfig {
  SimProfile profile = SimProfile::Procedure;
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
  /// c: the raw readings gain c·I(t) with I(t) the battery current (log units per ampere, gauss/A
  /// here): the field of the motors' and the wiring's current. Zero: the current changes nothing.
  Eigen::Vector3d current_coupling = Eigen::Vector3d::Zero();
  BatteryProfile battery;
  GnssSite site;
  /// The magnetometer's delay (s): the sample stamped t reads the field at t − mag_delay_s.
  double mag_delay_s = 0;
  /// Magnetometer samples per second (at the IMU samples nearest k / mag_rate_hz, as a logger
  /// that keeps one reading in so many); unset: one per IMU sample.
  std::optional<double> mag_rate_hz;
  int flight_laps = 1;  ///< flight: the legs with their four turns, flown this many times
  /// IMU samples kept per second, as snapshots of the rate (ArduPilot logs IMU at 25 Hz); the
  /// magnetometer and the truth stay at rate_hz. Unset: all.
  std::optional<double> imu_log_rate_hz;
  /// A vibration of the gyro at 24.5 Hz, this amplitude (rad/s) on body x and y: integrated at
  /// 100 Hz it averages out, 25 Hz snapshots alias it into an attitude swing of degrees.
  double gyro_vibration = 0;
  /// The flight controller's attitude estimate (Log::fc_attitude) at this rate: the true attitude
  /// (a firmware's estimate errs by its fusion's errors, which this leaves out). Unset: none.
  std::optional<double> fc_attitude_hz;
};

struct SimTruth {
  Eigen::Matrix3d k;
  Eigen::Vector3d b;
  Eigen::Matrix<double, 3, 4> S;       ///< eq. (2) scaled so that the horizontal field is m0
  Eigen::Vector3d gyro_bias;
  SimConfig config;
  /// How the written log differs from the simulator's axes and units (a ULog or DataFlash file is
  /// in FRD, DataFlash in milligauss): m_log = log_units_per_gauss · log_axes · m_sim.
  Eigen::Matrix3d log_axes = Eigen::Matrix3d::Identity();
  double log_units_per_gauss = 1;
};

/// Draws the distortion and the sensor errors of `config.seed` and simulates the procedure (or
/// the flight). The log carries ground-truth quaternions (gt_q*) at every IMU sample, the battery
/// current and the GNSS fixes; its magnetometer is in gauss.
Log simulate(const SimConfig& config, SimTruth* truth);

/// A calibration of the written log (its axes and units, SimTruth::log_axes) as one of the
/// simulator's: S_sim = [Rᵀ·S₀/u | Rᵀ·S₁·R], R = log_axes, u = log_units_per_gauss.
Eigen::Matrix<double, 3, 4> calibration_in_simulator_axes(const Eigen::Matrix<double, 3, 4>& S_log, const SimTruth& truth);

/// The simulated duration, s.
double simulated_duration(const SimConfig& config);

/// Truth as JSON ("ironcal.truth.v1"): k, b, S, inclination, initial heading, m0, noise levels,
/// the current coupling c, and the log's axes and units when they are not the simulator's.
std::string truth_to_json(const SimTruth& truth);
SimTruth truth_from_json(const std::string& text, const std::string& name);

}  // namespace ironcal::app
