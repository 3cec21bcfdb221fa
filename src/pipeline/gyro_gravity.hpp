// Does the gyro agree with the accelerometer? Over short windows that start and end quasi-static,
// the gyro's rotation must carry the gravity direction at the start onto the one at the end
// (docs/derivation.md, "gyro and gravity"). This gives, without any rest: the gyro bias (linear
// least squares on the windows' residuals) and a check of the gyro's axis map (a sign or a
// permutation that breaks the agreement).
#pragma once

#include "pipeline/attitude.hpp"

#include <array>
#include <vector>

namespace ironcal::app {

struct GravityWindowOptions {
  double length_s = 0.5;   ///< long enough to turn, short enough that a bias of 0.05 rad/s moves < 1.5°
  int max_windows = 400;   ///< spread over the log (cost: windows × length × maps)
};

/// Windows [begin, end) of IMU indices whose two ends are quasi-static and that cross no gap or
/// saturated span; the starts tried are every `stride`-th sample.
std::vector<std::pair<size_t, size_t>> gravity_windows(const Log& log, const AttitudeOptions& opt,
                                                       const GravityWindowOptions& w = {}, size_t stride = 1);

/// Signed permutation applied to the gyro: body[i] = sign[i]·gyro[source[i]].
struct GyroAxes {
  std::array<int, 3> source{0, 1, 2};
  std::array<int, 3> sign{1, 1, 1};
  bool identity() const { return source == std::array<int, 3>{0, 1, 2} && sign == std::array<int, 3>{1, 1, 1}; }
};
/// "-x,-y,z" (the --gyro-axes syntax).
std::string to_string(const GyroAxes& a);

/// RMS angle (rad) between the accelerometer's direction at each window's end and the start's
/// carried by the gyro (with `axes` and `bias`), over the windows in which gravity moves by 3° or
/// more (their count in `informative`); NaN without any. The gyro integrated as integrate_window's
/// `stride`.
double gravity_disagreement(const Log& log, const std::vector<std::pair<size_t, size_t>>& windows,
                            const GyroAxes& axes, const Eigen::Vector3d& bias, int* informative, size_t stride = 1);

/// A window's gyro rotation ΔR (start → end, body axes) and its bias Jacobian J:
/// ΔR(bias + δ) ≈ ΔR(bias)·Exp(−J·δ) (docs/derivation.md, "gyro and gravity"). The trapezoid
/// steps over every `stride`-th sample from begin, and to end − 1.
struct WindowRotation {
  Eigen::Matrix3d dR = Eigen::Matrix3d::Identity(), J = Eigen::Matrix3d::Zero();
};
WindowRotation integrate_window(const Log& log, size_t begin, size_t end, const GyroAxes& axes,
                                const Eigen::Vector3d& bias, size_t stride = 1);

struct AxisCheck {
  int windows = 0;       ///< informative windows of the axes as read
  double given_deg = 0;  ///< RMS disagreement with the axes as read
  GyroAxes best;         ///< the signed permutation that agrees best (identity when the given does)
  double best_deg = 0;
  bool disagrees() const;  ///< the given axes are clearly wrong and `best` clearly right
};
/// Scores the axes as read and, when they disagree, all 48 signed permutations. Above
/// 2·kAxisCheckSamples IMU samples on every k-th sample (k = N / kAxisCheckSamples), as the change
/// search thins: a half-second window still holds thousands, and the verdict is in degrees.
constexpr size_t kAxisCheckSamples = 100000;
AxisCheck check_gyro_axes(const Log& log, const AttitudeOptions& opt);

/// The --gyro-axes to pass: `found` (relative to the axes as read) composed with the log's map.
GyroAxes gyro_axes_flag(const Log& log, const GyroAxes& found);

/// Throws DegenerateData (exit 3) when the gyro's axes clearly disagree with the accelerometer's,
/// naming the --gyro-axes that makes them agree.
void require_gyro_follows_gravity(const Log& log, const AttitudeOptions& opt);

struct BiasFit {
  bool ok = false;
  int windows = 0;
  Eigen::Vector3d bias = Eigen::Vector3d::Zero(), sigma = Eigen::Vector3d::Zero();  ///< rad/s
  double rms_deg = 0;  ///< disagreement left at the fitted bias
};
/// The gyro bias that makes the gyro carry gravity best over the windows (Gauss–Newton, 3 steps).
BiasFit fit_gyro_bias_to_gravity(const Log& log, const AttitudeOptions& opt);

}  // namespace ironcal::app
