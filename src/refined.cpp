// The default method (docs/derivation.md): the closed-form global start, one pass of the paper's
// EKF from it, then Gauss–Newton over all samples on [S, ψ0, tan θ, gyro bias] with the
// attitude re-expressed for each new bias (strapdown.hpp, BiasCorrectionChain), χ² gating of
// disturbed samples, and covariances from the final information matrix.
#include "calibrate_internal.hpp"
#include "io_util.hpp"
#include "motion.hpp"
#include "pipeline/chains.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <tuple>
#include <utility>

namespace ironcal::app::detail {
namespace {

// The gyro-bias prior: what the static period knows, the std of its mean, but no tighter than the
// in-run bias instability of a consumer MEMS gyro (~20°/h) nor looser than kBiasPriorMaxSigma.
constexpr double kBiasInstability = 1e-4;  // rad/s
constexpr double kBiasPriorMaxSigma = 0.005;  // rad/s
// Without a rest the bias comes from the gyro–gravity fit, whose own σ ignores the linear
// accelerations and timing jitter of hand-held motion; up to a cheap MEMS gyro's ~3°/s.
constexpr double kFittedBiasMinSigma = 0.002, kFittedBiasMaxSigma = 0.05;  // rad/s

// Logs longer than this are first solved on every k-th sample (the coarse phase), then
// finished on all of them from that start: the full-data iterations are few.
constexpr size_t kCoarseSamples = 50000;

struct Pass {
  /// The normal equations of p: the reference chain's, with every other chain's heading
  /// eliminated (Schur complement, `reduce`), and the priors.
  NormalEquations<double, kRefSize> ne;
  std::vector<RefineNormalEquations<double>> chain_ne;  // per chain, its own heading in slot 12
  /// Back-substitution of the eliminated headings: δψ_c = −(g_c + h_c·δp)/H_c (0 when H_c = 0).
  std::vector<RefineVector<double>> elim_h;
  std::vector<double> elim_g, elim_H;
  std::vector<double> r2;  // |r|² per observation
  std::vector<Eigen::Vector3d> r;  // residual per observation
  double sum_sq_used = 0;
  long used = 0;
  double sigma2 = 1;  // the noise variance this pass was weighted with
};

/// The samples of a solve and their weights (attitude_weights).
struct Samples {
  const std::vector<Observation>& obs;
  std::vector<float> weight;
  int chains = 1;  // attitude chains (Observation::chain), each with its own heading
  int ref = 0;     // the chain whose heading is p's (the one with the most samples)
};

/// Consecutive samples within 0.6° of attitude of each other (a rest, a slow turn) share the
/// error that dominates a real log: the field's inhomogeneity at that spot and the attitude
/// error then. So a run of them counts as at most kSamplesPerRun samples (each of its n weighs
/// kSamplesPerRun/n), and the fit weighs orientations, not time. The paper's procedure turns
/// ~0.2° a sample at 100 Hz, so its turns keep nearly full weight; its static start does not.
/// BROAD 01 heading RMS: 4.46° with every sample in full (the 35 s static start pins S to one
/// direction), 3.36° with this, 3.30° with the bias prior below too, 3.29° with the factory
/// calibration (docs/accuracy.md).
constexpr double kRunAngleRad = 0.01;
constexpr float kSamplesPerRun = 3;

std::vector<float> attitude_weights(const std::vector<Observation>& obs, bool by_attitude,
                                    double* downweighted_s = nullptr) {
  std::vector<float> w(obs.size(), 1.0f);
  if (downweighted_s) *downweighted_s = 0;
  if (!by_attitude) return w;
  for (size_t begin = 0; begin < obs.size();) {
    size_t end = begin + 1;
    while (end < obs.size() && obs[end].q_b2t.angularDistance(obs[begin].q_b2t) < kRunAngleRad) ++end;
    const auto n = static_cast<float>(end - begin);
    if (n > kSamplesPerRun) {
      std::fill(w.begin() + begin, w.begin() + end, kSamplesPerRun / n);
      if (downweighted_s) *downweighted_s += obs[end - 1].t - obs[begin].t;
    }
    begin = end;
  }
  return w;
}

/// obs[0], obs[k], obs[2k], ...: the samples of a coarse phase.
std::vector<Observation> every_kth(const std::vector<Observation>& obs, size_t k) {
  std::vector<Observation> out;
  out.reserve(obs.size() / k + 1);
  for (size_t i = 0; i < obs.size(); i += k) out.push_back(obs[i]);
  return out;
}

/// The sums of one part of a pass.
struct PartSums {
  std::vector<RefineNormalEquations<double>> ne;  // per attitude chain
  double sum_sq_used = 0;
  long used = 0;
};

/// Steps the bias chain to observation i; a new attitude chain starts it afresh.
void chain_to(BiasCorrectionChain<double>& chain, int& chain_index, const Observation& o) {
  if (o.chain != chain_index) {
    chain = BiasCorrectionChain<double>(chain.db);
    chain_index = o.chain;
  }
  chain.next(o.q_b2t, o.bias_sensitivity);
}

/// Samples [from, to) of a pass; `chain` holds the re-expressed attitude up to `from`, of the
/// attitude chain `chain_index` (−1: none yet).
void accumulate_part(Pass& pass, PartSums& out, const Samples& samples, size_t from, size_t to,
                     const std::vector<RefineModel<double>>& models, bool chained, BiasCorrectionChain<double> chain,
                     int chain_index, double w, std::vector<char>* rejected, double regate) {
  out.ne.assign(samples.chains, RefineNormalEquations<double>());
  for (size_t i = from; i < to; ++i) {
    const Observation& o = samples.obs[i];
    const RefineModel<double>& model = models[o.chain];
    RefineLinearization<double> lin;
    if (chained) {
      chain_to(chain, chain_index, o);
      lin = refine_linearize<double>(model, chain.R, chain.G, o.m_raw);
    } else {
      lin = refine_linearize<double>(model, o.q_b2t.toRotationMatrix(), o.bias_sensitivity, o.m_raw);
    }
    const double r2 = lin.r.squaredNorm();
    pass.r2[i] = r2;
    pass.r[i] = lin.r;
    if (regate > 0) (*rejected)[i] = r2 * w > regate;
    if (rejected && (*rejected)[i]) continue;
    out.ne[o.chain].add(lin, w * samples.weight[i]);
    out.sum_sq_used += r2;
    ++out.used;
  }
}

/// The refinement's models of one pass, one per attitude chain (its own heading).
std::vector<RefineModel<double>> chain_models(const Samples& samples, const RefineVector<double>& p,
                                              const std::vector<double>& psi, double m0) {
  RefineVector<double> p_lin = p;
  p_lin.tail<3>().setZero();
  std::vector<RefineModel<double>> models;
  for (int c = 0; c < samples.chains; ++c) {
    RefineVector<double> p_c = p_lin;
    if (c != samples.ref) p_c(kRefHeading0) = psi[c];
    models.emplace_back(p_c, m0);
  }
  return models;
}

/// The reference chain's normal equations plus every other chain's with its heading eliminated:
/// ψ_c couples only to the shared parameters, so the Schur complement of its one diagonal entry
/// leaves the normal equations of p exact (docs/derivation.md, "attitude chains").
void reduce(Pass& pass, int ref) {
  const int chains = static_cast<int>(pass.chain_ne.size());
  RefineMatrix<double> H = pass.chain_ne[ref].information();
  RefineVector<double> g = pass.chain_ne[ref].Jtr;
  double cost = pass.chain_ne[ref].cost;
  pass.elim_h.assign(chains, RefineVector<double>::Zero());
  pass.elim_g.assign(chains, 0.0);
  pass.elim_H.assign(chains, 0.0);
  for (int c = 0; c < chains; ++c) {
    if (c == ref) continue;
    RefineMatrix<double> Hc = pass.chain_ne[c].information();
    RefineVector<double> h = Hc.col(kRefHeading0);
    const double hcc = h(kRefHeading0), gc = pass.chain_ne[c].Jtr(kRefHeading0);
    h(kRefHeading0) = 0;
    Hc.row(kRefHeading0).setZero();
    Hc.col(kRefHeading0).setZero();
    RefineVector<double> gs = pass.chain_ne[c].Jtr;
    gs(kRefHeading0) = 0;
    H += Hc;
    g += gs;
    if (hcc > 0) {
      H -= h * h.transpose() / hcc;
      g -= h * (gc / hcc);
      pass.elim_h[c] = h;
      pass.elim_g[c] = gc;
      pass.elim_H[c] = hcc;
    }
    cost += pass.chain_ne[c].cost;
  }
  pass.ne = NormalEquations<double, kRefSize>();
  pass.ne.JtJ = H;
  pass.ne.Jtr = g;
  pass.ne.cost = cost;
}

/// Above this many samples a pass runs as two parts on two threads. The second part first runs
/// the chain alone over the first part's samples (half the cost of the full step), so the split
/// sits at 2/3 when chained. The split depends only on the sample count, so the result does not
/// depend on the threads: with one core the parts run one after the other.
constexpr size_t kParallelSamples = 20000;

/// One streaming pass: residuals of every observation, normal equations of the accepted ones.
/// The buffers of `pass` are reused, so repeated passes allocate nothing.
/// With `regate` > 0 the pass also gates: a sample is rejected when |r|²/σ² exceeds it.
void accumulate(Pass& pass, const Samples& samples, const RefineVector<double>& p, const std::vector<double>& psi,
                double m0, double sigma2, std::vector<char>* rejected, double regate = 0) {
  const std::vector<Observation>& obs = samples.obs;
  reserve_huge(pass.r2, obs.size(), true);
  reserve_huge(pass.r, obs.size(), true);
  pass.r2.resize(obs.size());
  pass.r.resize(obs.size());
  pass.sigma2 = sigma2;
  const double w = 1.0 / sigma2;
  // p's last three entries are the bias change since the integration: the chain applies it to
  // the attitude, and the model is linearised at δb = 0 on the chained attitude.
  const std::vector<RefineModel<double>> models = chain_models(samples, p, psi, m0);
  const bool chained = p.tail<3>().squaredNorm() > 0;
  const BiasCorrectionChain<double> chain(p.tail<3>());
  const size_t n = obs.size();
  const size_t split = n < kParallelSamples ? n : chained ? n / 3 * 2 : n / 2;
  PartSums first, second;
  auto run_second = [&] {
    BiasCorrectionChain<double> at_split = chain;
    int index = -1;
    if (chained)
      for (size_t i = 0; i < split; ++i) chain_to(at_split, index, obs[i]);
    accumulate_part(pass, second, samples, split, n, models, chained, at_split, index, w, rejected, regate);
  };
  run_in_parallel([&] { accumulate_part(pass, first, samples, 0, split, models, chained, chain, -1, w, rejected, regate); },
                  split < n ? std::function<void()>(run_second) : std::function<void()>());
  pass.chain_ne = first.ne;
  if (split < n)
    for (int c = 0; c < samples.chains; ++c) pass.chain_ne[c].merge(second.ne[c]);
  reduce(pass, samples.ref);
  pass.sum_sq_used = first.sum_sq_used + second.sum_sq_used;
  pass.used = first.used + second.used;
}

/// Residuals of consecutive samples are correlated (the gyro's random walk, a slowly varying
/// field), so N samples carry less information than N independent ones. Batch means estimate
/// the inflation 1 + 2·Σρ_k: for blocks of b samples, b·var(block mean)/var(sample) tends to it
/// as b grows. The largest over b = 10 … N/20 is taken (conservative), never below 1.
double correlation_inflation(const std::vector<Eigen::Vector3d>& r, const std::vector<char>& rejected) {
  const size_t n = r.size();
  double c0 = 0;
  long used = 0;
  for (size_t i = 0; i < n; ++i)
    if (!rejected[i]) c0 += r[i].squaredNorm(), ++used;
  if (used < 200 || !(c0 > 0)) return 1;
  const double var = c0 / used;
  double factor = 1;
  for (size_t b = 10; b <= n / 20; b *= 3) {
    double sum_sq = 0;
    long blocks = 0;
    for (size_t start = 0; start + b <= n; start += b) {
      Eigen::Vector3d mean = Eigen::Vector3d::Zero();
      long k = 0;
      for (size_t i = start; i < start + b; ++i)
        if (!rejected[i]) mean += r[i], ++k;
      if (k < static_cast<long>(b / 2)) continue;
      mean /= static_cast<double>(k);
      sum_sq += static_cast<double>(k) * mean.squaredNorm();
      ++blocks;
    }
    if (blocks >= 20) factor = std::max(factor, sum_sq / blocks / var);
  }
  return factor;
}

const char* parameter_group(int i) {
  if (i < 12) return i % 4 == 0 ? "hard-iron offsets" : (i >= 8 ? "the vertical axis (S row 3)" : "soft-iron gains");
  if (i == kRefHeading0) return "the initial heading";
  if (i == kRefTanIncl) return "the inclination";
  return "the gyro bias";
}

/// The weakest direction of the information matrix (correlation-normalised): the parameter group
/// it loads most, and the condition number.
std::pair<const char*, double> weakest_direction(const RefineMatrix<double>& info) {
  const RefineVector<double> d = info.diagonal().cwiseMax(1e-300).cwiseSqrt().cwiseInverse();
  const RefineMatrix<double> corr = d.asDiagonal() * info * d.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<RefineMatrix<double>> eig(corr);
  int worst;
  eig.eigenvectors().col(0).cwiseAbs().maxCoeff(&worst);
  return {parameter_group(worst), eig.eigenvalues()(kRefSize - 1) / std::max(eig.eigenvalues()(0), 1e-300)};
}

/// Names what the information matrix cannot determine, from its weakest direction.
std::string describe_unobservable(const RefineMatrix<double>& info) {
  const auto [group, condition] = weakest_direction(info);
  char msg[200];
  std::snprintf(msg, sizeof msg, "the data cannot determine %s (information matrix condition %.1e)", group, condition);
  return msg;
}

std::vector<TimeRange> ranges_of(const std::vector<Observation>& obs, const std::vector<char>& rejected) {
  std::vector<TimeRange> out;
  for (size_t i = 0; i < obs.size(); ++i) {
    if (!rejected[i]) continue;
    if (!out.empty() && obs[i].t - out.back().to < 0.5) {
      out.back().to = obs[i].t;
      ++out.back().samples;
    } else {
      out.push_back({obs[i].t, obs[i].t, 1});
    }
  }
  return out;
}

/// What Gauss–Newton works on besides the parameters.
struct Problem {
  const Log& log;
  const CalibrateOptions& opt;
  double m0;
  Eigen::Vector3d bias_sigma;  // prior on the bias change, rad/s
};

/// The Gauss–Newton state. p's last three entries are the bias change since the integration.
struct Estimate {
  RefineVector<double> p = RefineVector<double>::Zero();
  std::vector<double> psi;  // heading of each attitude chain; the reference chain's is p's
  double sigma2 = 1;
  std::vector<char> rejected;
  int iterations = 0;
};

void add_priors(const Problem& pb, const Estimate& est, NormalEquations<double, kRefSize>& ne) {
  const CalibrateOptions& opt = pb.opt;
  for (int i = 0; i < 3; ++i)
    ne.add_prior(kRefGyroBias + i, est.p(kRefGyroBias + i), opt.estimate_gyro_bias ? pb.bias_sigma(i) : 1e-9);
  if (opt.heading0_deg)
    ne.add_prior(kRefHeading0, wrap_pi(est.p(kRefHeading0) - deg2rad(*opt.heading0_deg)), deg2rad(opt.heading0_sigma_deg));
  if (opt.inclination_deg) {
    const double t = est.p(kRefTanIncl);
    ne.add_prior(kRefTanIncl, t - std::tan(deg2rad(*opt.inclination_deg)), deg2rad(opt.inclination_sigma_deg) * (1 + t * t));
  }
}

/// A Gauss–Newton step whose predicted decrease is below this (χ²) ends the iterations: it is
/// under 0.1 σ (iterate). The coarse phases only bring the start near, so they stop at 1 σ.
constexpr double kStopDecrease = 1e-2, kCoarseStopDecrease = 1.0;

/// Gauss–Newton from `est` until the cost stops falling; `pass` keeps the last linearisation.
/// `first_gate` > 0: the first pass re-gates the samples with the current σ² (accumulate).
void iterate(const Problem& pb, const Samples& samples, bool gated, Estimate& est, Pass& pass,
             double first_gate, double stop_decrease) {
  double prev_cost = INFINITY;
  RefineVector<double> p_prev = est.p, step = RefineVector<double>::Zero();
  std::vector<double> psi_prev = est.psi, psi_step(est.psi.size(), 0.0);
  for (int it = 0; it < pb.opt.max_iterations; ++it, ++est.iterations) {
    accumulate(pass, samples, est.p, est.psi, pb.m0, est.sigma2, gated ? &est.rejected : nullptr, it == 0 ? first_gate : 0);
    add_priors(pb, est, pass.ne);
    if (pass.ne.cost > prev_cost * (1 + 1e-12) && it > 0) {  // overshoot: halve the last step
      step *= 0.5;
      est.p = p_prev + step;
      for (size_t c = 0; c < est.psi.size(); ++c) est.psi[c] = psi_prev[c] + (psi_step[c] *= 0.5);
      if (step.cwiseAbs().maxCoeff() < 1e-15) break;
      continue;
    }
    const bool converged = it > 0 && prev_cost - pass.ne.cost < 1e-10 * pass.ne.cost;
    prev_cost = pass.ne.cost;
    if (converged) break;
    if (!solve_normal_step<double, kRefSize>(pass.ne, 0.0, step))
      throw DegenerateData(pb.log.path + ": " + describe_unobservable(pass.ne.information()) + ": " +
                           "turn one full turn level, tilt about 30° and turn once more");
    // The eliminated headings' step, and their share of the predicted decrease.
    double decrease_psi = 0;
    for (size_t c = 0; c < est.psi.size(); ++c) {
      const double H = pass.elim_H[c];
      psi_step[c] = H > 0 ? -(pass.elim_g[c] + pass.elim_h[c].dot(step)) / H : 0.0;
      decrease_psi += H > 0 ? pass.elim_g[c] * pass.elim_g[c] / H : 0.0;
    }
    p_prev = est.p;
    psi_prev = est.psi;
    est.p += step;
    for (size_t c = 0; c < est.psi.size(); ++c) est.psi[c] += psi_step[c];
    // The step's predicted cost decrease −δ·Jᵀr (χ² units) is its squared length in σ: below
    // 1e-2 it is under 0.1 σ, and since each step here shrinks the next ~1000× (measured on the
    // 1 M-sample benchmark: 310, then 6e-4, then 1e-8) one more pass would move p by ~1e-4 σ.
    if (-step.dot(pass.ne.Jtr) + decrease_psi < stop_decrease) break;
  }
}

/// Gates on the converged residuals with a robust σ; returns the share of the total weight
/// whose samples changed side (a flip of a sample weighted 1/100 barely moves the solution).
double update_gate(const Problem& pb, const Samples& samples, const Pass& pass, Estimate& est) {
  est.sigma2 = robust_axis_variance(pass.r2);
  est.rejected.resize(pass.r2.size(), 0);
  double changed = 0, total = 0;
  for (size_t i = 0; i < pass.r2.size(); ++i) {
    const char rej = pass.r2[i] / est.sigma2 > pb.opt.gate_chi2;
    changed += rej != est.rejected[i] ? samples.weight[i] : 0.0f;
    total += samples.weight[i];
    est.rejected[i] = rej;
  }
  return total > 0 ? changed / total : 0;
}

/// Ungated iterations (stage 0), then gated ones until the accepted set stops changing.
void solve_stages(const Problem& pb, const Samples& samples, int first_stage, int max_stages, Estimate& est,
                  Pass& pass, double first_gate = 0, double stop_decrease = kStopDecrease) {
  const int stages = pb.opt.gate_chi2 > 0 ? max_stages : 1;
  for (int stage = first_stage; stage < stages; ++stage) {
    iterate(pb, samples, stage > 0, est, pass, stage == first_stage ? first_gate : 0, stop_decrease);
    if (stage + 1 == stages) break;
    // A few samples at the gate's edge flip side each time: 1 in 10⁴ of the weight is "no change".
    if (update_gate(pb, samples, pass, est) <= 1e-4 && stage > 0) break;
  }
}

}  // namespace

CalibrationResult run_refined(const Log& log, const Alignment& al, const std::vector<Observation>& obs,
                              const CalibrateOptions& opt, const GlobalInitResult<double>& gi,
                              std::vector<std::string>& warnings) {
  // A long log: solve on every stride-th sample first, then finish on all samples.
  const size_t stride = obs.size() > 2 * kCoarseSamples ? obs.size() / kCoarseSamples : 1;
  std::vector<Observation> coarse = stride > 1 ? every_kth(obs, stride) : std::vector<Observation>();
  const std::vector<Observation>& start = stride > 1 ? coarse : obs;

  FilterSetup f = filter_setup(start, CalibrateOptions{}, gi);  // the closed form, not the guesses, starts it
  if (opt.horizontal_field) f.m0 = *opt.horizontal_field;
  const Eigen::Matrix<double, 3, 4> S_gi = f.m0 * gi.S;
  Estimate est;
  est.p.head<12>() = s_to_state<double>(S_gi);
  est.p(kRefHeading0) = gi.heading0;
  est.p(kRefTanIncl) = gi.tan_incl;
  if (std::abs(gi.tan_incl) > 0.1) {  // eq. (17) divides by tan θ: near the magnetic equator skip the EKF
    const Ekf14State<double> ekf = run_ekf14_pass(start, f, S_gi, gi.heading0, std::atan(gi.tan_incl));
    const double rms_ekf = model_residual_rms(start, ekf14_calibration(ekf), ekf.x(kHeading0),
                                              std::atan(ekf.x(kTanIncl)), f.m0);
    const double rms_gi = model_residual_rms(start, S_gi, gi.heading0, std::atan(gi.tan_incl), f.m0);
    if (std::isfinite(rms_ekf) && rms_ekf < rms_gi) est.p.head<14>() = ekf.x;
  }
  // Chains start in the reference chain's frame (calibrate.cpp aligns them), so at its heading.
  const int chains = chain_count(obs), ref = main_chain(obs);
  est.psi.assign(chains, est.p(kRefHeading0));
  const Eigen::Vector3d bias_sigma = al.bias_from_rest
                                         ? al.gyro_bias_sigma.cwiseMax(kBiasInstability).cwiseMin(kBiasPriorMaxSigma)
                                         : al.gyro_bias_sigma.cwiseMax(kFittedBiasMinSigma).cwiseMin(kFittedBiasMaxSigma);
  const Problem pb{log, opt, f.m0, bias_sigma};
  Pass pass;
  double downweighted_s = 0;
  {
    // A long log's first two stages (ungated, then one gate) only bring the start near and σ²
    // down: on the 1 M-sample benchmark they took 14 of the coarse phase's 23 passes, so they
    // run on every 4th coarse sample.
    const std::vector<Observation> coarser = stride > 1 ? every_kth(coarse, 4) : std::vector<Observation>();
    const std::vector<Observation>& first_obs = stride > 1 ? coarser : obs;
    const Samples first{first_obs, attitude_weights(first_obs, opt.weight_by_attitude, &downweighted_s), chains, ref};
    est.rejected.assign(first_obs.size(), 0);
    accumulate(pass, first, est.p, est.psi, f.m0, 1.0, nullptr);
    est.sigma2 = robust_axis_variance(pass.r2);
    solve_stages(pb, first, 0, stride > 1 ? 2 : 3, est, pass, 0, stride > 1 ? kCoarseStopDecrease : kStopDecrease);
    if (stride > 1) est.sigma2 = robust_axis_variance(pass.r2);  // of the gated stage, for the next gate
  }
  if (stride > 1) {
    // The coarse phase gates until the gate settles (its passes are cheap), so that the full
    // data start from a settled σ² and gate: on the 1 M-sample benchmark σ² fell 26× and then 8×
    // between stages, and each unsettled stage cost the full data two more passes.
    est.rejected.assign(coarse.size(), 0);
    {
      const Samples mid{coarse, attitude_weights(coarse, opt.weight_by_attitude, &downweighted_s), chains, ref};
      solve_stages(pb, mid, opt.gate_chi2 > 0 ? 1 : 0, 8, est, pass, opt.gate_chi2, kCoarseStopDecrease);
    }
    std::vector<Observation>().swap(coarse);
    est.rejected.assign(obs.size(), 0);
    // Gated from the first full pass on, with the coarse phase's σ².
    const Samples all{obs, attitude_weights(obs, opt.weight_by_attitude, &downweighted_s), chains, ref};
    solve_stages(pb, all, opt.gate_chi2 > 0 ? 1 : 0, 3, est, pass, opt.gate_chi2);
  }
  const std::vector<char>& rejected = est.rejected;
  const RefineVector<double>& p = est.p;
  const Eigen::Vector3d bias = al.gyro_bias + est.p.tail<3>();
  const int iterations = est.iterations;

  const long used = pass.used;
  const double sigma2_post = pass.sum_sq_used / std::max(1.0, 3.0 * used - kRefSize);
  // The information matrix was weighted with the pass's σ²; rescale it to the a-posteriori noise.
  RefineMatrix<double> info = pass.ne.information() * (pass.sigma2 / sigma2_post);
  const Eigen::LDLT<RefineMatrix<double>> ldlt(info);
  if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 0))
    throw DegenerateData(log.path + ": " + describe_unobservable(info));
  // Batch-means inflation of the covariance (correlation_inflation). A cluster-robust sandwich
  // over 25 time blocks was tried instead and predicted 3–4× too small an error on BROAD 01 and 32
  // (docs/accuracy.md §3).
  const RefineMatrix<double> cov =
      correlation_inflation(pass.r, rejected) * ldlt.solve(RefineMatrix<double>::Identity());

  CalibrationResult r;
  r.S = s_from_state<double>(p);
  r.has_field = true;
  r.heading0 = wrap_pi(p(kRefHeading0));
  r.inclination = std::atan(p(kRefTanIncl));
  r.horizontal_field = f.m0;
  r.heading0_sigma = std::sqrt(cov(kRefHeading0, kRefHeading0));
  r.inclination_sigma = std::sqrt(cov(kRefTanIncl, kRefTanIncl)) / (1 + p(kRefTanIncl) * p(kRefTanIncl));
  r.S_covariance = cov.topLeftCorner<12, 12>();
  Eigen::Matrix<double, 3, 4> sig;
  for (int i = 0; i < 12; ++i) sig(i / 4, i % 4) = std::sqrt(cov(i, i));
  r.S_sigma = sig;
  if (opt.estimate_gyro_bias) {
    r.gyro_bias = bias;
    r.gyro_bias_sigma = cov.bottomRightCorner<3, 3>().diagonal().cwiseSqrt();
  }
  r.residual_rms = std::sqrt(pass.sum_sq_used / std::max(1.0, 3.0 * used));

  // From the gate's last decision, which the ranges and the count at rest below also read (the
  // last pass may have been weighted with the one before: they differ by < 1e-4 of the weight).
  r.samples_rejected = static_cast<long>(std::count(rejected.begin(), rejected.end(), char(1)));
  r.samples_used = static_cast<long>(obs.size()) - r.samples_rejected;
  r.rejected_ranges = ranges_of(obs, rejected);
  r.iterations = iterations;
  r.downweighted_s = downweighted_s;
  std::tie(r.weakest_parameters, r.information_condition) = weakest_direction(info);
  // A 0.999 gate refuses ~0.1 % of clean samples: warn only when clearly more were refused.
  if (r.samples_rejected > 0.005 * static_cast<double>(obs.size())) {
    long at_rest = 0;  // in the static start: the field where the device rested, not a disturbance
    for (size_t i = 0; i < obs.size(); ++i) at_rest += rejected[i] && obs[i].t <= al.t_static_end;
    char msg[320];
    if (at_rest > r.samples_rejected / 2)
      std::snprintf(msg, sizeof msg,
                    "%ld of %zu samples rejected by the χ² gate in %zu time range(s), %ld of them in the static start: "
                    "the field where the device rested differs from the one it turned in (a table, a stand?); "
                    "the weighting by attitude change leaves that rest little weight anyway",
                    r.samples_rejected, obs.size(), r.rejected_ranges.size(), at_rest);
    else
      std::snprintf(msg, sizeof msg, "%ld of %zu samples rejected by the χ² gate (disturbed field) in %zu time range(s)",
                    r.samples_rejected, obs.size(), r.rejected_ranges.size());
    warnings.push_back(msg);
  }
  return r;
}

}  // namespace ironcal::app::detail
