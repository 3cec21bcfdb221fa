#include "sim/cross_trial.hpp"

#include "pipeline/current_comp.hpp"
#include "sim/evaluate.hpp"
#include "util/errors.hpp"

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <nlohmann/json.hpp>

namespace ironcal::app {

InjectedDistortion default_test_distortion() {
  const Eigen::Matrix3d sym = (Eigen::Matrix3d() << 1.10, 0.04, -0.03, 0.04, 0.92, 0.05, -0.03, 0.05, 1.06).finished();
  InjectedDistortion d;
  d.k = Eigen::AngleAxisd(deg2rad(4.0), Eigen::Vector3d(0.3, -0.5, 0.8).normalized()).toRotationMatrix() * sym;
  d.b = Eigen::Vector3d(25.0, -18.0, 12.0);
  return d;
}

Log with_distortion(Log log, const InjectedDistortion& d) {
  for (MagSample& m : log.mag) m.mag = d.k * m.mag + d.b;
  return log;
}

Eigen::Matrix<double, 3, 4> factory_calibration(const InjectedDistortion& d) {
  const Eigen::Matrix3d inv = d.k.inverse();
  Eigen::Matrix<double, 3, 4> S;
  S << -inv * d.b, inv;
  return S;
}

double quantile(std::vector<double> v, double p) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(v.begin(), v.end());
  const double x = std::clamp(p, 0.0, 1.0) * static_cast<double>(v.size() - 1);
  const std::size_t i = static_cast<std::size_t>(std::floor(x));
  if (i + 1 >= v.size()) return v.back();
  return v[i] + (x - static_cast<double>(i)) * (v[i + 1] - v[i]);
}

namespace {

/// What field_for_calibration needs of a result: S, its current coupling and time offset.
CalibrationFile as_file(const CalibrationResult& r) {
  CalibrationFile f;
  f.method = to_string(r.method);
  f.S = r.S;
  if (r.current) f.current_per_ampere = r.current->per_ampere;
  f.magnetometer_time_offset_s = r.magnetometer_time_offset_s.value_or(0.0);
  return f;
}

Log scored_samples(const CrossTrialLog& l) { return l.window ? with_magnetometer_in(l.log, *l.window) : l.log; }

CrossTrialCalibration summary(const CalibrationResult& r, const CrossTrialOptions& opt) {
  SimTruth truth;
  truth.k = opt.distortion.k;
  truth.b = opt.distortion.b;
  truth.config.horizontal_field = opt.table_horizontal_field;
  truth.config.inclination_deg = rad2deg(opt.table_inclination);
  const HeadingTest table = heading_test(r.S, truth);
  CrossTrialCalibration c;
  for (int i = 0; i < 3 && i < static_cast<int>(table.tilts.size()); ++i) {
    c.table_rms_deg[i] = table.tilts[i].rms_deg;
    if (r.prediction.available) c.predicted_deg[i] = r.prediction.rms_deg[i];
  }
  c.time_offset_s = r.magnetometer_time_offset_s.value_or(0.0);
  c.inclination_deg = rad2deg(r.inclination);
  return c;
}

}  // namespace

CrossTrialTable cross_trial(const std::vector<CrossTrialLog>& logs, const CrossTrialOptions& opt) {
  if (logs.size() < 2) throw InputError("cross-trial: give at least two logs");
  const Eigen::Matrix<double, 3, 4> factory = factory_calibration(opt.distortion);
  CrossTrialTable t;
  std::vector<Log> scored;
  std::vector<double> factory_rms;
  for (const CrossTrialLog& l : logs) {
    t.names.push_back(l.name);
    scored.push_back(scored_samples(l));
    factory_rms.push_back(evaluate_against_ground_truth(factory, scored.back()).rms_deg);
  }
  std::vector<double> cross, own, cross_shifted;
  for (std::size_t a = 0; a < logs.size(); ++a) {
    CalibrateOptions copt = opt.calibrate;
    copt.window = logs[a].window;
    const CalibrationResult r = calibrate(logs[a].log, copt);
    t.calibrations.push_back(summary(r, opt));
    const CalibrationFile f = as_file(r);
    for (std::size_t b = 0; b < logs.size(); ++b) {
      CrossTrialPair p;
      p.from = static_cast<int>(a);
      p.to = static_cast<int>(b);
      p.rms_deg = evaluate_against_ground_truth(r.S, field_for_calibration(f, scored[b])).rms_deg;
      p.factory_rms_deg = factory_rms[b];
      p.ratio = p.rms_deg / p.factory_rms_deg;
      p.shifted_factory_rms_deg =
          evaluate_against_ground_truth(factory, with_magnetometer_time_offset(scored[b], f.magnetometer_time_offset_s)).rms_deg;
      p.shifted_ratio = p.rms_deg / p.shifted_factory_rms_deg;
      p.added_deg = std::sqrt(std::max(0.0, p.rms_deg * p.rms_deg - p.shifted_factory_rms_deg * p.shifted_factory_rms_deg));
      const double* sigma = t.calibrations.back().predicted_deg;
      p.added_bound_deg = 2 * std::max({sigma[0], sigma[1], sigma[2]}) + 1;
      if (a != b) t.added_covered += p.added_deg <= p.added_bound_deg, ++t.added_pairs;
      (a == b ? own : cross).push_back(p.ratio);
      if (a != b) cross_shifted.push_back(p.shifted_ratio);
      t.pairs.push_back(p);
    }
  }
  t.median = quantile(cross, 0.5);
  t.p90 = quantile(cross, 0.9);
  t.worst = quantile(cross, 1.0);
  t.in_log_median = quantile(own, 0.5);
  t.shifted_median = quantile(cross_shifted, 0.5);
  t.shifted_p90 = quantile(cross_shifted, 0.9);
  t.shifted_worst = quantile(cross_shifted, 1.0);
  return t;
}

std::string format_cross_trial(const CrossTrialTable& t) {
  std::string out = "calibration of -> applied to: heading RMS against the truth (× the factory calibration's)\n";
  char line[256];
  for (const CrossTrialPair& p : t.pairs) {
    std::snprintf(line, sizeof line, "  %-12s -> %-12s %7.2f° (%.2f× factory %.2f°; %.2f× it shifted alike %.2f°, adds %.2f° of ≤ %.2f°)%s\n",
                  t.names[p.from].c_str(), t.names[p.to].c_str(), p.rms_deg, p.ratio, p.factory_rms_deg, p.shifted_ratio,
                  p.shifted_factory_rms_deg, p.added_deg, p.added_bound_deg, p.from == p.to ? "  in-log" : "");
    out += line;
  }
  out += "calibration: time offset, inclination, rotation-table difference from the factory (predicted 1σ) at 0/30/60° tilt\n";
  for (std::size_t i = 0; i < t.calibrations.size(); ++i) {
    const CrossTrialCalibration& c = t.calibrations[i];
    std::snprintf(line, sizeof line, "  %-12s %6.1f ms %5.1f°  %.2f° (%.2f)  %.2f° (%.2f)  %.2f° (%.2f)\n", t.names[i].c_str(),
                  1000 * c.time_offset_s, c.inclination_deg, c.table_rms_deg[0], c.predicted_deg[0], c.table_rms_deg[1],
                  c.predicted_deg[1], c.table_rms_deg[2], c.predicted_deg[2]);
    out += line;
  }
  std::snprintf(line, sizeof line, "cross-trial × factory: median %.2f×, 90th percentile %.2f×, worst %.2f× over %zu pairs; in-log median %.2f×\n",
                t.median, t.p90, t.worst, t.pairs.size() - t.calibrations.size(), t.in_log_median);
  out += line;
  std::snprintf(line, sizeof line, "× the factory read with the same time offset: median %.2f×, 90th percentile %.2f×, worst %.2f×\n",
                t.shifted_median, t.shifted_p90, t.shifted_worst);
  out += line;
  std::snprintf(line, sizeof line, "what S adds over it within 2× the predicted worst-tilt 1σ + 1°: %d of %d pairs\n", t.added_covered,
                t.added_pairs);
  return out + line;
}

std::string cross_trial_json(const CrossTrialTable& t) {
  nlohmann::json j;
  j["format"] = "ironcal.crosstrial.v1";
  j["logs"] = t.names;
  for (std::size_t i = 0; i < t.calibrations.size(); ++i) {
    const CrossTrialCalibration& c = t.calibrations[i];
    j["calibrations"].push_back({{"log", t.names[i]},
                                 {"magnetometer_time_offset_s", c.time_offset_s},
                                 {"inclination_deg", c.inclination_deg},
                                 {"tilt_deg", {0, 30, 60}},
                                 {"table_rms_deg", {c.table_rms_deg[0], c.table_rms_deg[1], c.table_rms_deg[2]}},
                                 {"predicted_rms_deg", {c.predicted_deg[0], c.predicted_deg[1], c.predicted_deg[2]}}});
  }
  for (const CrossTrialPair& p : t.pairs)
    j["pairs"].push_back({{"calibrated_on", t.names[p.from]},
                          {"applied_to", t.names[p.to]},
                          {"rms_deg", p.rms_deg},
                          {"factory_rms_deg", p.factory_rms_deg},
                          {"ratio", p.ratio},
                          {"shifted_factory_rms_deg", p.shifted_factory_rms_deg},
                          {"shifted_ratio", p.shifted_ratio},
                          {"added_deg", p.added_deg},
                          {"added_bound_deg", p.added_bound_deg}});
  j["median_ratio"] = t.median;
  j["p90_ratio"] = t.p90;
  j["worst_ratio"] = t.worst;
  j["in_log_median_ratio"] = t.in_log_median;
  j["shifted_median_ratio"] = t.shifted_median;
  j["shifted_p90_ratio"] = t.shifted_p90;
  j["shifted_worst_ratio"] = t.shifted_worst;
  j["added_covered_pairs"] = t.added_covered;
  return j.dump(2) + "\n";
}

}  // namespace ironcal::app
