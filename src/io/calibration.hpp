// The calibration as a value: what every method returns, what the calibration JSON and the
// firmware exports carry (io/calibration_json.hpp, io/export.hpp), and what the reports show.
#pragma once

#include "io/log.hpp"
#include "io/firmware_orientation.hpp"

#include <Eigen/Core>
#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <vector>

namespace ironcal::app {

enum class Method { Refined, Ekf14, Kf12, Sphere, Ellipsoid };
const char* to_string(Method m);
Method parse_method(const std::string& name);  ///< throws InputError naming --method

/// A change of the distortion found in the samples, and the segments between the changes
/// (pipeline/segments.hpp detects them).
struct DistortionSegment {
  double from = 0, to = 0;  ///< s: the log's first sample or a change, to the next change or the last sample
  Eigen::Vector3d b = Eigen::Vector3d::Zero();  ///< hard iron of the shared-K fit (margins left out), log units
  double rotation = 0;      ///< how much φ varies, Σ |φ − φ̄|²: 0 at rest
  bool calibratable = false;  ///< has the turn and the tilt a calibration needs
  bool at_rest = false;       ///< hardly turned nor tilted
  long samples = 0;
};

struct SegmentDetection {
  std::vector<double> changes;              ///< s, in time order
  std::vector<DistortionSegment> segments;  ///< changes.size() + 1 of them
  int chosen = -1;                          ///< most rotation information (calibratable first)
  double use_from = 0, use_to = 0;          ///< the chosen segment less the margins (s)
  bool found() const { return !changes.empty(); }
};

/// The field that follows the battery current, b(t) = b + c·I(t) (pipeline/current_comp.hpp).
struct CurrentCoupling {
  Eigen::Vector3d per_ampere = Eigen::Vector3d::Zero();  ///< c, raw field units per A, body axes
  Eigen::Vector3d sigma = Eigen::Vector3d::Zero();       ///< 1σ of c, with the attitude held
  double amps_min = 0, amps_max = 0;                     ///< current range of the samples used
  int iterations = 0;                                    ///< refinements run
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

/// The attitude source calibrate() used: "gyro", "log" or "ground-truth", why, and where the
/// gyro's integral was checked against the log's attitude, their agreement (NaN: not checked).
struct AttitudeSourceRecord {
  std::string chosen, reason;
  int windows = 0;                  ///< windows of the check
  double window_s = 0;              ///< their length
  double rotation_rms_deg = std::numeric_limits<double>::quiet_NaN();  ///< gyro Δ vs log Δ, per window
  double tilt_rms_deg = std::numeric_limits<double>::quiet_NaN();      ///< at each window's end
  double imu_rate_hz = 0;           ///< median rate of the IMU samples, 0 without
};

/// refined: the log's calibration as a prior on S (pipeline/calibration_prior.hpp), and which of
/// S's coefficients the flight changed (moved more than the prior's σ, or determined to under half
/// of it) and which it kept at the prior.
struct PriorUse {
  std::string source;
  std::vector<std::string> kept, changed;
  std::vector<std::string> contradicted;  ///< of `changed`, those moved beyond the prior's σ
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
  /// refined: the covariance of [S, ψ0, tan θ] (the EKF's first 14 states) from the magnetometer's
  /// residuals alone, without the gyro's angle random walk, which is no state of the EKF.
  std::optional<Eigen::Matrix<double, 14, 14>> magnetometer_covariance;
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
  /// The body up the heading test's points stand on (`prediction`): the paper's +z, or, with the
  /// log's calibration as the prior, the up the vehicle rested with (FRD logs: −z).
  Eigen::Vector3d prediction_up = Eigen::Vector3d::UnitZ();
  std::string field_units = "log", source;  ///< of the log (Log::field_units, Log::source)
  int instance = -1;                         ///< Log::mag_instance: the compass this calibrates
  std::optional<std::uint32_t> device_id;    ///< Log::mag_device_id
  std::optional<CurrentCoupling> current;   ///< c of b + c·I, where --current estimated it
  bool poor = false;  ///< delivered beyond max_predicted_error_deg because accept_poor
  /// Delivered beyond max_predicted_error_deg with the log's calibration as the prior, which it is
  /// never worse than: "quality": "marginal" (poor takes precedence).
  bool marginal = false;
  /// Where the attitude came from and why (pipeline/attitude_choice.hpp); chosen empty: not recorded.
  AttitudeSourceRecord attitude_source;
  std::vector<std::string> warnings;  ///< what a user must act on
  std::vector<std::string> notes;     ///< what was read and done (Log::notes and the pipeline's)
  std::string log_path;
  LogReading reading;  ///< how the log was read (the JSON's "log_reading"), forward the axis used
  /// The orientation settings of the firmware log (firmware_orientation), for the exports.
  std::optional<FirmwareOrientation> firmware;
  /// The World Magnetic Model's total intensity (T) where the log's location was known.
  std::optional<double> model_total_field_tesla;
  /// refined: when the sample stamped t was measured, t − offset (s), and its 1σ.
  std::optional<double> magnetometer_time_offset_s, magnetometer_time_offset_sigma_s;
  /// refined: the common gyro scale correction δs (the rate is (1 + δs)× the gyro's) and its 1σ.
  std::optional<double> gyro_scale_correction, gyro_scale_correction_sigma;
  /// refined --gyro-matrix: the gyro rate correction E (the rate is (I + E)× the gyro's; scale
  /// factors and axis non-orthogonality) and each entry's 1σ.
  std::optional<Eigen::Matrix3d> gyro_rate_correction, gyro_rate_correction_sigma;
  /// refined: the correction's coefficients (GyroCorrection, strapdown.hpp), where any was estimated.
  std::optional<Eigen::Matrix<double, 6, 1>> gyro_correction;
  std::optional<PriorUse> prior;  ///< refined, when the log's calibration was the prior
};

}  // namespace ironcal::app
