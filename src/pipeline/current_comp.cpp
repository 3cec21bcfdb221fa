#include "pipeline/current_comp.hpp"

#include "ironcal/strapdown.hpp"
#include "util/errors.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>

namespace ironcal::app {

double current_at(const Log& log, double t) {
  const std::vector<CurrentSample>& c = log.current;
  const auto after = std::lower_bound(c.begin(), c.end(), t, [](const CurrentSample& s, double x) { return s.t < x; });
  if (after == c.begin()) return c.front().amps;
  if (after == c.end()) return c.back().amps;
  const CurrentSample& a = *(after - 1);
  const double span = after->t - a.t;
  return span > 0 ? a.amps + (after->amps - a.amps) * (t - a.t) / span : after->amps;
}

std::vector<double> current_at(const Log& log, const std::vector<Observation>& obs) {
  if (log.current.empty())
    throw InputError(log.path + ": --current: the log has no battery current (ULog battery_status, DataFlash BAT or CURR)");
  std::vector<double> out;
  out.reserve(obs.size());
  for (const Observation& o : obs) out.push_back(current_at(log, o.t));
  return out;
}

bool current_varies(const Log& log, double min_sigma_a) {
  if (log.current.empty() || log.mag.size() < 2) return false;
  double n = 0, mean = 0, m2 = 0;
  for (const MagSample& m : log.mag) {  // Welford
    const double a = current_at(log, m.t), d = a - mean;
    n += 1;
    mean += d / n;
    m2 += d * (a - mean);
  }
  return std::sqrt(m2 / (n - 1)) >= min_sigma_a;
}

Log without_current_field(Log log, const Eigen::Vector3d& per_ampere) {
  if (log.current.empty()) return log;
  for (MagSample& m : log.mag) m.mag -= per_ampere * current_at(log, m.t);
  return log;
}

std::vector<Eigen::Quaterniond> attitude_at_bias(const std::vector<Observation>& obs, const Eigen::Vector3d& db, const GyroCorrection<double>& ds) {
  std::vector<Eigen::Quaterniond> out;
  out.reserve(obs.size());
  BiasCorrectionChain<double> chain(db, ds);
  for (size_t i = 0; i < obs.size(); ++i) {
    const Observation& o = obs[i];
    if (i > 0 && o.chain != obs[i - 1].chain) chain = BiasCorrectionChain<double>(db, ds);
    chain.next(o.q_b2t, o.bias_sensitivity);
    out.push_back(chain.q);
  }
  return out;
}

CurrentStep fit_current_step(const std::vector<Observation>& obs, const std::vector<double>& amps,
                             const std::vector<Eigen::Vector3d>& target, const Eigen::Matrix<double, 3, 4>& S,
                             const std::string& path, double min_spread_a) {
  // Trim: residuals of the held calibration beyond 4× their RMS (disturbed samples).
  double sum = 0;
  std::vector<double> r2(obs.size());
  for (size_t i = 0; i < obs.size(); ++i) {
    r2[i] = (S.col(0) + S.rightCols<3>() * obs[i].m_raw - target[i]).squaredNorm();
    sum += r2[i];
  }
  const double limit = 16 * sum / std::max<size_t>(1, obs.size());
  Eigen::Matrix<double, 5, 5> XtX = Eigen::Matrix<double, 5, 5>::Zero();
  Eigen::Matrix<double, 5, 3> XtY = Eigen::Matrix<double, 5, 3>::Zero();
  double n = 0, mean = 0, m2 = 0;
  for (size_t i = 0; i < obs.size(); ++i) {
    if (r2[i] > limit) continue;
    Eigen::Matrix<double, 5, 1> x;
    x << 1, obs[i].m_raw, amps[i];
    XtX.noalias() += x * x.transpose();
    XtY.noalias() += x * target[i].transpose();
    n += 1;  // Welford: the current's spread
    const double d = amps[i] - mean;
    mean += d / n;
    m2 += d * (amps[i] - mean);
  }
  const double spread = n > 1 ? std::sqrt(m2 / (n - 1)) : 0;
  if (!(spread >= min_spread_a)) {
    char b[200];
    std::snprintf(b, sizeof b, ": --current: the battery current hardly varies (σ %.2f A over the samples): its field "
                  "cannot be told from the hard iron; record with the throttle changing (climbs, hover, descents)", spread);
    throw DegenerateData(path + b);
  }
  const Eigen::LDLT<Eigen::Matrix<double, 5, 5>> ldlt(XtX);
  const Eigen::Matrix<double, 5, 3> beta = ldlt.solve(XtY);
  const Eigen::Matrix<double, 5, 5> inv = ldlt.solve(Eigen::Matrix<double, 5, 5>::Identity());
  Eigen::Vector3d d, var_d;
  for (int k = 0; k < 3; ++k) {
    double sse = 0;
    for (size_t i = 0; i < obs.size(); ++i) {
      if (r2[i] > limit) continue;
      Eigen::Matrix<double, 5, 1> x;
      x << 1, obs[i].m_raw, amps[i];
      sse += std::pow(x.dot(beta.col(k)) - target[i][k], 2);
    }
    d[k] = beta(4, k);
    var_d[k] = sse / std::max(1.0, n - 5) * inv(4, 4);
  }
  // h = A·(m − c·I) + s0 = A·m + s0 + d·I: c = −A⁻¹d, its covariance A⁻¹·diag(var d)·A⁻ᵀ.
  const Eigen::Matrix3d Ainv = S.rightCols<3>().inverse();
  CurrentStep step;
  step.c = -Ainv * d;
  step.sigma = (Ainv * var_d.asDiagonal() * Ainv.transpose()).diagonal().cwiseSqrt();
  return step;
}

Log with_magnetometer_time_offset(Log log, double offset_s) {
  if (offset_s != 0)
    for (MagSample& m : log.mag) m.t -= offset_s;  // one shift keeps the stream in order
  return log;
}

Log field_for_calibration(const CalibrationFile& cal, Log log) {
  if (cal.current_per_ampere) {
    if (log.current.empty())
      throw InputError(log.path + ": the calibration corrects for the battery current (\"current_coupling\"), but this log "
                                  "has no current stream");
    log = without_current_field(std::move(log), *cal.current_per_ampere);
  }
  return with_magnetometer_time_offset(std::move(log), cal.magnetometer_time_offset_s);
}

}  // namespace ironcal::app
