// The pipeline: log → static detection and alignment → attitude stream → estimator → result.
#pragma once

#include "io/calibration.hpp"
#include "io/log.hpp"
#include "io/log_csv.hpp"
#include "ironcal/conventions.hpp"
#include "ironcal/refine_solver.hpp"
#include "pipeline/attitude.hpp"
#include "pipeline/field_prior.hpp"
#include "pipeline/segments.hpp"

#include <optional>
#include <string>
#include <vector>

namespace ironcal::app {

/// Where the attitude of each magnetometer sample comes from: the IMU's gyros (strapdown), the
/// log's ground truth (gt_q*), or the flight controller's own estimate (Log::fc_attitude), whose
/// heading itself came from this magnetometer (docs/logs.md); Auto: the gyro where it agrees with
/// the flight controller's attitude or the log has none, else that attitude (attitude_choice.hpp).
enum class AttitudeSource { Strapdown, GroundTruth, FlightController, Auto };

/// The default method's own options (Method::Refined; the other methods ignore them).
struct RefinedOptions {
  bool estimate_gyro_bias = true;  ///< jointly with the 14 parameters (--no-gyro-bias: off)
  /// The magnetometer's time offset relative to the IMU, jointly (--no-time-offset: off, held at 0).
  bool estimate_time_offset = true;
  /// A common gyro scale error (the rate read (1 + δs)·ω), jointly (--gyro-scale: on; off, held at
  /// 0, by default: it costs ψ0 precision in a constant-rate turn, docs/accuracy.md).
  bool estimate_gyro_scale = false;
  /// Also the gyro's per-axis scale factors and axis non-orthogonality, a symmetric rate correction
  /// (--gyro-matrix: on, with the common scale; docs/derivation.md §4).
  bool estimate_gyro_shape = false;
  /// With estimate_gyro_shape, the prior on E's entries: each axis's scale error and each pair's
  /// non-orthogonality (rad), 1σ; 0: the 2 % of a sensitivity tolerance on δs and on the shape.
  double gyro_axis_scale_sigma = 0, gyro_axis_skew_sigma = 0;
  /// The gyro bias's prior (the rest's) and E's weighed against the data as the covariance counts
  /// them (N/κ effective samples, σ² a posteriori), then the solve continues (refined.cpp).
  bool bias_prior_counted = false, gyro_axes_prior_counted = false;
  /// With gyro_axes_prior_counted, E's combinations the data know less well than its prior (at
  /// the prior's own σ, the data at N/κ) are held at 0 instead of left to the prior (refined.cpp).
  bool gyro_axes_determined_only = false;
  double gate_chi2 = RefineParams<double>{}.gate_chi2;  ///< χ²(3) at 0.999; 0 = keep every sample
  int max_iterations = RefineParams<double>{}.max_iterations;
  /// Consecutive samples within 0.6° of attitude (a rest, a slow turn) count as at most 3
  /// samples, since they share one spot of the field and one attitude error (refined.cpp);
  /// false: every sample counts in full (--weight-by-time).
  bool weight_by_attitude = true;
  /// Estimate the field that follows the battery current, b(t) = b + c·I(t) (--current;
  /// pipeline/current_comp.hpp). Needs the log's current stream.
  bool current_compensation = false;
  /// Turn current_compensation on by itself when the log's current varies (σ ≥ 1 A over the
  /// magnetometer samples), since a drone's wires then move the field (--no-current: off).
  bool current_auto = true;
  /// Start from the log's own calibration as a prior on S (pipeline/calibration_prior.hpp) where
  /// a firmware log carries one; with the field's inclination it stands in for the motion a log
  /// lacks (docs/logs.md). The CLI and the python module turn it on (--no-prior: off).
  bool log_prior = false;
  /// With the prior: count the data's residual beyond the noise at rest as a systematic error
  /// (the field along the path), bounded in the worst case, not averaged down (refined.cpp
  /// reweigh_s_prior; docs/derivation.md). Set where the data alone do not stand and nothing
  /// independent checks the field (calibrate.cpp).
  bool weigh_by_misfit = false;
  /// Logs with more magnetometer samples than this are first solved on a subsample (the coarse
  /// phases of solve_schedule, refined.cpp); fewer take the plain schedule.
  std::size_t coarse_phase_above = 100000;
  /// Logs with more magnetometer samples than this calibrate on every k-th, k = ⌈N / it⌉, so
  /// that memory and time stay bounded (docs/performance.md); fewer use every sample.
  std::size_t thin_above = 250000;
};

/// --gyro-datasheet: the gyro's scale factors and axes estimated (estimate_gyro_shape) with a MEMS
/// datasheet's prior, 0.5 % per axis and 0.3° per pair of axes (docs/accuracy.md, "A datasheet
/// prior"), that prior and the rest's bias weighed against the data as the covariance counts them;
/// E only where the motion determines it.
inline RefinedOptions with_gyro_datasheet(RefinedOptions r) {
  r.estimate_gyro_shape = true;
  r.gyro_axis_scale_sigma = 0.005;
  r.gyro_axis_skew_sigma = deg2rad(0.3);
  r.bias_prior_counted = r.gyro_axes_prior_counted = r.gyro_axes_determined_only = true;
  return r;
}

/// The paper's filters' options (Method::Ekf14, Method::Kf12).
struct FilterOptions {
  /// Magnetometer noise per axis (log units); NaN = 0.2 % of the field (docs/derivation.md).
  double measurement_sigma = std::numeric_limits<double>::quiet_NaN();
};

/// Options of calibrate(): what every method shares, then each method's own. Angles in radians.
struct CalibrateOptions {
  Method method = Method::Refined;
  std::optional<double> inclination;  ///< rad, guess (kf12: trusted)
  std::optional<double> heading0;     ///< rad, guess of the initial heading (kf12: trusted)
  double inclination_sigma = deg2rad(5.0);  ///< rad, uncertainty of the guess, used as a prior
  double heading0_sigma = deg2rad(15.0);    ///< rad
  /// refined: another magnetometer's estimate of ψ0 on the same log. ψ0 is the attitude's, not the
  /// compass's (one IMU, one field): held there, so that S's rotation about the vertical, which a
  /// level flight trades against ψ0, follows that compass's; its σ is counted in S's covariance.
  struct SharedHeading0 {
    double heading0 = 0, sigma = 0;  ///< rad
    int instance = 0;                ///< the magnetometer instance it came from
    std::string attitude;            ///< its AttitudeSourceRecord::chosen: ψ0 is that attitude's
  };
  std::optional<SharedHeading0> shared_heading0;
  std::optional<double> horizontal_field;  ///< m0 in log units; default from the data
  AttitudeSource attitude_source = AttitudeSource::Auto;
  /// Magnetometer samples used; unset: all. The attitude is still integrated from the log's first
  /// static period, so a segment need not start at rest (a magnet attached mid-log, say).
  std::optional<TimeWindow> window;
  AttitudeOptions attitude;
  /// refined/ekf14/kf12: detect a distortion that changes mid-log and, without --from/--to,
  /// calibrate on the segment with the most rotation (segments.hpp). false: --no-split.
  bool split_on_change = true;
  /// A calibration whose predicted heading error (1σ) at 30° tilt exceeds this (rad) is refused
  /// (exit 3) with the diagnosis, unless accept_poor: then it is delivered marked "poor"
  /// (--max-predicted-error, --accept-poor; docs/accuracy.md).
  double max_predicted_error = deg2rad(5.0);
  bool accept_poor = false;
  /// Where and when the log was recorded (--location, --date, or the log's GNSS): the World
  /// Magnetic Model then sets the inclination guess (with its σ) and m0, unless given above.
  FieldModelOptions field_model;
  RefinedOptions refined;
  FilterOptions filter;
  /// Take attitude.forward_body from the log (Log::reading.forward: +x for FRD firmware logs,
  /// +y for a CSV) rather than from the options: what the CLI does without --forward.
  bool forward_from_log = false;
};

/// Runs the chosen method. Throws InputError (exit 2) or DegenerateData (exit 3).
CalibrationResult calibrate(const Log& log, const CalibrateOptions& opt);

/// `ironcal calibrate LOG`: reads the log at `path` and calibrates it. The window of `log_opt`
/// (--from/--to) selects the magnetometer samples (it replaces opt.window) while the whole
/// log is read, so the attitude is integrated from its start; ground truth is read only for
/// AttitudeSource::GroundTruth. A compass other than the log's default one (log_opt.mag_instance
/// of a log with several) is calibrated with the default one's ψ0 (CalibrateOptions::
/// shared_heading0; refined, without opt.heading0), the default one calibrated first. Same
/// errors as read_log and calibrate.
CalibrationResult calibrate_log(const std::string& path, LogOptions log_opt, CalibrateOptions opt);

/// One magnetometer instance of `calibrate --mag all`: its calibration, or why it failed.
struct InstanceCalibration {
  int instance = -1;
  std::optional<CalibrationResult> result;
  std::string error;  ///< the InputError's or DegenerateData's message when result is unset
  bool degenerate = false;  ///< the failure was DegenerateData (exit 3), else InputError (exit 2)
};
/// calibrate_log for each magnetometer instance of the log (Log::mag_instances, in the log's
/// order; the default one first, the others with its ψ0 as calibrate_log does);
/// log_opt.mag_instance is ignored. One instance's failure is recorded in its entry and
/// the others go on. Throws what read_log throws when the log itself cannot be read, and
/// InputError for a log of one magnetometer stream (a CSV).
std::vector<InstanceCalibration> calibrate_log_instances(const std::string& path, LogOptions log_opt,
                                                         const CalibrateOptions& opt);

}  // namespace ironcal::app
