// The pipeline: log → static detection and alignment → attitude stream → estimator → result.
#pragma once

#include "attitude.hpp"
#include "log.hpp"
#include "log_csv.hpp"
#include "pipeline/current_comp.hpp"
#include "pipeline/field_prior.hpp"
#include "segments.hpp"

#include <optional>
#include <string>
#include <vector>

namespace ironcal::app {

enum class Method { Refined, Ekf14, Kf12, Sphere, Ellipsoid };
const char* to_string(Method m);
Method parse_method(const std::string& name);  ///< throws InputError naming --method

/// Where the attitude of each magnetometer sample comes from.
/// Where the attitude of each magnetometer sample comes from: the IMU's gyros (strapdown), the
/// log's ground truth (gt_q*), or the flight controller's own estimate (Log::fc_attitude), whose
/// heading itself came from this magnetometer (docs/logs.md).
enum class AttitudeSource { Strapdown, GroundTruth, FlightController };

struct CalibrateOptions {
  Method method = Method::Refined;
  std::optional<double> inclination_deg;     ///< guess (kf12: trusted)
  std::optional<double> heading0_deg;        ///< guess (kf12: trusted)
  double inclination_sigma_deg = 5;          ///< uncertainty of the guess, used as a prior
  double heading0_sigma_deg = 15;
  std::optional<double> horizontal_field;    ///< m0 in log units; default from the data
  bool estimate_gyro_bias = true;            ///< refined: jointly with the 14 parameters
  double gate_chi2 = 16.27;                  ///< refined: χ²(3) at 0.999; 0 = keep every sample
  int max_iterations = 30;
  AttitudeSource attitude_source = AttitudeSource::Strapdown;
  /// Magnetometer samples used (s). The attitude is still integrated from the log's first
  /// static period, so a segment need not start at rest (a magnet attached mid-log, say).
  double from = -std::numeric_limits<double>::infinity(), to = std::numeric_limits<double>::infinity();
  AttitudeOptions attitude;
  /// refined/ekf14/kf12: detect a distortion that changes mid-log and, without --from/--to,
  /// calibrate on the segment with the most rotation (segments.hpp). false: --no-split.
  bool split_on_change = true;
  /// refined: consecutive samples within 0.6° of attitude (a rest, a slow turn) count as at
  /// most 3 samples, since they share one spot of the field and one attitude error (refined.cpp);
  /// false: every sample counts in full (--weight-by-time).
  bool weight_by_attitude = true;
  /// A calibration whose predicted heading error (1σ) at 30° tilt exceeds this is refused (exit 3)
  /// with the diagnosis, unless accept_poor: then it is delivered marked "poor" (--max-predicted-error,
  /// --accept-poor; docs/accuracy.md).
  double max_predicted_error_deg = 5;
  bool accept_poor = false;
  /// Where and when the log was recorded (--location, --date, or the log's GNSS): the World
  /// Magnetic Model then sets the inclination guess (with its σ) and m0, unless given above.
  FieldModelOptions field_model;
  /// refined: estimate the field that follows the battery current, b(t) = b + c·I(t) (--current;
  /// pipeline/current_comp.hpp). Needs the log's current stream.
  bool current_compensation = false;
  /// refined: turn current_compensation on by itself when the log's current varies (σ ≥ 1 A over
  /// the magnetometer samples), since a drone's wires then move the field (--no-current: off).
  bool current_auto = true;
  /// ekf14/kf12 tuning; NaN = derived from the data (docs/derivation.md).
  double measurement_sigma = std::numeric_limits<double>::quiet_NaN();
};

/// A time range of rejected samples (s).
struct TimeRange {
  double from = 0, to = 0;
  int samples = 0;
};

/// Predicted heading error (1-σ RMS over the 12 points of the heading test at tilts 0/30/60),
/// propagated from the covariance of S at the estimated field (pipeline/heading_prediction.hpp).
struct HeadingPrediction {
  bool available = false;
  double tilt_deg[3] = {0, 30, 60};
  double rms_deg[3] = {0, 0, 0};
};

struct CalibrationResult {
  Method method = Method::Refined;
  Eigen::Matrix<double, 3, 4> S;
  Eigen::Matrix3d k;
  Eigen::Vector3d b;
  bool has_field = false;                 ///< heading0 / inclination estimated or used
  double heading0 = 0, inclination = 0;   ///< rad
  double horizontal_field = 1;            ///< m0 that S maps to
  std::optional<double> heading0_sigma, inclination_sigma;  ///< rad, 1-σ
  std::optional<Eigen::Matrix<double, 3, 4>> S_sigma;
  std::optional<Eigen::Matrix<double, 12, 12>> S_covariance;
  std::optional<Eigen::Vector3d> gyro_bias, gyro_bias_sigma;  ///< rad/s
  double residual_rms = 0;                ///< per axis, log units (field-model residual)
  long samples_used = 0, samples_rejected = 0;
  int iterations = 0;
  std::vector<TimeRange> rejected_ranges;
  bool change_detection_ran = false;
  SegmentDetection distortion;            ///< changes of the distortion found in the samples
  std::optional<TimeRange> segment_used;  ///< set when the changes made calibrate() cut the log
  double static_period_s = 0;
  double downweighted_s = 0;  ///< refined: time in runs of samples weighted down (weight_by_attitude)
  /// refined: the parameter group the information matrix determines worst, and its condition
  /// number (correlation-normalised), for diagnoses of marginal motion.
  std::string weakest_parameters;
  double information_condition = 0;
  /// The magnetometer's noise per axis at rest (log units; NaN without a rest), and what limits
  /// the accuracy: "motion" (the information matrix), "fit" (residuals above the noise), or "".
  double noise_at_rest = std::numeric_limits<double>::quiet_NaN();
  std::string limited_by;
  HeadingPrediction prediction;  ///< computed once, from S_covariance, when calibrate() has one
  std::string field_units = "log", source;  ///< of the log (Log::field_units, Log::source)
  std::optional<CurrentCoupling> current;   ///< c of b + c·I, where --current estimated it
  bool poor = false;  ///< delivered beyond max_predicted_error_deg because accept_poor
  std::vector<std::string> warnings;
  std::string log_path;
};

/// Runs the chosen method. Throws InputError (exit 2) or DegenerateData (exit 3).
CalibrationResult calibrate(const Log& log, const CalibrateOptions& opt);

/// `ironcal calibrate LOG`: reads the log at `path` and calibrates it. The window of `log_opt`
/// (--from/--to) selects the magnetometer samples (it replaces opt.from/opt.to) while the whole
/// log is read, so the attitude is integrated from its start; ground truth is read only for
/// AttitudeSource::GroundTruth. Same errors as read_log and calibrate.
CalibrationResult calibrate_log(const std::string& path, LogOptions log_opt, CalibrateOptions opt);

}  // namespace ironcal::app
