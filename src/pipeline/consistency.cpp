#include "pipeline/consistency.hpp"

#include "ironcal/refine_solver.hpp"
#include "pipeline/chains.hpp"
#include "pipeline/current_comp.hpp"

#include <cmath>
#include <utility>

namespace ironcal::app {

namespace {

/// Current varying by this much (σ, A) makes its field visible (as calibrate's auto --current).
constexpr double kVaryingCurrentA = 1.0;

template <class T> Span<T> span_of(std::vector<T>& v) { return {v.data(), v.size()}; }
template <class T> Span<const T> span_of(const std::vector<T>& v) { return {v.data(), v.size()}; }

Eigen::Vector3d compensated_nav(const Observation& o, const Eigen::Matrix<double, 3, 4>& S) {
  return o.q_b2t * (S.col(0) + S.rightCols<3>() * o.m_raw);
}

/// The field with S fixed: Σ|v_i − f|² is least for f the mean of v_i = R_i·S·φ_i.
void fit_field(const std::vector<Observation>& obs, const Eigen::Matrix<double, 3, 4>& S, AttitudeCheck& c) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const Observation& o : obs) mean += compensated_nav(o, S);
  mean /= static_cast<double>(obs.size());
  c.m0 = mean.head<2>().norm();
  c.heading0 = std::atan2(-mean.x(), mean.y());  // as align_chain_headings
  c.inclination = std::atan2(-mean.z(), c.m0);
  double ss = 0, sh = 0;
  const double az = azimuth<double>(mean);
  for (const Observation& o : obs) {
    const Eigen::Vector3d v = compensated_nav(o, S);
    ss += (v - mean).squaredNorm();
    const double d = wrap_pi(azimuth<double>(v) - az);
    sh += d * d;
  }
  c.residual_rms = std::sqrt(ss / (3.0 * obs.size()));
  c.heading_residual_rms = std::sqrt(sh / obs.size());
}

/// Gauss–Newton of the refinement's model (refine.hpp) from S and the fitted field, the gyro bias
/// with run_refined's prior: the S the attitude prefers, and its covariance as run_refined derives it.
void fit_reference(const std::vector<Observation>& obs, const Eigen::Matrix<double, 3, 4>& S, const AttitudeCheckOptions& opt,
                   AttitudeCheck& c) {
  const std::size_t n = obs.size();
  std::vector<Eigen::Vector3d> r(n);
  std::vector<double> r2(n), scratch(n);
  std::vector<char> rejected(n, 0);
  std::vector<float> weight(n);
  RefineParams<double> par;
  refine_attitude_weights(span_of(obs), span_of(weight), par, true);
  std::vector<RefineChain<double>> chains(chain_count(obs));
  for (RefineChain<double>& ch : chains) ch.psi = c.heading0;
  const RefineWorkspace<double> ws{span_of(r), span_of(r2), span_of(scratch), span_of(rejected),
                                   span_of(std::as_const(weight)), span_of(chains), main_chain(obs)};
  RefineEstimate<double> est;
  est.p.head<12>() = s_to_state<double>(S);
  est.p(kRefHeading0) = c.heading0;
  est.p(kRefTanIncl) = std::tan(c.inclination);
  RefinePriors<double> priors;  // δb held by its default σ unless given
  if (opt.gyro_bias_sigma) priors.bias_sigma = *opt.gyro_bias_sigma;
  RefinePass<double> pass;
  refine_accumulate(pass, ws, span_of(obs), est, c.m0, 1.0, false, 0.0, par);
  est.sigma2 = refine_residual_variance(ws);
  if (refine_iterate(ws, span_of(obs), c.m0, priors, par, false, est, pass, 0.0, par.stop_decrease) != RefineStatus::Ok) {
    c.degenerate = true;
    return;
  }
  const double sigma2_post = pass.sum_sq_used / std::max(1.0, 3.0 * pass.used - kRefCounted);
  const RefineMatrix<double> info = pass.ne.information() * (pass.sigma2 / sigma2_post);
  const Eigen::LDLT<RefineMatrix<double>> ldlt(info);
  if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 0)) {
    c.degenerate = true;
    return;
  }
  const RefineMatrix<double> cov = refine_correlation_inflation(span_of(std::as_const(r)), span_of(std::as_const(rejected))) *
                                   ldlt.solve(RefineMatrix<double>::Identity());
  c.S_ref = s_from_state<double>(est.p);
  c.S_ref_cov = cov.topLeftCorner<12, 12>();
  c.ref_m0 = c.m0;
  c.ref_inclination = std::atan(est.p(kRefTanIncl));
  c.ref_residual_rms = std::sqrt(pass.sum_sq_used / std::max(1.0, 3.0 * pass.used));
}

}  // namespace

bool current_field_visible(const Log& log) { return !log.current.empty() && current_varies(log, kVaryingCurrentA); }

AttitudeCheck check_against_attitude(const Log& log, const std::vector<Observation>& obs_in,
                                     const Eigen::Matrix<double, 3, 4>& S, const AttitudeCheckOptions& opt) {
  AttitudeCheck c;
  if (obs_in.empty()) {
    c.degenerate = true;
    return c;
  }
  fit_field(obs_in, S, c);
  std::vector<Observation> corrected;  // a copy only when the current's field is taken out
  if (!opt.current_modelled && current_field_visible(log)) {
    corrected = obs_in;
    std::vector<Observation>& obs = corrected;
    // The residual regressed on the current, attitude and field held (current_comp.hpp).
    const std::vector<double> amps = current_at(log, obs);
    const Eigen::Vector3d field_sd = heading_rotation(c.heading0).transpose() * earth_field(c.m0, c.inclination);
    std::vector<Eigen::Vector3d> target;
    target.reserve(obs.size());
    for (const Observation& o : obs) target.push_back(o.q_b2t.conjugate() * field_sd);
    const CurrentStep step = fit_current_step(obs, amps, target, S, log.path);
    double mean = 0, sq = 0;
    for (double a : amps) mean += a;
    mean /= static_cast<double>(amps.size());
    for (double a : amps) sq += (a - mean) * (a - mean);
    c.current_per_ampere = step.c;
    c.amps_sigma = std::sqrt(sq / static_cast<double>(amps.size()));
    c.amps_mean_square = mean * mean + c.amps_sigma * c.amps_sigma;
    for (size_t i = 0; i < obs.size(); ++i) obs[i].m_raw -= step.c * (amps[i] - mean);  // the reference without it
  }
  if (opt.reference) fit_reference(corrected.empty() ? obs_in : corrected, S, opt, c);
  return c;
}

}  // namespace ironcal::app
