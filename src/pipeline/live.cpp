#include "pipeline/live.hpp"

#include "ironcal/conventions.hpp"
#include "util/errors.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace ironcal::app {

namespace {

// The rest's field direction gives the EKF's inclination guess; the hard iron skews it, so it
// is kept off the singular tan θ = 0 and the pole.
constexpr double kMinGuessedIncl = 5 * kPi<double> / 180, kMaxGuessedIncl = 85 * kPi<double> / 180;
// Without a field at rest (no magnetometer sample yet), a mid-latitude dip.
constexpr double kDefaultIncl = 45 * kPi<double> / 180;

int heading_bin(double azimuth) {
  const double a = std::fmod(azimuth + 2 * kPi<double>, 2 * kPi<double>);
  return std::min(kCoverageBins - 1, static_cast<int>(a / (2 * kPi<double>) * kCoverageBins));
}

int seen(const std::array<bool, kCoverageBins>& bins) { return static_cast<int>(std::count(bins.begin(), bins.end(), true)); }

// "NAME: message" → "message": the advice names no file.
std::string without_source(const std::string& msg, const std::string& name) {
  const std::string prefix = name + ": ";
  return msg.compare(0, prefix.size(), prefix) == 0 ? msg.substr(prefix.size()) : msg;
}

double largest_predicted(const HeadingPrediction& p) {
  return deg2rad(std::max({p.rms_deg[0], p.rms_deg[1], p.rms_deg[2]}));
}

}  // namespace

const char* to_string(LivePhase p) {
  switch (p) {
    case LivePhase::Rest: return "rest";
    case LivePhase::LevelTurn: return "level turn";
    case LivePhase::TiltedTurn: return "tilted turn";
  }
  return "?";
}

LiveSession::LiveSession(const LiveOptions& opt, std::string name, std::string field_units) : opt_(opt) {
  log_.path = std::move(name);
  log_.field_units = std::move(field_units);
  log_.source = "csv";
  update_advice();
}

void LiveSession::add_imu(const ImuSample& s) {
  log_.imu.push_back(s);
  ++log_.data_rows;
  status_.t = s.t;
  ++status_.imu_samples;
  if (status_.aligned) track_motion(s);
  else watch_rest(s);
  update_advice();
}

void LiveSession::add_mag(const MagSample& s) {
  log_.mag.push_back(s);
  status_.t = std::max(status_.t, s.t);
  ++status_.mag_samples;
  if (!status_.aligned) {
    if (rest_.count > 0) rest_mag_sum_ += s.mag, ++rest_mag_count_;
  } else {
    if (!ekf_) {
      const Eigen::Vector3d m = rest_mag_count_ > 0 ? Eigen::Vector3d(rest_mag_sum_ / rest_mag_count_) : s.mag;
      const double norm = m.norm();
      const CalibrateOptions& c = opt_.calibrate;
      double incl = std::asin(std::clamp(-m.normalized().dot(up_body_), -1.0, 1.0));
      if (rest_mag_count_ == 0) incl = kDefaultIncl;
      incl = std::copysign(std::clamp(std::abs(incl), kMinGuessedIncl, kMaxGuessedIncl), incl);
      if (c.inclination) incl = *c.inclination;
      ekf_params_.horizontal_field = c.horizontal_field ? *c.horizontal_field : norm * std::cos(incl);
      ekf_params_.measurement_sigma = 0.002 * norm;  // as the calibrate pipeline's filter_setup
      ekf_params_.prior_sigma_offset = norm;
      ekf_ = ekf14_init<double>(ekf_params_, c.heading0.value_or(0.0), incl);
    }
    // The attitude when the sample was measured, by the accepted calibration's time offset.
    const double tau = calibration_ ? calibration_->magnetometer_time_offset_s.value_or(0.0) : 0.0;
    const Eigen::Quaterniond q = strapdown_.q_b2t * quat_exp<double>(-tau * strapdown_.last_rate);
    ekf14_step<double>(*ekf_, ekf_params_, q, s.mag);
    status_.ekf_inclination = ekf14_inclination(*ekf_);
    status_.ekf_heading0 = wrap_pi((*ekf_).x(kHeading0));
    if (!status_.done && s.t >= next_refine_t_) {
      refine();
      next_refine_t_ = s.t + opt_.refine_every_s;
    }
  }
  update_advice();
}

void LiveSession::watch_rest(const ImuSample& s) {
  const StaticDetectorParams<double>& p = opt_.calibrate.attitude.static_detector;
  if (static_detector_step<double>(rest_, p, s.t, s.gyro, s.accel)) {
    status_.rest_s = static_duration(rest_);
    return;
  }
  if (static_duration(rest_) < p.min_duration) {  // moved too early: look for a rest from here
    rest_ = {};
    rest_mag_sum_.setZero();
    rest_mag_count_ = 0;
    static_detector_step<double>(rest_, p, s.t, s.gyro, s.accel);
    status_.rest_s = 0;
    return;
  }
  // Aligned on the rest, at heading 0 as the pipeline's strapdown (the EKF estimates ψ0).
  const Eigen::Vector3d bias = rest_.gyro_sum / rest_.count, force = rest_.accel_sum / rest_.count;
  up_body_ = force.normalized();
  const Eigen::Quaterniond q0 = align<double>(force, 0.0, opt_.calibrate.attitude.forward_body);
  strapdown_ = strapdown_start<double>(rest_.t_last, q0, bias, bias);
  last_q_ = q0;
  status_.aligned = true;
  next_refine_t_ = s.t + opt_.refine_every_s;
  track_motion(s);
}

void LiveSession::track_motion(const ImuSample& s) {
  strapdown_step<double>(strapdown_, s.t, s.gyro);
  const Eigen::Quaterniond& q = strapdown_.q_b2t;
  // The measures of summarize_motion (motion.cpp): nav-frame yaw increments, tilt of the up axis.
  const double dyaw = std::abs(quat_log<double>(Eigen::Quaterniond(q * last_q_.conjugate())).z());
  last_q_ = q;
  const Eigen::Vector3d up = q.conjugate() * Eigen::Vector3d::UnitZ();
  status_.tilt = std::acos(std::clamp(up.dot(up_body_), -1.0, 1.0));
  // Heading of a body axis level at rest, for the coverage bins.
  Eigen::Vector3d ref = opt_.calibrate.attitude.forward_body - opt_.calibrate.attitude.forward_body.dot(up_body_) * up_body_;
  if (ref.norm() < 0.2) ref = up_body_.unitOrthogonal();
  const Eigen::Vector3d v = q * ref.normalized();
  const int bin = heading_bin(std::atan2(v.x(), v.y()));
  const bool tilted = status_.tilt >= opt_.tilted_above;
  (tilted ? status_.tilted_turn : status_.level_turn) += dyaw;
  (tilted ? tilted_seen_ : level_seen_)[bin] = true;
  status_.level_bins = seen(level_seen_);
  status_.tilted_bins = seen(tilted_seen_);
  status_.phase = tilted ? LivePhase::TiltedTurn : LivePhase::LevelTurn;
}

void LiveSession::refine() {
  ++status_.refinements;
  try {
    CalibrationResult r = calibrate(log_, opt_.calibrate);
    status_.accepted = !r.poor;
    status_.refusal = r.poor ? "the calibration is poor (beyond --max-predicted-error)" : "";
    status_.predicted_error.reset();
    if (r.prediction.available) status_.predicted_error = largest_predicted(r.prediction);
    status_.done = status_.accepted && status_.predicted_error && *status_.predicted_error < opt_.target;
    if (status_.accepted) {
      reseed_ekf(r);
      calibration_ = std::move(r);
    }
  } catch (const DegenerateData& e) {  // not yet: the message says what is missing
    status_.accepted = false;
    status_.refusal = without_source(e.what(), log_.path);
  } catch (const InputError& e) {  // too little of a log so far for the pipeline's own checks
    status_.accepted = false;
    status_.refusal = without_source(e.what(), log_.path);
  }
}

// The EKF carries on from an accepted refinement, with its uncertainty (the cross terms of S
// with ψ0 and θ left out; the magnetometer's part: the EKF takes the attitude as exact, and given
// the attitude's random walk as S's uncertainty it follows the drift), as an AHRS would take a
// better calibration in flight.
void LiveSession::reseed_ekf(const CalibrationResult& r) {
  if (!ekf_ || !r.has_field) return;
  ekf_params_.horizontal_field = r.horizontal_field;
  Ekf14State<double> s = ekf14_init<double>(ekf_params_, r.heading0, r.inclination, r.S);
  if (r.S_covariance && r.heading0_sigma && r.inclination_sigma) {
    const double sec2 = 1 + std::tan(r.inclination) * std::tan(r.inclination);  // d tanθ / dθ
    Ekf14Matrix<double> P = Ekf14Matrix<double>::Zero();
    P.topLeftCorner<12, 12>() = *r.S_covariance;
    P(kHeading0, kHeading0) = *r.heading0_sigma * *r.heading0_sigma;
    P(kTanIncl, kTanIncl) = (*r.inclination_sigma * sec2) * (*r.inclination_sigma * sec2);
    if (r.magnetometer_covariance) {  // the same order (refined.cpp asserts it)
      P.topLeftCorner<12, 12>() = r.magnetometer_covariance->topLeftCorner<12, 12>();
      P(kHeading0, kHeading0) = (*r.magnetometer_covariance)(kHeading0, kHeading0);
      P(kTanIncl, kTanIncl) = (*r.magnetometer_covariance)(kTanIncl, kTanIncl);
    }
    ekf14_set_covariance(s, P);  // refused (not positive definite): the prior of ekf14_init stays
  }
  ekf_ = s;
  status_.ekf_inclination = ekf14_inclination(*ekf_);
  status_.ekf_heading0 = wrap_pi((*ekf_).x(kHeading0));
}

void LiveSession::update_advice() {
  LiveStatus& st = status_;
  char b[200];
  if (st.done) {
    st.advice = "done";
  } else if (!st.aligned) {
    const double more = opt_.advised_rest_s - st.rest_s;
    if (st.imu_samples == 0) st.advice = "put the device down, level, and keep it still";
    else if (more > 0) std::snprintf(b, sizeof b, "keep the device still and level (%.0f s more)", std::ceil(more)), st.advice = b;
    else st.advice = "turn it slowly one full turn about the vertical";
  } else {
    const bool tilted = st.phase == LivePhase::TiltedTurn;
    const int level_left = 10 * (kCoverageBins - st.level_bins), tilted_left = 10 * (kCoverageBins - st.tilted_bins);
    if (level_left > 0 && !tilted) {
      std::snprintf(b, sizeof b, "keep turning level: %d° more", level_left), st.advice = b;
    } else if (tilted_left > 0 && tilted) {
      std::snprintf(b, sizeof b, "keep turning tilted: %d° more%s", tilted_left,
                    level_left > 0 ? ", then level it and turn once more" : "");
      st.advice = b;
    } else if (tilted_left > 0) {
      st.advice = "tilt about 30° and turn once more";
    } else if (level_left > 0) {
      st.advice = "level it and turn one full turn";
    } else if (!st.refusal.empty()) {
      st.advice = "turn once more, level or tilted (" + st.refusal + ")";
    } else if (st.predicted_error) {
      std::snprintf(b, sizeof b, "turn once more, level or tilted: the predicted error is above the %.3g° target",
                    rad2deg(opt_.target));
      st.advice = b;
    } else {
      st.advice = "keep turning while it refines";
    }
  }
}

LiveStatus LiveSession::status() const { return status_; }

std::optional<Eigen::Matrix<double, 3, 4>> LiveSession::ekf_calibration() const {
  if (!ekf_) return std::nullopt;
  return ekf14_calibration(*ekf_);
}

CalibrationResult LiveSession::finish() {
  if (status_.done) return *calibration_;
  if (log_.mag.empty())
    throw DegenerateData(log_.path + ": the input ended before any magnetometer sample: keep the device still for a few "
                         "seconds, turn it one full turn level, tilt about 30° and turn once more");
  refine();
  update_advice();
  if (calibration_) return *calibration_;
  throw DegenerateData(log_.path + ": " + status_.refusal);
}

}  // namespace ironcal::app
