// Cross-trial validation (issue 26, item 3): logs of one magnetometer carry the same distortion;
// the calibration of each is applied to every other and its heading scored against that log's
// ground truth, relative to the factory calibration (the distortion undone) on the same log.
// The in-log score flatters a calibration; this is the heading on the next motion.
#pragma once

#include "io/calibration.hpp"
#include "io/log.hpp"
#include "ironcal/conventions.hpp"
#include "pipeline/calibrate.hpp"

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

namespace ironcal::app {

/// A distortion of a factory-calibrated magnetometer: m ↦ k·m + b (b in log units).
struct InjectedDistortion {
  Eigen::Matrix3d k = Eigen::Matrix3d::Identity();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
};

/// tests/test_broad.cpp's: k = R(4° about (0.3, −0.5, 0.8)) · symmetric soft iron, b = (25, −18, 12) µT.
InjectedDistortion default_test_distortion();

/// The log with every magnetometer sample distorted.
Log with_distortion(Log log, const InjectedDistortion& d);

/// The factory calibration of a log carrying `d`: S = [−k⁻¹b | k⁻¹].
Eigen::Matrix<double, 3, 4> factory_calibration(const InjectedDistortion& d);

struct CrossTrialLog {
  std::string name;
  Log log;                          ///< with the distortion in it, and ground truth (gt_q*)
  std::optional<TimeWindow> window;  ///< the magnetometer samples calibrated and scored
};

struct CrossTrialOptions {
  CalibrateOptions calibrate;
  InjectedDistortion distortion;  ///< what every log carries
  /// The field of the rotation-table test against the factory calibration (log units, rad):
  /// the BROAD lab's by default (tests/data/README.md).
  double table_horizontal_field = 14.6, table_inclination = deg2rad(70.0);
};

/// The calibration of one log.
struct CrossTrialCalibration {
  double table_rms_deg[3] = {0, 0, 0};  ///< rotation-table RMS difference from the factory at tilts 0/30/60
  double predicted_deg[3] = {0, 0, 0};  ///< its predicted 1σ (0 where unavailable)
  double time_offset_s = 0;             ///< the magnetometer time offset it applies
  double inclination_deg = 0;
};

/// Calibration of log `from` applied to log `to` (from == to: the in-log score).
struct CrossTrialPair {
  int from = 0, to = 0;
  double rms_deg = 0;          ///< heading RMS against `to`'s ground truth
  double factory_rms_deg = 0;  ///< the factory calibration's on `to`, as logged
  double ratio = 0;            ///< rms_deg / factory_rms_deg
  /// The factory calibration's on `to` read with the same time offset, and rms_deg over it:
  /// what S gains once the offset's share is taken out.
  double shifted_factory_rms_deg = 0, shifted_ratio = 0;
  /// What S adds on `to` over the factory read with the same offset, √(rms² − shifted²) (0 when
  /// below it), against 2× the calibration's worst-tilt predicted 1σ + 1° (issue 26's check).
  double added_deg = 0, added_bound_deg = 0;
};

struct CrossTrialTable {
  std::vector<std::string> names;
  std::vector<CrossTrialCalibration> calibrations;  ///< one per log
  std::vector<CrossTrialPair> pairs;                ///< every (from, to), row by row
  /// Over the pairs from ≠ to; in_log_median over from == to.
  double median = 0, p90 = 0, worst = 0, in_log_median = 0;
  double shifted_median = 0, shifted_p90 = 0, shifted_worst = 0;  ///< of shifted_ratio, from ≠ to
  int added_covered = 0, added_pairs = 0;  ///< pairs from ≠ to with added_deg within added_bound_deg
};

/// Calibrates each log with opt.calibrate (its window replaced by the log's), and scores every
/// calibration on every log with its S, current coupling and time offset applied
/// (field_for_calibration). Needs at least two logs (InputError); calibrate's errors pass through.
CrossTrialTable cross_trial(const std::vector<CrossTrialLog>& logs, const CrossTrialOptions& opt);

/// The p-quantile (0..1) of `v`, linear between order statistics; NaN when v is empty.
double quantile(std::vector<double> v, double p);

std::string format_cross_trial(const CrossTrialTable& t);
std::string cross_trial_json(const CrossTrialTable& t);

}  // namespace ironcal::app
