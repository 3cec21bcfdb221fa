#include "pipeline/compass_agreement.hpp"

#include "io/text.hpp"
#include "util/errors.hpp"
#include "ironcal/conventions.hpp"
#include "ironcal/distortion.hpp"
#include "ironcal/strapdown.hpp"

#include <cmath>
#include <vector>

namespace ironcal::app {

namespace {

constexpr double kCompassPairingS = 0.1;  // s: b's sample stands for a's within this

// Heading (rad) of each magnetometer sample of `log` through S, roll and pitch from the nearest
// IMU sample of `imu_log`.
std::vector<double> compass_headings(const Log& log, const Log& imu_log, const Eigen::Matrix<double, 3, 4>& S,
                             const Eigen::Vector3d& forward) {
  std::vector<double> h(log.mag.size(), std::numeric_limits<double>::quiet_NaN());
  size_t j = 0;
  const auto& imu = imu_log.imu;
  for (size_t k = 0; k < log.mag.size() && !imu.empty(); ++k) {
    const double t = log.mag[k].t;
    while (j + 1 < imu.size() && std::abs(imu[j + 1].t - t) <= std::abs(imu[j].t - t)) ++j;
    const Eigen::Quaterniond level = align<double>(imu[j].accel, 0.0, forward);
    h[k] = tilt_compensated_heading<double>(level, compensate<double>(S, log.mag[k].mag), forward);
  }
  return h;
}

}  // namespace

CompassAgreement compass_agreement(const Log& a, const Log& b, const Eigen::Matrix<double, 3, 4>& Sa,
                                   const Eigen::Matrix<double, 3, 4>& Sb, const Eigen::Vector3d& forward_body,
                                   bool calibrated) {
  CompassAgreement c;
  c.a = a.mag_instance;
  c.b = b.mag_instance;
  c.calibrated = calibrated;
  const std::vector<double> ha = compass_headings(a, a, Sa, forward_body), hb = compass_headings(b, a, Sb, forward_body);
  double sum_s = 0, sum_c = 0, sum_sq = 0;
  size_t j = 0;
  for (size_t k = 0; k < a.mag.size() && !b.mag.empty(); ++k) {
    const double t = a.mag[k].t;
    while (j + 1 < b.mag.size() && std::abs(b.mag[j + 1].t - t) <= std::abs(b.mag[j].t - t)) ++j;
    if (std::abs(b.mag[j].t - t) > kCompassPairingS || !std::isfinite(ha[k]) || !std::isfinite(hb[j])) continue;
    const double d = wrap_pi<double>(ha[k] - hb[j]);
    sum_s += std::sin(d);
    sum_c += std::cos(d);
    sum_sq += d * d;
    ++c.samples;
  }
  if (c.samples == 0) return c;
  c.mean_deg = rad2deg(std::atan2(sum_s, sum_c));  // circular mean: a ±180° difference does not average to 0
  c.rms_deg = rad2deg(std::sqrt(sum_sq / double(c.samples)));
  return c;
}

std::vector<Log> other_magnetometer_logs(const std::string& path, LogOptions opt, const Log& read) {
  std::vector<Log> out;
  for (const int i : read.mag_instances) {
    if (i == read.mag_instance) continue;
    opt.mag_instance = i;
    try {
      Log l = read_log(path, opt);
      if (l.refusal.empty() && !l.mag.empty()) out.push_back(std::move(l));
    } catch (const InputError&) {
    } catch (const DegenerateData&) {
    }
  }
  return out;
}

std::vector<CompassAgreement> compasses_as_logged(const Log& first, const std::vector<Log>& others,
                                                  const Eigen::Vector3d& forward_body) {
  std::vector<CompassAgreement> out;
  const Eigen::Matrix<double, 3, 4> I = identity_calibration<double>();
  for (const Log& o : others) out.push_back(compass_agreement(first, o, I, I, forward_body, false));
  return out;
}

nlohmann::json compass_agreement_json(const std::vector<CompassAgreement>& all) {
  nlohmann::json out = nlohmann::json::array();
  const auto num = [](double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(); };
  for (const CompassAgreement& c : all)
    out.push_back({{"a", c.a}, {"b", c.b}, {"calibrated", c.calibrated}, {"samples", c.samples},
                   {"mean_deg", num(c.mean_deg)}, {"rms_deg", num(c.rms_deg)}});
  return out;
}

std::string format_compass_agreement(const CompassAgreement& c) {
  std::string s = "instance " + std::to_string(c.a) + " vs " + std::to_string(c.b) +
                  (c.calibrated ? " (calibrated)" : " (as logged)") + ": ";
  if (c.samples == 0) return s + "no samples within 0.1 s of each other";
  return s + printf_to_string("heading difference mean %+.2f°, RMS %.2f° over %.0f samples", c.mean_deg, c.rms_deg, double(c.samples));
}

}  // namespace ironcal::app
