// Samples → attitude: static-period detection, alignment, strapdown integration at the IMU's
// times, and the attitude (and its gyro-bias sensitivity) at each magnetometer sample's time.
#pragma once

#include "ironcal/strapdown.hpp"
#include "log.hpp"

#include <limits>
#include <vector>

namespace ironcal::app {

/// One magnetometer sample with the strapdown attitude at its time.
struct Observation {
  double t = 0;
  Eigen::Vector3d m_raw;
  Eigen::Quaterniond q_b2t;         ///< strapdown attitude, integrated from heading 0
  Eigen::Matrix3d bias_sensitivity; ///< G at this time (strapdown.hpp)
  int line = 0;
};

struct AttitudeOptions {
  StaticDetectorParams<double> static_detector;
  double static_trim_s = 1.0;  ///< the static period's last second is left out of the means
  double max_gap_s = 0.5;  ///< a longer IMU gap cannot be integrated across: the stream stops there
  Eigen::Vector3d forward_body = Eigen::Vector3d::UnitY();
};

struct Alignment {
  double t_start = 0, t_static_end = 0;
  Eigen::Vector3d gyro_bias = Eigen::Vector3d::Zero();
  Eigen::Vector3d gyro_bias_sigma = Eigen::Vector3d::Zero();  ///< of the static mean: std / √samples
  Eigen::Vector3d mean_specific_force = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q0 = Eigen::Quaterniond::Identity();
  int static_samples = 0;
};

/// Detects the static period at the start of the log and aligns on it. Throws DegenerateData
/// (exit 3) when there is none long enough.
Alignment align_on_static_start(const Log& log, const AttitudeOptions& opt);

/// Integrates the attitude with the gyro bias `gyro_bias` from the alignment's start and returns
/// one Observation per magnetometer sample inside the integrated span. Reports a gap that stops
/// the stream in `warnings`.
std::vector<Observation> integrate_observations(const Log& log, const Alignment& al,
                                                const Eigen::Vector3d& gyro_bias, const AttitudeOptions& opt,
                                                std::vector<std::string>* warnings);

/// Which magnetometer samples an integration emits: those in [from, to] (s), and of them every
/// `stride`-th.
struct EmitOptions {
  size_t stride = 1;
  double from = -std::numeric_limits<double>::infinity(), to = std::numeric_limits<double>::infinity();
};

/// The same into `out` (its capacity is reused), for the samples `emit` selects.
void integrate_observations_into(std::vector<Observation>& out, const Log& log, const Alignment& al,
                                 const Eigen::Vector3d& gyro_bias, const AttitudeOptions& opt,
                                 std::vector<std::string>* warnings, const EmitOptions& emit = {});

/// The log's own reference attitude (gt_q* columns) at each magnetometer sample, for a
/// calibration against an external attitude (motion capture, a navigation-grade INS) and for
/// separating strapdown errors from magnetic ones. G is zero: there is no gyro to correct.
/// `moving_only` keeps the samples whose bracketing truth rows both carry moving = 1.
std::vector<Observation> ground_truth_observations(const Log& log, bool moving_only = false);

}  // namespace ironcal::app
