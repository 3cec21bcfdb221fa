// Samples → attitude: static-period detection, alignment, strapdown integration at the IMU's
// times, and the attitude (and its gyro-bias sensitivity) at each magnetometer sample's time.
#pragma once

#include "io/log.hpp"
#include "ironcal/strapdown.hpp"

#include <limits>
#include <string>
#include <vector>

namespace ironcal::app {

/// One magnetometer sample with the strapdown attitude at its time.
struct Observation {
  double t = 0;
  Eigen::Vector3d m_raw;
  Eigen::Quaterniond q_b2t;         ///< strapdown attitude, integrated from heading 0
  Eigen::Matrix3d bias_sensitivity; ///< G at this time, zero at its chain's anchor (strapdown.hpp)
  Eigen::Vector3d omega = Eigen::Vector3d::Zero();  ///< body rate there, rad/s (the time offset's Jacobian)
  int line = 0;
  int chain = 0;                    ///< attitude chain (Alignment::chains); each has its own heading
};

struct AttitudeOptions {
  StaticDetectorParams<double> static_detector;
  double static_trim_s = 1.0;  ///< the static period's last second is left out of the means
  double max_gap_s = 0.5;  ///< a longer IMU gap cannot be integrated across: the stream stops there
  Eigen::Vector3d forward_body = Eigen::Vector3d::UnitY();
  /// A sample whose specific force is within quasi_static_accel of gravity while the gyro turns
  /// slower than quasi_static_rate is taken to measure gravity (hand-held motion: ~0.3 m/s²).
  double gravity = kStandardGravity<double>, quasi_static_accel = 0.5, quasi_static_rate = 1.0;  ///< m/s², m/s², rad/s
  /// Every mag_stride-th magnetometer sample (by its index in the log) becomes an observation;
  /// the gyro is integrated at every IMU sample all the same (calibrate thins long logs).
  std::size_t mag_stride = 1;
  /// false: the observations' G stays zero (strapdown_attitude_step), for an attitude only drawn.
  bool bias_sensitivity = true;
};

/// A span of the log the gyro integration can cross: it ends at an IMU gap or a saturated gyro
/// (the rotation there is unknown), or at the end of the log. Its heading is its own.
struct AttitudeChain {
  double t_from = 0, t_to = std::numeric_limits<double>::infinity();  ///< IMU times integrated (s)
  /// The time whose tilt comes from gravity; the bias sensitivity G is zero there.
  double t_anchor = 0;
  /// true: the tilt is the mean specific force of a rest around t_anchor (`rest_specific_force`);
  /// false: the gravity direction averaged over the chain's quasi-static samples.
  bool anchored_at_rest = false;
  Eigen::Vector3d rest_specific_force = Eigen::Vector3d::UnitZ();
  std::string ends;  ///< why the integration stops here (empty: the log ends)
};

struct Alignment {
  /// Start of the first chain and end of the rest the gyro bias was taken from (= t_start
  /// without one; the static start when the log has one).
  double t_start = 0, t_static_end = 0;
  Eigen::Vector3d gyro_bias = Eigen::Vector3d::Zero();
  Eigen::Vector3d gyro_bias_sigma = Eigen::Vector3d::Zero();  ///< of the static mean: std / √samples
  Eigen::Vector3d mean_specific_force = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q0 = Eigen::Quaterniond::Identity();
  int static_samples = 0;
  double rest_from = 0, rest_to = 0;  ///< the rest the gyro bias came from (empty without one)
  bool static_start = false;  ///< the rest is at the log's start (the paper's procedure)
  bool bias_from_rest = false;  ///< else from the gyro–gravity fit (gyro_gravity.hpp), or zero
  std::vector<AttitudeChain> chains;  ///< in time order; empty = one chain from t_start anchored at q0
  std::vector<std::string> warnings;  ///< what the plan had to do without (plan_attitude)
};

/// Detects the static period at the start of the log and aligns on it. Throws DegenerateData
/// (exit 3) when there is none long enough.
Alignment align_on_static_start(const Log& log, const AttitudeOptions& opt);

/// Any log (pipeline/attitude_plan.cpp): chains cut at gaps and saturated gyro samples, each
/// anchored on a rest where it has one, else on gravity averaged over it; the gyro bias from the
/// longest rest, else from the gyro–gravity fit. The static start stays the best case. What it
/// had to do without is in Alignment::warnings.
Alignment plan_attitude(const Log& log, const AttitudeOptions& opt);

/// The observations of integrate_observations, and a gap that stopped the stream.
struct IntegratedObservations {
  std::vector<Observation> obs;
  std::vector<std::string> warnings;
};

/// Integrates the attitude with the gyro bias `gyro_bias` from the alignment's start: one
/// Observation per magnetometer sample inside the integrated span.
IntegratedObservations integrate_observations(const Log& log, const Alignment& al, const Eigen::Vector3d& gyro_bias,
                                              const AttitudeOptions& opt);

/// True for an IMU sample taken to measure gravity (AttitudeOptions).
bool quasi_static(const ImuSample& s, const Eigen::Vector3d& gyro_bias, const AttitudeOptions& opt);

/// The log's own reference attitude (gt_q* columns) at each magnetometer sample, for a
/// calibration against an external attitude (motion capture, a navigation-grade INS) and for
/// separating strapdown errors from magnetic ones. G is zero: there is no gyro to correct.
/// `moving_only` keeps the samples whose bracketing truth rows both carry moving = 1.
std::vector<Observation> ground_truth_observations(const Log& log, bool moving_only = false);

/// The same from any attitude stream of the log (Log::truth, Log::fc_attitude): the attitude
/// slerped between its samples, none across a gap longer than max_gap_s.
std::vector<Observation> given_attitude_observations(const Log& log, const std::vector<TruthSample>& attitude,
                                                     double max_gap_s, bool moving_only = false);

}  // namespace ironcal::app
