#include "pipeline/attitude_choice.hpp"

#include "io/text.hpp"
#include "ironcal/conventions.hpp"
#include "util/memory.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

namespace ironcal::app {

namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

Vector3d rotation_vector(const Quaterniond& q) {
  const Eigen::AngleAxisd aa(q.normalized());
  return aa.angle() * aa.axis();
}

Quaterniond exp_rotation(const Vector3d& v) {
  const double a = v.norm();
  return a > 0 ? Quaterniond(Eigen::AngleAxisd(a, v / a)) : Quaterniond::Identity();
}

double median_interval(const std::vector<ImuSample>& imu) {
  std::vector<double> dt;
  reserve_huge(dt, imu.size(), true);
  for (size_t k = 1; k < imu.size(); ++k)
    if (imu[k].t > imu[k - 1].t) dt.push_back(imu[k].t - imu[k - 1].t);
  if (dt.empty()) return 0;
  std::nth_element(dt.begin(), dt.begin() + dt.size() / 2, dt.end());
  return dt[dt.size() / 2];
}

/// The gyro's rotation from ta to tb (body at tb to body at ta), each rate held to the next
/// sample, and J with rotation ≈ that at bias 0 · exp(−J·bias) to first order.
struct GyroRotation {
  Quaterniond q = Quaterniond::Identity();
  Eigen::Matrix3d J = Eigen::Matrix3d::Zero();
};

GyroRotation gyro_rotation(const std::vector<ImuSample>& imu, double ta, double tb, const Vector3d& bias) {
  auto k = std::upper_bound(imu.begin(), imu.end(), ta, [](double t, const ImuSample& s) { return t < s.t; });
  if (k != imu.begin()) --k;
  GyroRotation out;
  Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();  // Σ R(q after step)·dt
  for (; k != imu.end() && k->t < tb; ++k) {
    const double t1 = std::min(tb, std::next(k) == imu.end() ? tb : std::next(k)->t);
    const double dt = t1 - std::max(ta, k->t);
    if (!(dt > 0)) continue;
    out.q = (out.q * exp_rotation((k->gyro - bias) * dt)).normalized();
    sum += out.q.toRotationMatrix() * dt;
  }
  out.J = out.q.toRotationMatrix().transpose() * sum;
  return out;
}

struct Window {
  size_t a, b;  // fc_attitude indices
};

/// Back-to-back windows of about window_s between fc_attitude samples, inside the IMU's span
/// and without a gap in the logged attitude; moving ones (≥ 10° of path) when there are enough.
std::vector<Window> check_windows(const Log& log, const AttitudeChoiceOptions& opt) {
  const std::vector<TruthSample>& fc = log.fc_attitude;
  std::vector<Window> all, moving;
  size_t i = 0;
  while (i + 1 < fc.size()) {
    size_t j = i + 1;
    double path = 0;
    bool gap = false;
    for (; j < fc.size(); ++j) {
      path += fc[j].q_b2t.angularDistance(fc[j - 1].q_b2t);
      gap |= fc[j].t - fc[j - 1].t > 0.5;
      if (fc[j].t >= fc[i].t + opt.window_s) break;
    }
    if (j == fc.size()) break;
    if (!gap && fc[i].t >= log.imu.front().t && fc[j].t <= log.imu.back().t) {
      all.push_back({i, j});
      if (path >= deg2rad(10.0)) moving.push_back({i, j});
    }
    i = j;
  }
  return static_cast<int>(moving.size()) >= opt.min_windows ? moving : all;
}

struct Agreement {
  int windows = 0;
  double rotation_rms = NAN, tilt_rms = NAN;  // rad
  Vector3d bias = Vector3d::Zero();
};

Agreement gyro_agreement(const Log& log, const AttitudeChoiceOptions& opt) {
  Agreement out;
  const std::vector<TruthSample>& fc = log.fc_attitude;
  const std::vector<Window> ws = check_windows(log, opt);
  out.windows = static_cast<int>(ws.size());
  if (ws.empty()) return out;
  // e ≈ −J·b for a gyro reading ω + b: the bias by least squares, so a constant one is not blamed.
  Eigen::Matrix3d JtJ = Eigen::Matrix3d::Zero();
  Vector3d Jte = Vector3d::Zero();
  for (const Window& w : ws) {
    const Quaterniond d_log = fc[w.a].q_b2t.conjugate() * fc[w.b].q_b2t;
    const GyroRotation g = gyro_rotation(log.imu, fc[w.a].t, fc[w.b].t, Vector3d::Zero());
    JtJ += g.J.transpose() * g.J;
    Jte += g.J.transpose() * rotation_vector(g.q.conjugate() * d_log);
  }
  out.bias = -JtJ.ldlt().solve(Jte);
  if (!out.bias.allFinite()) out.bias.setZero();
  double rot2 = 0, tilt2 = 0;
  for (const Window& w : ws) {
    const Quaterniond d_gyro = gyro_rotation(log.imu, fc[w.a].t, fc[w.b].t, out.bias).q;
    const Quaterniond d_log = fc[w.a].q_b2t.conjugate() * fc[w.b].q_b2t;
    rot2 += std::pow(d_gyro.angularDistance(d_log), 2);
    const Vector3d up_gyro = (fc[w.a].q_b2t * d_gyro).conjugate() * Vector3d::UnitZ();
    const Vector3d up_log = fc[w.b].q_b2t.conjugate() * Vector3d::UnitZ();
    tilt2 += std::pow(std::atan2(up_gyro.cross(up_log).norm(), up_gyro.dot(up_log)), 2);
  }
  out.rotation_rms = std::sqrt(rot2 / ws.size());
  out.tilt_rms = std::sqrt(tilt2 / ws.size());
  return out;
}

}  // namespace

std::string fc_attitude_heading_caveat() {
  return "its heading came from this magnetometer through the firmware's own calibration, so it is no information "
         "on the calibration's rotation about the vertical, and that calibration's heading errors are in the attitude";
}

AttitudeChoice choose_attitude(const Log& log, const AttitudeChoiceOptions& opt) {
  AttitudeChoice c;
  AttitudeSourceRecord& r = c.record;
  r.window_s = opt.window_s;
  const double dt = median_interval(log.imu);
  r.imu_rate_hz = dt > 0 ? 1 / dt : 0;
  const bool have_log = log.fc_attitude.size() >= 2, have_imu = log.imu.size() >= 10;
  if (!have_log) {
    r.chosen = "gyro";
    r.reason = "the log has no flight-controller attitude";
    return c;
  }
  if (!have_imu) {
    c.use_log = true;
    r.chosen = "log";
    r.reason = "the log has no IMU to integrate";
  } else {
    const Agreement a = gyro_agreement(log, opt);
    r.windows = a.windows;
    r.rotation_rms_deg = rad2deg(a.rotation_rms);
    r.tilt_rms_deg = rad2deg(a.tilt_rms);
    const std::string figures =
        "gyro vs the flight controller's attitude over " + std::to_string(a.windows) + " windows of " +
        format_number(opt.window_s) + " s: " + format_number(r.rotation_rms_deg, "%.2f") + "° RMS of rotation, " +
        format_number(r.tilt_rms_deg, "%.2f") + "° RMS of tilt (IMU at " + format_number(r.imu_rate_hz) + " Hz, mean gyro bias " +
        format_number(rad2deg(a.bias.norm()), "%.3f") + "°/s)";
    if (a.windows < opt.min_windows) {
      r.chosen = "gyro";
      r.reason = "too little of the log's attitude overlaps the IMU to check the gyro against it";
      c.notes.push_back("attitude source: the gyro (" + r.reason + ")");
      return c;
    }
    if (a.rotation_rms <= opt.agree_rotation_rad) {
      r.chosen = "gyro";
      r.reason = "the gyro's integral agrees with the flight controller's attitude, and is independent of the compass";
      c.notes.push_back("attitude source: the gyro: " + figures + "; --attitude log uses the flight controller's");
      return c;
    }
    c.use_log = true;
    r.chosen = "log";
    r.reason = "the gyro cannot be integrated: it disagrees with the flight controller's attitude by " +
               format_number(r.rotation_rms_deg, "%.1f") + "° RMS per " + format_number(opt.window_s) + " s (" +
               format_number(rad2deg(opt.agree_rotation_rad), "%.0f") + "° allowed; IMU at " + format_number(r.imu_rate_hz) +
               " Hz" + (log.gyro_saturated.empty() ? "" : ", saturated in places") + ")";
    c.notes.push_back("attitude source: " + figures);
  }
  c.warnings.push_back("attitude from the log (the flight controller's estimate), since " + r.reason + "; " +
                       fc_attitude_heading_caveat() + " (--attitude gyro forces the IMU)");
  return c;
}

}  // namespace ironcal::app
