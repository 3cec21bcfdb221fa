#include "sim/experiments.hpp"

#include "io/files.hpp"
#include "ironcal/kf12.hpp"
#include "ironcal/symmetric_eigen.hpp"
#include "pipeline/calibrate_internal.hpp"
#include "util/errors.hpp"

#include <nlohmann/json.hpp>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>

namespace ironcal::app {

using nlohmann::json;

CaseRun run_case(const Log& log, const SimTruth& truth, Method method, const PaperCase& c) {
  CalibrateOptions opt;
  opt.method = method;
  opt.heading0 = deg2rad(truth.config.heading0_deg + c.heading0_error_deg);
  opt.inclination = deg2rad(truth.config.inclination_deg + c.inclination_error_deg);
  opt.accept_poor = true;  // the paper's cases measure the filters' errors, refused or not
  CaseRun run;
  run.calibration = calibrate(log, opt);
  run.heading = heading_test(run.calibration.S, truth);
  run.heading0_error_deg = rad2deg(wrap_pi(run.calibration.heading0 - deg2rad(truth.config.heading0_deg)));
  run.inclination_error_deg = rad2deg(run.calibration.inclination) - truth.config.inclination_deg;
  return run;
}

std::vector<TableKey> table1_keys() {
  return {{"kf12_case1", Method::Kf12, 0},   {"kf12_case2", Method::Kf12, 1},   {"ekf14_case1", Method::Ekf14, 0},
          {"ekf14_case2", Method::Ekf14, 1}, {"ekf14_case3", Method::Ekf14, 2}, {"refined_case3", Method::Refined, 2}};
}

std::vector<AxisUpCurve> axis_up_curves(const Eigen::Matrix<double, 3, 4>& S, const SimTruth& truth, int points) {
  const Eigen::Vector3d field = earth_field(truth.config.horizontal_field, deg2rad(truth.config.inclination_deg));
  const Eigen::Quaterniond up_rot[3] = {Eigen::Quaterniond(Eigen::AngleAxisd(-M_PI / 2, Eigen::Vector3d::UnitY())),
                                        Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitX())),
                                        Eigen::Quaterniond::Identity()};
  std::vector<AxisUpCurve> out;
  for (int axis = 0; axis < 3; ++axis) {
    AxisUpCurve c;
    c.up_axis = axis;
    const int u = (axis + 1) % 3, v = (axis + 2) % 3;
    // Conic a x² + b xy + c y² + d x + e y = 1 by least squares, for the centre and axis ratio.
    Eigen::Matrix<double, 5, 5> AtA = Eigen::Matrix<double, 5, 5>::Zero();
    Eigen::Matrix<double, 5, 1> Atb = Eigen::Matrix<double, 5, 1>::Zero();
    double radius_sum = 0;
    for (int i = 0; i < points; ++i) {
      const Eigen::Quaterniond q = heading_quat(2 * M_PI * i / points) * up_rot[axis];
      const Eigen::Vector3d m = compensate<double>(S, distort<double>(truth.k, truth.b, q.conjugate() * field));
      const Eigen::Vector2d p(m(u), m(v));
      c.points.push_back(p);
      const Eigen::Matrix<double, 5, 1> row(p.x() * p.x(), p.x() * p.y(), p.y() * p.y(), p.x(), p.y());
      AtA += row * row.transpose();
      Atb += row;
    }
    const Eigen::Matrix<double, 5, 1> k = AtA.ldlt().solve(Atb);
    Eigen::Matrix2d A;
    A << k(0), k(1) / 2, k(1) / 2, k(2);
    c.center = -0.5 * A.ldlt().solve(Eigen::Vector2d(k(3), k(4)));
    const Eigen::Vector2d ev = symmetric_eigen<double, 2>(A).values.cwiseAbs();
    c.axis_ratio = std::sqrt(ev.minCoeff() / ev.maxCoeff());
    for (const Eigen::Vector2d& p : c.points) radius_sum += (p - c.center).norm();
    c.mean_radius = radius_sum / points;
    out.push_back(c);
  }
  return out;
}

namespace {

struct Stat {
  double sum = 0, sum_sq = 0;
  int n = 0;
  void add(double x) { sum += x, sum_sq += x * x, ++n; }
  double mean() const { return n ? sum / n : 0; }
  double spread() const { return n > 1 ? std::sqrt(std::max(0.0, (sum_sq - sum * sum / n) / (n - 1))) : 0; }
};

/// The estimates over time of the paper's filters for one seed (Figs. 3–4).
std::string filter_history_csv(const Log& log, const SimTruth& truth, Method method, const PaperCase& c) {
  CalibrateOptions opt;
  opt.heading0 = deg2rad(truth.config.heading0_deg + c.heading0_error_deg);
  opt.inclination = deg2rad(truth.config.inclination_deg + c.inclination_error_deg);
  const Alignment al = align_on_static_start(log, opt.attitude);
  const std::vector<Observation> obs = integrate_observations(log, al, al.gyro_bias, opt.attitude).obs;
  GlobalInitAccumulator<double> acc;
  const detail::FilterSetup f = detail::filter_setup(obs, opt, solve_global_init(acc, 1.0));
  std::string out = "t,s11,s12,s13,s14,s21,s22,s23,s24,s31,s32,s33,s34,heading0_deg,inclination_deg\n";
  char line[512];
  auto row = [&](double t, const Eigen::Matrix<double, 12, 1>& s, double h, double incl) {
    int n = std::snprintf(line, sizeof line, "%.3f", t);
    for (int i = 0; i < 12; ++i) n += std::snprintf(line + n, sizeof line - n, ",%.6f", s(i));
    std::snprintf(line + n, sizeof line - n, ",%.4f,%.4f\n", rad2deg(h), rad2deg(incl));
    out += line;
  };
  if (method == Method::Kf12) {
    Kf12Params<double> p;
    p.horizontal_field = f.m0, p.inclination = f.inclination, p.heading0 = f.heading0, p.measurement_sigma = f.sigma;
    p.prior_sigma_offset = f.field_norm;
    Kf12State<double> s = kf12_init(p);
    const Eigen::Vector3d field_sd = kf12_field_in_strapdown_frame(p);
    for (size_t i = 0; i < obs.size(); ++i) {
      kf12_step<double>(s, p, field_sd, obs[i].q_b2t, obs[i].m_raw);
      if (i % 10 == 0) row(obs[i].t, s.x, f.heading0, f.inclination);
    }
  } else {
    Ekf14Params<double> p;
    p.horizontal_field = f.m0, p.measurement_sigma = f.sigma, p.prior_sigma_offset = f.field_norm;
    Ekf14State<double> s = ekf14_init<double>(p, f.heading0, f.inclination);
    for (size_t i = 0; i < obs.size(); ++i) {
      ekf14_step<double>(s, p, obs[i].q_b2t, obs[i].m_raw);
      if (i % 10 == 0) row(obs[i].t, s.x.head<12>(), s.x(kHeading0), std::atan(s.x(kTanIncl)));
    }
  }
  return out;
}

std::string heading_csv(const HeadingTest& t) {
  std::string out = "tilt_deg,point,heading_deg,error_deg\n";
  char line[128];
  for (const TiltResult& r : t.tilts)
    for (size_t i = 0; i < r.errors_deg.size(); ++i) {
      std::snprintf(line, sizeof line, "%.0f,%zu,%.1f,%.6f\n", r.tilt_deg, i, 360.0 * i / r.errors_deg.size(), r.errors_deg[i]);
      out += line;
    }
  return out;
}

std::string axis_up_csv(const std::vector<AxisUpCurve>& curves) {
  std::string out = "up_axis,u,v\n";
  char line[128];
  for (const AxisUpCurve& c : curves)
    for (const Eigen::Vector2d& p : c.points) {
      std::snprintf(line, sizeof line, "%c,%.6f,%.6f\n", "xyz"[c.up_axis], p.x(), p.y());
      out += line;
    }
  return out;
}

std::string attitude_csv(const Log& log) {
  std::string out = "t,roll_deg,pitch_deg,heading_deg\n";
  char line[128];
  for (size_t i = 0; i < log.truth.size(); i += 10) {
    const Eigen::Matrix3d R = log.truth[i].q_b2t.toRotationMatrix();
    const double pitch = rad2deg(std::asin(std::clamp(R(2, 1), -1.0, 1.0)));  // forward (+y) axis elevation
    const double roll = rad2deg(std::atan2(-R(2, 0), R(2, 2)));
    std::snprintf(line, sizeof line, "%.3f,%.3f,%.3f,%.3f\n", log.truth[i].t, roll, pitch, rad2deg(heading_of(log.truth[i].q_b2t)));
    out += line;
  }
  return out;
}

}  // namespace

UncertaintyStudy uncertainty_study(int seeds, const SimConfig& base, const CalibrateOptions& opt) {
  UncertaintyStudy u;
  u.seeds = seeds;
  for (int seed = 1; seed <= seeds; ++seed) {
    SimConfig cfg = base;
    cfg.seed = static_cast<std::uint64_t>(1000 + seed);
    SimTruth truth;
    const Log log = simulate(cfg, &truth);
    const CalibrationResult r = calibrate(log, opt);
    const double dh = wrap_pi(r.heading0 - deg2rad(cfg.heading0_deg));
    const double di = r.inclination - deg2rad(cfg.inclination_deg);
    u.nees_heading0 += dh * dh / (*r.heading0_sigma * *r.heading0_sigma);
    u.nees_inclination += di * di / (*r.inclination_sigma * *r.inclination_sigma);
    u.rms_error_heading0_deg += rad2deg(dh) * rad2deg(dh);
    u.rms_error_inclination_deg += rad2deg(di) * rad2deg(di);
    u.reported_sigma_heading0_deg += rad2deg(*r.heading0_sigma);
    u.reported_sigma_inclination_deg += rad2deg(*r.inclination_sigma);
    // Fisher information at the truth: true attitude (ψ0 = 0 in the reference frame), true S, m0, σ,
    // of what calibrate estimates with a perfect attitude: S, ψ0, θ and the magnetometer's time offset.
    const std::vector<Observation> obs = ground_truth_observations(log);
    RefineVector<double> p = RefineVector<double>::Zero();
    p.head<12>() = s_to_state<double>(truth.S);
    p(kRefTanIncl) = std::tan(deg2rad(cfg.inclination_deg));
    Eigen::Matrix<double, 15, 15> info = Eigen::Matrix<double, 15, 15>::Zero();
    RefineJacobian<double> J;
    Eigen::Matrix<double, 3, 15> Jc;
    for (const Observation& o : obs) {
      refine_residual<double>(p, cfg.horizontal_field, o.q_b2t.toRotationMatrix(), o.bias_sensitivity, o.m_raw, &J, o.omega);
      Jc << J.leftCols<14>(), J.col(kRefTimeOffset);
      info += Jc.transpose() * Jc / (cfg.mag_noise * cfg.mag_noise);
    }
    const Eigen::Matrix<double, 15, 15> crb = info.ldlt().solve(Eigen::Matrix<double, 15, 15>::Identity());
    const double t = p(kRefTanIncl);
    u.crb_heading0_deg += rad2deg(std::sqrt(crb(kRefHeading0, kRefHeading0)));
    u.crb_inclination_deg += rad2deg(std::sqrt(crb(kRefTanIncl, kRefTanIncl)) / (1 + t * t));
  }
  u.nees_heading0 /= seeds, u.nees_inclination /= seeds;
  u.rms_error_heading0_deg = std::sqrt(u.rms_error_heading0_deg / seeds);
  u.rms_error_inclination_deg = std::sqrt(u.rms_error_inclination_deg / seeds);
  u.crb_heading0_deg /= seeds, u.crb_inclination_deg /= seeds;
  u.reported_sigma_heading0_deg /= seeds, u.reported_sigma_inclination_deg /= seeds;
  return u;
}

std::string run_reproduce(int seeds, const std::string& out_dir, std::string* table_text) {
  if (seeds < 1) throw InputError("--seeds: must be at least 1");
  const std::vector<TableKey> keys = table1_keys();
  const double tilts[3] = {0, 30, 60};
  std::map<std::string, std::array<Stat, 3>> max_stat, std_stat;
  std::map<std::string, Stat> heading_err, incl_err;
  std::map<std::string, std::array<Stat, 3>> axis_ratio;
  if (!out_dir.empty()) std::filesystem::create_directories(out_dir);
  for (int seed = 1; seed <= seeds; ++seed) {
    SimConfig cfg;
    cfg.seed = static_cast<std::uint64_t>(seed);
    SimTruth truth;
    const Log log = simulate(cfg, &truth);
    std::vector<std::pair<std::string, HeadingTest>> tests = {{"before", heading_test(identity_calibration<double>(), truth)}};
    std::vector<std::pair<std::string, Eigen::Matrix<double, 3, 4>>> calibrations = {{"before", identity_calibration<double>()}};
    for (const TableKey& k : keys) {
      const CaseRun run = run_case(log, truth, k.method, kPaperCases[k.case_index]);
      tests.emplace_back(k.key, run.heading);
      calibrations.emplace_back(k.key, run.calibration.S);
      heading_err[k.key].add(std::abs(run.heading0_error_deg));
      incl_err[k.key].add(std::abs(run.inclination_error_deg));
    }
    for (const auto& [key, S] : calibrations) {
      const std::vector<AxisUpCurve> curves = axis_up_curves(S, truth);
      for (int a = 0; a < 3; ++a) axis_ratio[key][a].add(curves[a].axis_ratio);
      if (seed == 1 && !out_dir.empty()) write_file_atomic(out_dir + "/axis_up_" + key + ".csv", axis_up_csv(curves));
    }
    for (const auto& [key, t] : tests) {
      for (int i = 0; i < 3; ++i) {
        max_stat[key][i].add(t.tilts[i].max_abs_deg);
        std_stat[key][i].add(t.tilts[i].std_deg);
      }
      if (seed == 1 && !out_dir.empty()) write_file_atomic(out_dir + "/heading_" + key + ".csv", heading_csv(t));
    }
    if (seed == 1 && !out_dir.empty()) {
      write_file_atomic(out_dir + "/attitude.csv", attitude_csv(log));
      for (const TableKey& k : keys)
        if (k.method != Method::Refined)
          write_file_atomic(out_dir + "/history_" + k.key + ".csv", filter_history_csv(log, truth, k.method, kPaperCases[k.case_index]));
    }
  }
  json j;
  j["seeds"] = seeds;
  std::vector<std::string> all_keys = {"before"};
  for (const TableKey& k : keys) all_keys.push_back(k.key);
  std::string text = "Table I (mean over seeds; ± spread across seeds), heading error in deg\n";
  text += "key              tilt 0: max / std          tilt 30: max / std         tilt 60: max / std\n";
  char line[256];
  for (const std::string& key : all_keys) {
    int n = std::snprintf(line, sizeof line, "%-15s", key.c_str());
    for (int i = 0; i < 3; ++i) {
      const Stat &mx = max_stat[key][i], &sd = std_stat[key][i];
      j["table1"][key][std::to_string(static_cast<int>(tilts[i]))] = {
          {"max_deg", mx.mean()}, {"std_deg", sd.mean()}, {"max_deg_spread", mx.spread()}, {"std_deg_spread", sd.spread()}};
      n += std::snprintf(line + n, sizeof line - n, "  %6.3f±%5.3f / %5.3f±%5.3f", mx.mean(), mx.spread(), sd.mean(), sd.spread());
    }
    text += line;
    text += "\n";
    j["axis_up_ratio"][key] = {axis_ratio[key][0].mean(), axis_ratio[key][1].mean(), axis_ratio[key][2].mean()};
  }
  text += "estimates (mean |error| over seeds): initial heading, inclination (deg)\n";
  for (const TableKey& k : keys) {
    j["estimates"][k.key] = {{"initial_heading_error_deg", heading_err[k.key].mean()},
                             {"inclination_error_deg", incl_err[k.key].mean()}};
    if (k.method == Method::Kf12) continue;  // kf12 estimates neither: it trusts the guesses
    std::snprintf(line, sizeof line, "%-15s  %.3f  %.3f\n", k.key.c_str(), heading_err[k.key].mean(), incl_err[k.key].mean());
    text += line;
  }
  const UncertaintyStudy u = uncertainty_study(seeds);
  j["uncertainty"] = {{"nees_initial_heading", u.nees_heading0}, {"nees_inclination", u.nees_inclination},
                      {"rms_error_initial_heading_deg", u.rms_error_heading0_deg}, {"rms_error_inclination_deg", u.rms_error_inclination_deg},
                      {"reported_sigma_initial_heading_deg", u.reported_sigma_heading0_deg},
                      {"reported_sigma_inclination_deg", u.reported_sigma_inclination_deg},
                      {"cramer_rao_initial_heading_deg", u.crb_heading0_deg}, {"cramer_rao_inclination_deg", u.crb_inclination_deg}};
  char uline[512];
  std::snprintf(uline, sizeof uline,
                "uncertainty of refined (no guesses), %d seeds: RMS error ψ0 %.4f° θ %.4f°; reported 1σ %.4f° %.4f°; "
                "NEES %.2f %.2f (1 = consistent); Cramér–Rao bound %.4f° %.4f°\n",
                seeds, u.rms_error_heading0_deg, u.rms_error_inclination_deg, u.reported_sigma_heading0_deg,
                u.reported_sigma_inclination_deg, u.nees_heading0, u.nees_inclination, u.crb_heading0_deg, u.crb_inclination_deg);
  text += uline;
  if (table_text) *table_text = text;
  return j.dump(2) + "\n";
}

}  // namespace ironcal::app
