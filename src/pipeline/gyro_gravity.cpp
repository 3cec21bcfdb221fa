#include "pipeline/gyro_gravity.hpp"

#include "ironcal/conventions.hpp"
#include "util/errors.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace ironcal::app {
namespace {

/// The accelerometer's direction at IMU sample i, averaged with its neighbours against noise.
Eigen::Vector3d gravity_direction(const Log& log, size_t i) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (size_t k = i > 0 ? i - 1 : i; k <= std::min(i + 1, log.imu.size() - 1); ++k) sum += log.imu[k].accel;
  return sum.normalized();
}

Eigen::Vector3d mapped(const GyroAxes& a, const Eigen::Vector3d& g) {
  return Eigen::Vector3d(a.sign[0] * g[a.source[0]], a.sign[1] * g[a.source[1]], a.sign[2] * g[a.source[2]]);
}

}  // namespace

WindowRotation integrate_window(const Log& log, size_t begin, size_t end, const GyroAxes& axes,
                                const Eigen::Vector3d& bias, size_t stride) {
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();
  Eigen::Vector3d prev = mapped(axes, log.imu[begin].gyro) - bias;
  for (size_t j = begin, k = std::min(begin + stride, end - 1); j < k; j = k, k = std::min(k + stride, end - 1)) {
    const Eigen::Vector3d rate = mapped(axes, log.imu[k].gyro) - bias;
    const double dt = log.imu[k].t - log.imu[j].t;
    q = (q * quat_exp<double>(0.5 * (rate + prev) * dt)).normalized();
    sum += q.toRotationMatrix() * dt;
    prev = rate;
  }
  WindowRotation w;
  w.dR = q.toRotationMatrix();
  w.J = w.dR.transpose() * sum;
  return w;
}

std::string to_string(const GyroAxes& a) {
  std::string s;
  for (int i = 0; i < 3; ++i) s += std::string(i ? "," : "") + (a.sign[i] < 0 ? "-" : "") + char('x' + a.source[i]);
  return s;
}

std::vector<std::pair<size_t, size_t>> gravity_windows(const Log& log, const AttitudeOptions& opt,
                                                       const GravityWindowOptions& w, size_t stride) {
  std::vector<std::pair<size_t, size_t>> out;
  if (log.imu.size() < 3) return out;
  const double duration = log.imu.back().t - log.imu.front().t;
  const double spacing = std::max(w.length_s, duration / w.max_windows);
  const Eigen::Vector3d no_bias = Eigen::Vector3d::Zero();
  AttitudeOptions loose = opt;
  loose.quasi_static_rate = 1e9;  // the ends' rate does not matter: only their gravity does
  double next_start = log.imu.front().t;
  for (size_t b = 1; b + 1 < log.imu.size(); b += stride) {
    if (log.imu[b].t < next_start || !quasi_static(log.imu[b], no_bias, loose)) continue;
    size_t e = b + 1;
    bool crosses = false;
    while (e + 1 < log.imu.size() && log.imu[e].t < log.imu[b].t + w.length_s) {
      crosses |= log.imu[e].t - log.imu[e - 1].t > opt.max_gap_s || log.gyro_saturated_at(log.imu[e].t);
      ++e;
    }
    if (crosses || e + 1 >= log.imu.size() || !quasi_static(log.imu[e], no_bias, loose)) continue;
    out.emplace_back(b, e + 1);
    next_start = log.imu[b].t + spacing;
  }
  return out;
}

double gravity_disagreement(const Log& log, const std::vector<std::pair<size_t, size_t>>& windows,
                            const GyroAxes& axes, const Eigen::Vector3d& bias, int* informative, size_t stride) {
  // Only windows where gravity moved in the body, by the accelerometer or by this map's gyro,
  // say anything: a turn about the vertical leaves it still whatever the map.
  // The RMS, not the median: a wrong sign may leave most windows nearly right (those turning
  // about the correct axes) and a few far off (HMC5883L full_sphere: median 8.6°, RMS 30.8°).
  const double min_move = std::cos(deg2rad(3.0));
  double sum = 0;
  int n = 0;
  for (const auto& [b, e] : windows) {
    const Eigen::Vector3d a_s = gravity_direction(log, b), a_e = gravity_direction(log, e - 1);
    const Eigen::Vector3d predicted = integrate_window(log, b, e, axes, bias, stride).dR.transpose() * a_s;
    if (a_s.dot(a_e) > min_move && a_s.dot(predicted) > min_move) continue;
    sum += std::pow(std::acos(std::clamp(predicted.dot(a_e), -1.0, 1.0)), 2);
    ++n;
  }
  if (informative) *informative = n;
  return n > 0 ? std::sqrt(sum / n) : NAN;
}

bool AxisCheck::disagrees() const {
  // Hand-held windows agree within ~5° RMS (fast motion: up to ~17°, BROAD 32); a wrong sign
  // leaves tens of degrees, and the right map does 2.5× better.
  return windows >= 3 && !best.identity() && given_deg > 10 && given_deg > 2.5 * best_deg;
}

AxisCheck check_gyro_axes(const Log& log, const AttitudeOptions& opt) {
  AxisCheck c;
  const size_t n = log.imu.size(), stride = n > 2 * kAxisCheckSamples ? n / kAxisCheckSamples : 1;
  const auto windows = gravity_windows(log, opt, {}, stride);
  const Eigen::Vector3d zero = Eigen::Vector3d::Zero();
  c.given_deg = rad2deg(gravity_disagreement(log, windows, GyroAxes{}, zero, &c.windows, stride));
  c.best_deg = c.given_deg;
  if (!(c.given_deg > 10)) return c;  // agrees (or nothing to judge): spare the 47 others
  std::array<int, 3> perm{0, 1, 2};
  do {
    for (int signs = 0; signs < 8; ++signs) {
      GyroAxes a{perm, {signs & 1 ? -1 : 1, signs & 2 ? -1 : 1, signs & 4 ? -1 : 1}};
      if (a.identity()) continue;
      const double d = rad2deg(gravity_disagreement(log, windows, a, zero, nullptr, stride));
      if (d < c.best_deg) c.best_deg = d, c.best = a;
    }
  } while (std::next_permutation(perm.begin(), perm.end()));
  return c;
}

GyroAxes gyro_axes_flag(const Log& log, const GyroAxes& found) {
  GyroAxes flag;
  for (int i = 0; i < 3; ++i) {
    flag.source[i] = log.gyro_axes.source[found.source[i]];
    flag.sign[i] = found.sign[i] * (log.gyro_axes.sign[found.source[i]] < 0 ? -1 : 1);
  }
  return flag;
}

void require_gyro_follows_gravity(const Log& log, const AttitudeOptions& opt) {
  const AxisCheck c = check_gyro_axes(log, opt);
  if (!c.disagrees()) return;
  const GyroAxes flag = gyro_axes_flag(log, c.best);
  char msg[512];
  std::snprintf(msg, sizeof msg,
                "%s: the gyro's axes disagree with the accelerometer's: over %d half-second windows in which gravity moves, the gyro carries "
                "gravity %.1f° (RMS) away from where the accelerometer finds it; read with --gyro-axes=%s they agree "
                "within %.1f°: pass that flag",
                log.path.c_str(), c.windows, c.given_deg, to_string(flag).c_str(), c.best_deg);
  throw DegenerateData(msg);
}

BiasFit fit_gyro_bias_to_gravity(const Log& log, const AttitudeOptions& opt) {
  BiasFit fit;
  const auto windows = gravity_windows(log, opt);
  fit.windows = static_cast<int>(windows.size());
  if (windows.size() < 20) return fit;
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  Eigen::Matrix3d info = Eigen::Matrix3d::Zero();
  double sum_sq = 0;
  for (int it = 0; it < 3; ++it) {
    info.setZero();
    Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
    sum_sq = 0;
    for (const auto& [s, e] : windows) {
      const WindowRotation r = integrate_window(log, s, e, GyroAxes{}, b);
      const Eigen::Vector3d p = r.dR.transpose() * gravity_direction(log, s);
      const Eigen::Vector3d y = gravity_direction(log, e - 1) - p;  // e(b + δ) ≈ y + [p]×·J·δ
      const Eigen::Matrix3d A = skew(p) * r.J;
      info += A.transpose() * A;
      rhs -= A.transpose() * y;
      sum_sq += y.squaredNorm();
    }
    const Eigen::LDLT<Eigen::Matrix3d> ldlt(info);
    if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 1e-12)) return fit;
    b += ldlt.solve(rhs);
  }
  const double n = static_cast<double>(windows.size());
  const double sigma2 = sum_sq / std::max(1.0, 2 * n - 3);  // two directions per window
  fit.ok = true;
  fit.bias = b;
  fit.sigma = (sigma2 * info.inverse()).diagonal().cwiseSqrt();
  fit.rms_deg = rad2deg(std::sqrt(sum_sq / n));
  return fit;
}

}  // namespace ironcal::app
