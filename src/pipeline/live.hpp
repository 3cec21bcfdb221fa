// Streaming calibration, as the paper intends it inside an AHRS (`ironcal live`, docs/live.md).
//
// Samples arrive one at a time. Until the device has rested (the static detector of
// strapdown.hpp), the session only watches; at the first motion after a rest it aligns on it
// (gyro bias, roll and pitch) and from then on integrates the strapdown attitude at each IMU
// sample and runs the paper's 14-state EKF (ekf14.hpp) at each magnetometer sample. Every
// `refine_every_s` of log time it runs the full pipeline, `calibrate()` (default method refined),
// on all samples so far: its predicted heading error, or its refusal, says how far the user is.
// The session is done when a refinement is accepted with a predicted error below the target.
//
// Everything is driven by the samples' own times, never by a clock, so a log piped in at full
// speed gives the same result as the same log arriving in real time.
//
// What the user sees (LiveStatus): the phase (rest, level turn, tilted turn), the turn swept in
// each, the coverage (10° heading bins visited level and tilted), the predicted error and advice.
#pragma once

#include "io/log.hpp"
#include "ironcal/ekf14.hpp"
#include "ironcal/strapdown.hpp"
#include "pipeline/calibrate.hpp"

#include <array>

#include <optional>
#include <string>

namespace ironcal::app {

struct LiveOptions {
  /// The refinement's options (method, priors, --max-predicted-error, ...), as `calibrate` takes them.
  CalibrateOptions calibrate;
  /// Done when the predicted heading error (1σ, the largest of tilts 0/30/60°) is below this (rad).
  double target = deg2rad(1.0);
  /// Log time between two refinements (s): the refinement costs O(samples so far).
  double refine_every_s = 2;
  /// Above this tilt from the rest's attitude the device counts as tilted (rad): summarize_motion's 10°.
  double tilted_above = deg2rad(10.0);
  /// A rest this long (s) is advised before turning; the detector accepts its min_duration.
  double advised_rest_s = 3;
};

enum class LivePhase { Rest, LevelTurn, TiltedTurn };
const char* to_string(LivePhase p);  ///< "rest", "level turn", "tilted turn"

/// Heading bins of the coverage: 36 of 10° level and as many tilted.
constexpr int kCoverageBins = 36;

struct LiveStatus {
  double t = 0;                      ///< log time of the last sample (s)
  LivePhase phase = LivePhase::Rest;
  bool aligned = false;              ///< a rest was seen and the attitude runs from it
  double rest_s = 0;                 ///< duration of the current (or the aligning) rest
  double tilt = 0;                   ///< now, from the rest's attitude (rad)
  double level_turn = 0, tilted_turn = 0;  ///< heading swept level and tilted (rad, |Δψ| summed)
  int level_bins = 0, tilted_bins = 0;     ///< of kCoverageBins each
  double coverage() const { return (level_bins + tilted_bins) / (2.0 * kCoverageBins); }  ///< 0..1
  /// The last refinement's predicted heading error (1σ, largest over tilts 0/30/60°, rad);
  /// unset before the first refinement that gave one.
  std::optional<double> predicted_error;
  bool accepted = false;             ///< the last refinement delivered a calibration
  std::string refusal;               ///< why the last refinement refused (its DegenerateData message)
  int refinements = 0;
  long mag_samples = 0, imu_samples = 0;
  std::optional<double> ekf_inclination, ekf_heading0;  ///< the EKF's estimates now (rad)
  bool done = false;                 ///< accepted and predicted_error < target
  std::string advice;                ///< what to do next, one sentence
};

class LiveSession {
 public:
  /// `name` stands for the source in messages and CalibrationResult::log_path.
  LiveSession(const LiveOptions& opt, std::string name, std::string field_units = "log");

  /// Samples in time order (as LogCsvLines gives them): body axes, SI units (log.hpp).
  void add_imu(const ImuSample& s);
  void add_mag(const MagSample& s);

  LiveStatus status() const;
  bool done() const { return status_.done; }
  /// The last accepted refinement (the one that made the session done, once it is).
  const std::optional<CalibrationResult>& calibration() const { return calibration_; }
  /// The EKF's calibration now (eq. 2), once aligned: the paper's estimate between refinements,
  /// which starts again from each accepted one.
  std::optional<Eigen::Matrix<double, 3, 4>> ekf_calibration() const;

  /// The input has ended (EOF, Ctrl-C): the calibration of all samples so far. Refines once more
  /// unless done. Throws DegenerateData saying what motion is missing when none can be had.
  CalibrationResult finish();

  /// The samples so far as a Log, as the refinement sees them.
  const Log& log() const { return log_; }

 private:
  void watch_rest(const ImuSample& s);
  void track_motion(const ImuSample& s);
  void refine();
  void reseed_ekf(const CalibrationResult& r);
  void update_advice();

  LiveOptions opt_;
  Log log_;
  LiveStatus status_;
  std::optional<CalibrationResult> calibration_;
  // Rest detection and the strapdown attitude since the aligning rest.
  StaticDetectorState<double> rest_;
  Eigen::Vector3d rest_mag_sum_ = Eigen::Vector3d::Zero();
  int rest_mag_count_ = 0;
  StrapdownState<double> strapdown_;
  Eigen::Vector3d up_body_ = Eigen::Vector3d::UnitZ();  ///< the rest's up, body axes
  Eigen::Quaterniond last_q_ = Eigen::Quaterniond::Identity();
  std::array<bool, kCoverageBins> level_seen_{}, tilted_seen_{};
  std::optional<Ekf14State<double>> ekf_;  ///< set at the alignment
  Ekf14Params<double> ekf_params_;
  double next_refine_t_ = 0;
};

/// One progress line (for a pipe, once a second of log time): time, phase, turn, coverage,
/// predicted error and advice.
std::string format_live_line(const LiveStatus& st, const LiveOptions& opt);
/// The block `ironcal live` redraws in place on a terminal, lines ending in '\n'.
std::string format_live_block(const LiveStatus& st, const LiveOptions& opt);

}  // namespace ironcal::app
