#include "report/report_data.hpp"

#include "ironcal/distortion.hpp"
#include "ironcal/strapdown.hpp"
#include "pipeline/chains.hpp"
#include "pipeline/given_attitude.hpp"
#include "pipeline/motion.hpp"
#include "sim/quality.hpp"
#include "util/errors.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <optional>

namespace ironcal::app {

using nlohmann::json;

namespace {

/// A display number: 5 significant digits (the page's resolution), null for NaN.
json num(double v) {
  if (!std::isfinite(v)) return nullptr;
  char b[32];  // to_chars and from_chars: printf's %.5g and strtod without the locale's cost
  const std::to_chars_result end = std::to_chars(b, b + sizeof b, v, std::chars_format::general, 5);
  double x = v;
  std::from_chars(b, end.ptr, x);
  return x;
}

double heading_deg(double rad) {  // [0, 360)
  const double d = rad2deg(wrap_pi(rad));
  return d < 0 ? d + 360 : d;
}

double circular_mean(const std::vector<double>& a) {
  double s = 0, c = 0;
  for (double v : a) s += std::sin(v), c += std::cos(v);
  return std::atan2(s, c);
}

/// For each displayed magnetometer sample (`shown`, ascending indices), the attitude in the
/// navigation frame from the gyros (none outside the integrated stream). The main chain starts at
/// `heading0` where given; any other chain (and the main one without it) where the calibrated
/// field's mean azimuth is north.
struct GyroAttitude {
  std::vector<std::optional<Eigen::Quaterniond>> q_nav;
  std::vector<Observation> obs;
  std::string note;
};

GyroAttitude gyro_attitude(const Log& log, const std::vector<size_t>& shown, const CalibrationResult& r, const AttitudeOptions& opt,
                           std::optional<double> heading0) {
  GyroAttitude g;
  g.q_nav.resize(shown.size());
  // A log that calibrate thins is drawn from the same 1 in k samples: a drawn sample takes the
  // attitude of the kept one at or before it, at most k − 1 samples earlier.
  const size_t stride = report_stride(log);
  try {
    const Alignment al = plan_attitude(log, opt);
    AttitudeOptions thinned = opt;
    thinned.mag_stride = stride;
    thinned.bias_sensitivity = false;
    g.obs = integrate_observations(log, al, r.gyro_bias.value_or(al.gyro_bias), thinned).obs;
  } catch (const DegenerateData& e) {
    g.note = e.what();
    return g;
  }
  const int chains = chain_count(g.obs), main = main_chain(g.obs);
  std::vector<std::vector<double>> az(std::max(chains, 1));
  for (const Observation& o : g.obs) az[o.chain].push_back(azimuth<double>(o.q_b2t * compensate<double>(r.S, o.m_raw)));
  std::vector<double> offset(az.size());
  for (size_t c = 0; c < az.size(); ++c)
    offset[c] = (static_cast<int>(c) == main && heading0) ? *heading0 : -circular_mean(az[c]);
  size_t k = 0, d = 0;  // obs are magnetometer samples in time order
  for (const Observation& o : g.obs) {
    while (k < log.mag.size() && log.mag[k].t < o.t) ++k;
    if (k == log.mag.size()) break;
    while (d < shown.size() && shown[d] < k) ++d;
    if (d == shown.size()) break;
    if (log.mag[k].t != o.t) continue;
    for (; d < shown.size() && shown[d] < k + stride; ++d) g.q_nav[d] = heading_quat(offset[o.chain]) * o.q_b2t;
  }
  return g;
}

/// The angle (degrees) between the body's up axis at `q_b2t` and at the first observation's
/// attitude `first` (MotionSummary's tilt).
double tilt_from_start_deg(const Eigen::Quaterniond& first, const Eigen::Quaterniond& q_b2t) {
  const Eigen::Vector3d up0 = first.conjugate() * Eigen::Vector3d::UnitZ(), up = q_b2t.conjugate() * Eigen::Vector3d::UnitZ();
  return rad2deg(std::acos(std::clamp(up.dot(up0), -1.0, 1.0)));
}

json shading(const CalibrationResult& r) {
  json rejected = json::array(), changes = json::array();
  for (const TimeRange& t : r.rejected_ranges) rejected.push_back({num(t.from), num(t.to)});
  for (double t : r.distortion.changes) changes.push_back(num(t));
  json s = {{"rejected", rejected}, {"changes", changes}, {"segment_used", nullptr}};
  if (r.segment_used) s["segment_used"] = {num(r.segment_used->from), num(r.segment_used->to)};
  return s;
}

}  // namespace

size_t report_stride(const Log& log) {
  const size_t most = std::max<size_t>(RefinedOptions{}.thin_above, 1);
  return log.mag.size() > most ? (log.mag.size() + most - 1) / most : 1;
}

std::vector<size_t> display_indices(size_t n, size_t cap) {
  std::vector<size_t> idx;
  if (n == 0 || cap == 0) return idx;
  if (n <= cap) {
    for (size_t i = 0; i < n; ++i) idx.push_back(i);
    return idx;
  }
  if (cap == 1) return {0};
  idx.reserve(cap);
  for (size_t k = 0; k < cap; ++k) idx.push_back(k * (n - 1) / (cap - 1));
  return idx;
}

SphereCoverage sphere_coverage(const std::vector<Eigen::Vector3d>& directions_body) {
  constexpr int kBands = 10, kAzimuths = 20;
  SphereCoverage c;
  c.cells = kBands * kAzimuths;
  std::vector<bool> hit(c.cells, false);
  for (const Eigen::Vector3d& d : directions_body) {
    const double n = d.norm();
    if (!(n > 0)) continue;
    const int band = std::clamp(static_cast<int>((d.z() / n + 1) / 2 * kBands), 0, kBands - 1);
    const int az = std::clamp(static_cast<int>((std::atan2(d.y(), d.x()) + M_PI) / (2 * M_PI) * kAzimuths), 0, kAzimuths - 1);
    hit[band * kAzimuths + az] = true;
  }
  c.reached = static_cast<int>(std::count(hit.begin(), hit.end(), true));
  return c;
}

json report_series(const Log& log, const CalibrationResult& r, const ReportOptions& opt) {
  const std::vector<size_t> idx = display_indices(log.mag.size(), static_cast<size_t>(std::max(opt.max_points_per_plot, 1)));
  const bool strapdown_heading0 = r.has_field && opt.calibrated_on == AttitudeSource::Strapdown;
  const GyroAttitude gyro = gyro_attitude(log, idx, r, opt.attitude, strapdown_heading0 ? std::optional<double>(r.heading0) : std::nullopt);
  const Eigen::Vector3d& fwd = opt.attitude.forward_body;
  const QualityParams qp;
  const size_t stride = report_stride(log);
  std::optional<double> truth_offset;  // the reference frame's north against magnetic north
  std::vector<std::optional<Eigen::Quaterniond>> truth_q(idx.size());  // at each drawn sample
  if (log.truth.size() >= 2) {
    double sin_sum = 0, cos_sum = 0;  // circular_mean's sums, in its order
    size_t n = 0, d = 0, k = 0;
    for_each_given_attitude(log, log.truth, 0.5, false, [&](const Observation& o) {
      const double az = azimuth<double>(o.q_b2t * compensate<double>(r.S, o.m_raw));
      sin_sum += std::sin(az), cos_sum += std::cos(az), ++n;
      if (stride == 1) {
        while (d < idx.size() && log.mag[idx[d]].t < o.t) ++d;  // a drawn sample takes the first at its time
        for (size_t e = d; e < idx.size() && log.mag[idx[e]].t == o.t; ++e)
          if (!truth_q[e]) truth_q[e] = o.q_b2t;
        return;
      }
      // Thinned: a drawn sample takes the kept one at or before it, as the gyro attitude does.
      while (k < log.mag.size() && log.mag[k].t < o.t) ++k;
      while (d < idx.size() && idx[d] < k) ++d;
      for (; d < idx.size() && idx[d] < k + stride; ++d) truth_q[d] = o.q_b2t;
    }, stride);
    if (n) truth_offset = std::atan2(sin_sum, cos_sum);
  }
  json t = json::array(), raw = json::array({json::array(), json::array(), json::array()}), cal = raw;
  json f_raw = json::array(), f_cal = json::array(), d_raw = json::array(), d_cal = json::array();
  json h_mag = json::array(), h_gyro = json::array(), h_truth = json::array(), e_gyro = json::array(), e_truth = json::array();
  json cov_az = json::array(), cov_el = json::array();
  for (size_t d = 0; d < idx.size(); ++d) {
    const MagSample& m = log.mag[idx[d]];
    const Eigen::Vector3d c = compensate<double>(r.S, m.mag);
    t.push_back(num(m.t));
    for (int a = 0; a < 3; ++a) raw[a].push_back(num(m.mag(a))), cal[a].push_back(num(c(a)));
    f_raw.push_back(num(m.mag.norm()));
    f_cal.push_back(num(c.norm()));
    cov_az.push_back(num(rad2deg(std::atan2(c.y(), c.x()))));
    cov_el.push_back(num(rad2deg(std::asin(std::clamp(c.z() / c.norm(), -1.0, 1.0)))));
    double dip_raw = NAN, dip_cal = NAN, mag_h = NAN, gyro_h = NAN, truth_h = NAN;
    if (!log.imu.empty()) {
      const ImuSample& s = log.imu[nearest_imu(log.imu, m.t)];
      if (quasi_static(s, qp)) {  // dip: the field's angle below the horizontal, up = specific force
        dip_raw = rad2deg(std::asin(std::clamp(-m.mag.normalized().dot(s.accel.normalized()), -1.0, 1.0)));
        dip_cal = rad2deg(std::asin(std::clamp(-c.normalized().dot(s.accel.normalized()), -1.0, 1.0)));
      }
      // Tilt-compensated with the gyro attitude's roll and pitch where there is one (the
      // accelerometer's tilt is off while the device accelerates), else the accelerometer's.
      const Eigen::Quaterniond level = gyro.q_nav[d] ? *gyro.q_nav[d] : align<double>(s.accel, 0.0, fwd);
      mag_h = tilt_compensated_heading<double>(level, c, fwd);
      if (gyro.q_nav[d]) gyro_h = heading_of<double>(*gyro.q_nav[d], fwd);
    }
    if (truth_offset && truth_q[d]) truth_h = heading_of<double>(*truth_q[d], fwd) - *truth_offset;
    d_raw.push_back(num(dip_raw));
    d_cal.push_back(num(dip_cal));
    h_mag.push_back(num(std::isnan(mag_h) ? NAN : heading_deg(mag_h)));
    h_gyro.push_back(num(std::isnan(gyro_h) ? NAN : heading_deg(gyro_h)));
    h_truth.push_back(num(std::isnan(truth_h) ? NAN : heading_deg(truth_h)));
    e_gyro.push_back(num(rad2deg(wrap_pi(mag_h - gyro_h))));
    e_truth.push_back(num(rad2deg(wrap_pi(mag_h - truth_h))));
  }
  std::vector<Eigen::Vector3d> directions;
  directions.reserve(log.mag.size() / stride + 1);
  for (size_t i = 0; i < log.mag.size(); i += stride) directions.push_back(compensate<double>(r.S, log.mag[i].mag));
  const SphereCoverage cover = sphere_coverage(directions);
  const MotionSummary motion = summarize_motion(gyro.obs);
  json heading = {{"magnetometer", h_mag}, {"gyro", h_gyro}, {"error_gyro", e_gyro}, {"truth", nullptr}, {"error_truth", nullptr}};
  if (truth_offset) heading["truth"] = h_truth, heading["error_truth"] = e_truth;
  return {{"method", to_string(r.method)},
          {"samples", log.mag.size()},
          {"displayed", idx.size()},
          {"t", t},
          {"raw", raw},
          {"cal", cal},
          {"field", {{"raw", f_raw}, {"cal", f_cal}, {"expected", r.has_field ? num(r.horizontal_field / std::cos(r.inclination)) : json()}}},
          {"dip", {{"raw", d_raw}, {"cal", d_cal}, {"expected", r.has_field ? num(rad2deg(r.inclination)) : json()}}},
          {"heading", heading},
          {"gyro_note", gyro.note},
          {"coverage", {{"azimuth", cov_az}, {"elevation", cov_el}, {"cells", cover.cells}, {"reached", cover.reached},
                        {"heading_swept_deg", num(motion.heading_swept_deg)}, {"max_tilt_deg", num(motion.max_tilt_deg)},
                        {"tilted_turn_deg", num(motion.tilted_turn_deg)}, {"missing", gyro.obs.empty() ? std::string() : describe_missing_motion(gyro.obs)}}},
          {"shading", shading(r)}};
}

AttitudeCoverage attitude_coverage(const std::vector<Observation>& obs, const Eigen::Vector3d& forward_body) {
  AttitudeCoverage c;
  if (obs.empty()) return c;
  std::vector<bool> level(c.sectors, false), tilted(c.sectors, false);
  for (const Observation& o : obs) {
    const double tilt = tilt_from_start_deg(obs.front().q_b2t, o.q_b2t);
    const int sector = std::clamp(static_cast<int>(heading_deg(heading_of<double>(o.q_b2t, forward_body)) / 360 * c.sectors), 0, c.sectors - 1);
    (tilt > 10 ? tilted : level)[sector] = true;
  }
  c.level = static_cast<int>(std::count(level.begin(), level.end(), true));
  c.tilted = static_cast<int>(std::count(tilted.begin(), tilted.end(), true));
  return c;
}

json refused_series(const Log& log, const ReportOptions& opt) {
  const size_t cap = static_cast<size_t>(std::max(opt.max_points_per_plot, 1));
  const std::vector<size_t> idx = display_indices(log.mag.size(), cap);
  json t = json::array(), raw = json::array({json::array(), json::array(), json::array()}), f_raw = json::array();
  for (size_t i : idx) {
    const Eigen::Vector3d& m = log.mag[i].mag;
    t.push_back(num(log.mag[i].t));
    for (int a = 0; a < 3; ++a) raw[a].push_back(num(m(a)));
    f_raw.push_back(num(m.norm()));
  }
  json gyro = {{"t", json::array()}, {"x", json::array()}, {"y", json::array()}, {"z", json::array()}};
  for (size_t i : display_indices(log.imu.size(), cap)) {
    gyro["t"].push_back(num(log.imu[i].t));
    for (int a = 0; a < 3; ++a) gyro[std::string(1, "xyz"[a])].push_back(num(rad2deg(log.imu[i].gyro(a))));
  }
  std::vector<Observation> obs;
  std::string note;
  try {
    const Alignment al = plan_attitude(log, opt.attitude);
    AttitudeOptions drawn = opt.attitude;
    drawn.bias_sensitivity = false;
    obs = integrate_observations(log, al, al.gyro_bias, drawn).obs;
    if (obs.empty()) note = "no magnetometer sample inside the integrated attitude stream";
  } catch (const DegenerateData& e) {
    note = e.what();
  }
  json attitude = nullptr;
  if (!obs.empty()) {
    attitude = {{"t", json::array()}, {"heading", json::array()}, {"tilt", json::array()}};
    for (size_t i : display_indices(obs.size(), cap)) {
      attitude["t"].push_back(num(obs[i].t));
      attitude["heading"].push_back(num(rad2deg(wrap_pi(heading_of<double>(obs[i].q_b2t, opt.attitude.forward_body)))));
      attitude["tilt"].push_back(num(tilt_from_start_deg(obs.front().q_b2t, obs[i].q_b2t)));
    }
  }
  const MotionSummary motion = summarize_motion(obs);
  const AttitudeCoverage cover = attitude_coverage(obs, opt.attitude.forward_body);
  return {{"samples", log.mag.size()},
          {"displayed", idx.size()},
          {"t", t},
          {"raw", raw},
          {"field", {{"raw", f_raw}}},
          {"gyro", gyro},
          {"attitude", attitude},
          {"attitude_note", note},
          {"motion", {{"heading_swept_deg", num(motion.heading_swept_deg)}, {"max_tilt_deg", num(motion.max_tilt_deg)},
                      {"tilted_turn_deg", num(motion.tilted_turn_deg)}, {"missing", obs.empty() ? std::string() : describe_missing_motion(obs)},
                      {"sectors", cover.sectors}, {"level_sectors", cover.level}, {"tilted_sectors", cover.tilted}}}};
}

}  // namespace ironcal::app
