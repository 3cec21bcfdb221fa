#include "pipeline/attitude.hpp"
#include "pipeline/given_attitude.hpp"

#include "util/errors.hpp"
#include "util/memory.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace ironcal::app {
namespace {

/// slerp, with the endpoints exact and a normalised lerp for the small angles between two IMU
/// samples (its error is below 1e-7 rad under 0.03 rad), which spares an acos and two sines.
Eigen::Quaterniond interpolate(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b, double t) {
  if (t <= 0) return a;
  if (t >= 1) return b;
  const double d = a.dot(b);
  if (std::abs(d) < 0.9999) return a.slerp(t, b);
  const double s = d < 0 ? -1.0 : 1.0;
  return Eigen::Quaterniond((1 - t) * a.coeffs() + s * t * b.coeffs()).normalized();
}

}  // namespace

Alignment align_on_static_start(const Log& log, const AttitudeOptions& opt) {
  StaticDetectorState<double> st;
  for (const ImuSample& s : log.imu)
    if (!static_detector_step(st, opt.static_detector, s.t, s.gyro, s.accel)) break;
  const double duration = static_duration(st);
  if (log.imu.empty() || duration < opt.static_detector.min_duration) {
    char msg[256];
    std::snprintf(msg, sizeof msg,
                  "%s: no static period to align on (%.2f s at rest at the start, %.1f s needed): "
                  "hold the device still for a few seconds before the first turn",
                  log.path.c_str(), duration, opt.static_detector.min_duration);
    throw DegenerateData(msg);
  }
  Alignment al;
  al.t_start = st.t_first;
  al.t_static_end = st.t_last;
  // The detector ends a little after the motion starts: average without the period's last part.
  const double t_use = st.t_last - std::min(opt.static_trim_s, 0.2 * duration);
  Eigen::Vector3d gyro_sum = Eigen::Vector3d::Zero(), accel_sum = Eigen::Vector3d::Zero();
  Eigen::Vector3d gyro_sq = Eigen::Vector3d::Zero();
  for (const ImuSample& s : log.imu) {
    if (s.t > t_use) break;
    gyro_sum += s.gyro;
    gyro_sq += s.gyro.cwiseAbs2();
    accel_sum += s.accel;
    ++al.static_samples;
  }
  const double n = al.static_samples;
  al.gyro_bias = gyro_sum / n;
  al.gyro_bias_sigma = ((gyro_sq / n - al.gyro_bias.cwiseAbs2()).cwiseMax(0.0) / n).cwiseSqrt();
  al.mean_specific_force = accel_sum / al.static_samples;
  al.q0 = align<double>(al.mean_specific_force, 0.0, opt.forward_body);
  al.rest_from = al.t_start;
  al.rest_to = al.t_static_end;
  al.static_start = al.bias_from_rest = true;
  return al;
}

namespace {

/// The body rate that turns q_from into q_to in dt (rad/s, body axes); zero for dt ≤ 0.
Eigen::Vector3d body_rate(const Eigen::Quaterniond& q_from, const Eigen::Quaterniond& q_to, double dt) {
  return dt > 0 ? Eigen::Vector3d(quat_log<double>(q_from.conjugate() * q_to) / dt) : Eigen::Vector3d::Zero();
}

/// The quasi-static samples whose specific force is taken for gravity when a chain has no rest.

/// One chain of the integration (integrate_observations).
struct ChainRun {
  const Log& log;
  const AttitudeOptions& opt;
  const Eigen::Vector3d& gyro_bias;
  std::vector<std::string>& warnings;
  std::vector<Observation>& out;

  /// Integrates `c` from q_start; with `relative`, also returns the correction C that makes the
  /// tilt at the anchor gravity's (q = C·q_rel, G = C·(G_rel − G_rel(t_anchor))).
  void run(const AttitudeChain& c, int index, const Eigen::Quaterniond& q_start, bool relative) {
    const size_t first_out = out.size();
    size_t i = std::lower_bound(log.imu.begin(), log.imu.end(), c.t_from, [](const ImuSample& s, double t) { return s.t < t; }) -
               log.imu.begin();
    if (i >= log.imu.size() || log.imu[i].t > c.t_to) return;
    StrapdownState<double> sd = strapdown_start<double>(log.imu[i].t, q_start, gyro_bias, log.imu[i].gyro);
    size_t m = std::lower_bound(log.mag.begin(), log.mag.end(), c.t_from, [](const MagSample& s, double t) { return s.t < t; }) -
               log.mag.begin();
    Eigen::Quaterniond q_prev = sd.q_b2t, q_anchor = sd.q_b2t;
    Eigen::Matrix3d g_prev = sd.bias_sensitivity, g_anchor = Eigen::Matrix3d::Zero();
    bool anchor_seen = c.t_anchor <= sd.t;
    // Without a quasi-static sample, every sample: linear accelerations average out over a chain.
    Eigen::Vector3d gravity_sum = Eigen::Vector3d::Zero(), specific_force_sum = Eigen::Vector3d::Zero();
    auto add_gravity = [&](const ImuSample& s) {
      if (!relative || c.anchored_at_rest) return;
      const Eigen::Vector3d f = sd.q_b2t * s.accel;
      specific_force_sum += f;
      if (quasi_static(s, gyro_bias, opt)) gravity_sum += f;
    };
    add_gravity(log.imu[i]);
    double t_prev = sd.t;
    auto emit_until = [&](double t_now) {
      for (; m < log.mag.size() && log.mag[m].t <= t_now; ++m) {
        if (m % std::max<std::size_t>(opt.mag_stride, 1) != 0) continue;
        const double t_mag = log.mag[m].t;
        const double span = t_now - t_prev;
        const double a = span > 0 ? (t_mag - t_prev) / span : 1.0;
        Observation o;
        o.t = t_mag;
        o.m_raw = log.mag[m].mag;
        o.q_b2t = interpolate(q_prev, sd.q_b2t, a);
        o.bias_sensitivity = (1 - a) * g_prev + a * sd.bias_sensitivity;
        o.omega = body_rate(q_prev, sd.q_b2t, span);
        o.line = log.mag[m].line;
        o.chain = index;
        out.push_back(o);
      }
    };
    emit_until(sd.t);
    for (++i; i < log.imu.size() && log.imu[i].t <= c.t_to; ++i) {
      const ImuSample& s = log.imu[i];
      if (s.t - sd.t > opt.max_gap_s) {
        char msg[256];
        std::snprintf(msg, sizeof msg,
                      "%s:%d: gap of %.3f s in the IMU stream at t = %.3f s (more than %.2f s cannot be "
                      "integrated): samples after it are not used",
                      log.path.c_str(), s.line, s.t - sd.t, sd.t, opt.max_gap_s);
        warnings.push_back(msg);
        break;
      }
      q_prev = sd.q_b2t;
      g_prev = sd.bias_sensitivity;
      t_prev = sd.t;
      if (opt.bias_sensitivity) strapdown_step<double>(sd, s.t, s.gyro);
      else strapdown_attitude_step<double>(sd, s.t, s.gyro);
      if (!anchor_seen && sd.t >= c.t_anchor) {
        anchor_seen = true;
        q_anchor = sd.q_b2t;
        g_anchor = sd.bias_sensitivity;
      }
      add_gravity(s);
      emit_until(sd.t);
    }
    if (!relative) return;
    // The tilt at the anchor: the rest's specific force, or the chain's averaged gravity.
    Eigen::Quaterniond C;
    if (c.anchored_at_rest)
      C = align<double>(c.rest_specific_force, 0.0, opt.forward_body) * q_anchor.conjugate();
    else
      C = align<double>(gravity_sum.squaredNorm() > 0 ? gravity_sum
                        : specific_force_sum.squaredNorm() > 0 ? specific_force_sum : Eigen::Vector3d::UnitZ(),
                        0.0, opt.forward_body);
    const Eigen::Matrix3d Cm = C.toRotationMatrix();
    for (size_t k = first_out; k < out.size(); ++k) {
      out[k].q_b2t = (C * out[k].q_b2t).normalized();
      out[k].bias_sensitivity = Cm * (out[k].bias_sensitivity - g_anchor);
    }
  }
};

}  // namespace

IntegratedObservations integrate_observations(const Log& log, const Alignment& al, const Eigen::Vector3d& gyro_bias,
                                              const AttitudeOptions& opt) {
  IntegratedObservations result;
  std::vector<Observation>& out = result.obs;
  reserve_huge(out, log.mag.size() / std::max<std::size_t>(opt.mag_stride, 1) + 1, true);
  ChainRun run{log, opt, gyro_bias, result.warnings, out};
  if (al.chains.empty()) {  // the paper's case: one chain from the static start
    AttitudeChain c;
    c.t_from = c.t_anchor = al.t_start;
    run.run(c, 0, al.q0, false);
    return result;
  }
  for (size_t k = 0; k < al.chains.size(); ++k) {
    const AttitudeChain& c = al.chains[k];
    // A rest at the chain's start aligns it directly, as the paper does.
    if (c.anchored_at_rest && c.t_anchor <= c.t_from)
      run.run(c, static_cast<int>(k), align<double>(c.rest_specific_force, 0.0, opt.forward_body), false);
    else
      run.run(c, static_cast<int>(k), Eigen::Quaterniond::Identity(), true);
  }
  return result;
}

bool quasi_static(const ImuSample& s, const Eigen::Vector3d& gyro_bias, const AttitudeOptions& opt) {
  return std::abs(s.accel.norm() - opt.gravity) < opt.quasi_static_accel &&
         (s.gyro - gyro_bias).squaredNorm() < opt.quasi_static_rate * opt.quasi_static_rate;
}

std::vector<Observation> ground_truth_observations(const Log& log, bool moving_only) {
  return given_attitude_observations(log, log.truth, kGroundTruthMaxGap, moving_only);
}

std::vector<Observation> given_attitude_observations(const Log& log, const std::vector<TruthSample>& att,
                                                     double max_gap_s, bool moving_only) {
  std::vector<Observation> out;
  out.reserve(log.mag.size());  // at most one per sample: no regrowth copies of a long log
  for_each_given_attitude(log, att, max_gap_s, moving_only, [&](const Observation& o) { out.push_back(o); });
  return out;
}

void for_each_given_attitude(const Log& log, const std::vector<TruthSample>& att, double max_gap_s, bool moving_only,
                             const std::function<void(const Observation&)>& each, std::size_t mag_stride) {
  size_t j = 0;
  const size_t step = std::max<size_t>(mag_stride, 1);
  for (size_t i = 0; i < log.mag.size(); i += step) {
    const MagSample& m = log.mag[i];
    while (j + 1 < att.size() && att[j + 1].t < m.t) ++j;
    if (j + 1 >= att.size()) break;
    const TruthSample &a = att[j], &b = att[j + 1];
    if (m.t < a.t || b.t - a.t > max_gap_s) continue;  // the attitude is lost around this sample
    if (moving_only && !(a.moving && b.moving)) continue;
    Observation o;
    o.t = m.t;
    o.m_raw = m.mag;
    o.q_b2t = a.q_b2t.slerp(b.t > a.t ? (m.t - a.t) / (b.t - a.t) : 0.0, b.q_b2t);
    o.bias_sensitivity.setZero();
    o.omega = body_rate(a.q_b2t, b.q_b2t, b.t - a.t);
    o.line = m.line;
    each(o);
  }
}

}  // namespace ironcal::app
