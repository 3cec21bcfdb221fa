#include "report/report.hpp"

#include "io/text.hpp"
#include "ironcal/distortion.hpp"
#include "ironcal/strapdown.hpp"

#include <nlohmann/json.hpp>
#include <cmath>
#include <cstdio>
#include <sstream>

namespace ironcal::app {

using nlohmann::json;

namespace {

json tilt_json(const HeadingTest& t) {
  json j = json::object();
  for (const TiltResult& r : t.tilts)
    j[printf_to_string("%.0f", r.tilt_deg)] = {{"max_deg", r.max_abs_deg}, {"std_deg", r.std_deg}, {"rms_deg", r.rms_deg}, {"errors_deg", r.errors_deg}};
  return j;
}

}  // namespace

std::string format_summary(const CalibrationResult& r) {
  std::ostringstream o;
  char line[256];
  o << "method: " << to_string(r.method) << "\n";
  o << "S (eq. 2, m_b = S·[1, mx, my, mz]):\n";
  for (int i = 0; i < 3; ++i) {
    std::snprintf(line, sizeof line, "  [% .6f % .6f % .6f % .6f]\n", r.S(i, 0), r.S(i, 1), r.S(i, 2), r.S(i, 3));
    o << line;
  }
  o << "soft iron k:\n";
  for (int i = 0; i < 3; ++i) {
    std::snprintf(line, sizeof line, "  [% .5f % .5f % .5f]\n", r.k(i, 0), r.k(i, 1), r.k(i, 2));
    o << line;
  }
  std::snprintf(line, sizeof line, "hard iron b: [% .5g % .5g % .5g]\n", r.b(0), r.b(1), r.b(2));
  o << line;
  if (r.has_field) {
    std::snprintf(line, sizeof line, "initial heading: %.2f°", rad2deg(r.heading0));
    o << line << (r.heading0_sigma ? printf_to_string(" ± %.2f°", rad2deg(*r.heading0_sigma)) : std::string()) << "\n";
    std::snprintf(line, sizeof line, "inclination: %.2f°", rad2deg(r.inclination));
    o << line << (r.inclination_sigma ? printf_to_string(" ± %.2f°", rad2deg(*r.inclination_sigma)) : std::string())
      << "\n";
  }
  if (r.gyro_bias) {
    std::snprintf(line, sizeof line, "gyro bias: [% .5f % .5f % .5f] rad/s\n", (*r.gyro_bias)(0), (*r.gyro_bias)(1), (*r.gyro_bias)(2));
    o << line;
  }
  if (r.magnetometer_time_offset_s) {
    std::snprintf(line, sizeof line, "magnetometer time offset: %.1f ± %.1f ms (measured that long before its stamp)\n",
                  1000 * *r.magnetometer_time_offset_s, 1000 * r.magnetometer_time_offset_sigma_s.value_or(NAN));
    o << line;
  }
  if (r.current) {
    const CurrentCoupling& c = *r.current;
    std::snprintf(line, sizeof line, "current coupling c: [% .4g % .4g % .4g] ± [%.2g %.2g %.2g] per A (%.1f–%.1f A, %d refinements)\n",
                  c.per_ampere.x(), c.per_ampere.y(), c.per_ampere.z(), c.sigma.x(), c.sigma.y(), c.sigma.z(), c.amps_min,
                  c.amps_max, c.iterations);
    o << line;
  }
  const HeadingPrediction& p = r.prediction;
  if (p.available) {
    std::snprintf(line, sizeof line, "predicted heading error (1σ) at tilt 0/30/60°: %.3f / %.3f / %.3f°\n", p.rms_deg[0], p.rms_deg[1], p.rms_deg[2]);
    o << line;
  }
  std::snprintf(line, sizeof line, "residual RMS: %.4g (horizontal field %.4g)\nsamples used: %ld, rejected: %ld\n",
                r.residual_rms, r.horizontal_field, r.samples_used, r.samples_rejected);
  o << line;
  if (r.segment_used) {
    std::snprintf(line, sizeof line, "segment used: %.1f–%.1f s (the distortion changes within the log: see the warning)\n",
                  r.segment_used->from, r.segment_used->to);
    o << line;
  }
  return o.str();
}

std::string prediction_json(const CalibrationResult& r) {
  const HeadingPrediction& p = r.prediction;
  if (!p.available) return "{}";
  json j;
  for (int t = 0; t < 3; ++t) j["predicted_heading_error_deg"][printf_to_string("%.0f", p.tilt_deg[t])] = p.rms_deg[t];
  return j.dump();
}

std::string format_heading_test(const HeadingTest& before, const HeadingTest& after, const std::string& method) {
  std::ostringstream o;
  char line[200];
  o << "heading test (paper V.C: 12 headings per turn), calibration: " << method << "\n";
  o << "  tilt   before max   before std   after max   after std   after rms   (deg)\n";
  for (size_t i = 0; i < after.tilts.size(); ++i) {
    std::snprintf(line, sizeof line, "  %4.0f  %11.3f  %11.3f  %10.3f  %10.3f  %10.3f\n", after.tilts[i].tilt_deg,
                  before.tilts[i].max_abs_deg, before.tilts[i].std_deg, after.tilts[i].max_abs_deg,
                  after.tilts[i].std_deg, after.tilts[i].rms_deg);
    o << line;
  }
  return o.str();
}

std::string heading_test_json(const HeadingTest& before, const HeadingTest& after) {
  json j = {{"before", tilt_json(before)}, {"after", tilt_json(after)}, {"worst_max_deg", after.worst_max_abs_deg()}};
  return j.dump(2) + "\n";
}

std::string format_ground_truth(const GroundTruthEvaluation& g, const std::string& method) {
  char b[400];
  std::snprintf(b, sizeof b,
                "heading error against ground truth, calibration: %s\n  samples %ld, field azimuth offset %.2f°\n"
                "  RMS %.3f°, 95th percentile %.3f°, max %.3f°\n",
                method.c_str(), g.samples, g.offset_deg, g.rms_deg, g.p95_deg, g.max_deg);
  return b;
}

std::string ground_truth_json(const GroundTruthEvaluation& g) {
  json j = {{"samples", g.samples}, {"offset_deg", g.offset_deg}, {"rms_deg", g.rms_deg}, {"p95_deg", g.p95_deg}, {"max_deg", g.max_deg}};
  return j.dump(2) + "\n";
}

std::string apply_to_log_csv(const Eigen::Matrix<double, 3, 4>& S, const Log& log, const Eigen::Vector3d& forward_body) {
  std::string out = "t,mx,my,mz,mx_cal,my_cal,mz_cal,heading_deg\n";
  size_t j = 0;
  char line[256];
  for (const MagSample& m : log.mag) {
    while (j + 1 < log.imu.size() && std::abs(log.imu[j + 1].t - m.t) <= std::abs(log.imu[j].t - m.t)) ++j;
    const Eigen::Vector3d cal = compensate<double>(S, m.mag);
    double heading = NAN;
    if (!log.imu.empty()) {
      const Eigen::Quaterniond level = align<double>(log.imu[j].accel, 0.0, forward_body);
      heading = rad2deg(tilt_compensated_heading<double>(level, cal, forward_body));
      if (heading < 0) heading += 360;
    }
    std::snprintf(line, sizeof line, "%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.4f\n", m.t, m.mag(0), m.mag(1), m.mag(2),
                  cal(0), cal(1), cal(2), heading);
    out += line;
  }
  return out;
}

}  // namespace ironcal::app
