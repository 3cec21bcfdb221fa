// Quality of a calibration judged from the log alone (no ground truth): how constant the
// calibrated field's magnitude and dip are, and how well its heading follows the gyros.
// Definitions in docs/accuracy.md ("Quality without ground truth").
#pragma once

#include "io/log.hpp"
#include "pipeline/heading_prediction.hpp"

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

namespace ironcal::app {

/// Thresholds of the quality measures (SI units, radians).
struct QualityParams {
  double gravity = 9.81;  ///< m/s²; not kStandardGravity: compare's quality figures are defined with 9.81
  double accel_tolerance = 0.5;   ///< quasi-static: | |a| − g | below this (m/s²)
  double gyro_static = 0.5;       ///< quasi-static: |ω| below this (rad/s)
  double window_s = 2;            ///< heading windows: length (s)
  double window_step_s = 0.5;     ///< and spacing of their starts (s)
  double min_turn = 0.1745;       ///< a window counts only if the gyros turned this much (rad, 10°)
  double max_imu_gap_s = 0.2;     ///< a window with a longer IMU gap is skipped (s)
  std::size_t mag_stride = 1;     ///< every mag_stride-th magnetometer sample only, as a thinned calibration
};

struct LogQuality {
  long samples = 0;               ///< magnetometer samples
  double field_mean = 0;          ///< mean |S·[1; m]| (log units after S)
  double field_spread = 0;        ///< std / mean of |S·[1; m]| (fraction)
  long dip_samples = 0;           ///< quasi-static samples
  double dip_mean = 0, dip_std = 0;  ///< angle of the field below the horizontal (rad)
  long heading_windows = 0;
  double heading_rms = 0;         ///< RMS of gyro-predicted − measured field azimuth (rad)
};

/// The three measures of S on `log` (NaN where no sample or window qualifies).
/// Index of the IMU sample nearest in time to t (imu sorted by time, not empty).
size_t nearest_imu(const std::vector<ImuSample>& imu, double t);

/// The quality measures' quasi-static test: the accelerometer reads gravity and the gyro is still.
bool quasi_static(const ImuSample& s, const QualityParams& p);

/// How the heading windows are tried. Screened refuses in constant time each window the gyros
/// cannot have turned min_turn (or with an IMU gap) and integrates the rest: the same windows and
/// numbers in time linear in the log. EveryWindow integrates every candidate (time ∝ samples ×
/// window) and finds each sample's IMU sample by a binary search, the straightforward reference
/// of the tests and the bench.
enum class WindowScan { Screened, EveryWindow };

LogQuality evaluate_log_quality(const Eigen::Matrix<double, 3, 4>& S, const Log& log, const QualityParams& p = {},
                                WindowScan scan = WindowScan::Screened);

/// Which method the evidence favours: the lowest heading inconsistency with the gyros, as long as
/// the best of them is under `trusted_heading` (rad); otherwise (gyro and magnetometer axes that do
/// not agree, or no window) the lowest |m| spread, with a hint. `index` is −1 when `rows` is empty;
/// `reason` names the numbers.
struct Verdict {
  int index = -1;
  std::string reason;
};
Verdict favoured_method(const std::vector<std::pair<std::string, LogQuality>>& rows, double trusted_heading = 0.2618);

/// The quality cells of one row of `compare` (header: quality_header()), degrees and %.
std::string quality_header();
std::string format_quality(const LogQuality& q, const HeadingPrediction& pred);
nlohmann::json quality_json(const LogQuality& q, const HeadingPrediction& pred);

}  // namespace ironcal::app
