// The default method (docs/derivation.md): the closed-form global start, one pass of the paper's
// EKF from it, then the core's Gauss–Newton (ironcal/refine_solver.hpp) over all samples, with
// a coarse phase for long logs, and the result's covariances and diagnostics.
#include "ironcal/refine_solver.hpp"
#include "pipeline/calibrate_internal.hpp"
#include "pipeline/calibration_prior.hpp"
#include "pipeline/chains.hpp"
#include "pipeline/motion.hpp"
#include "util/errors.hpp"
#include "util/memory.hpp"
#include "util/parallel.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <tuple>
#include <utility>

namespace ironcal::app::detail {
namespace {

// The EKF's state starts the refinement as its first 14 parameters (run_refined).
static_assert(int(kRefHeading0) == int(kHeading0) && int(kRefTanIncl) == int(kTanIncl) &&
                  int(kRefGyroBias) == int(kEkf14Size),
              "the refinement's parameters begin with the 14-state EKF's state, in its order");

// The gyro-bias prior: what the static period knows, the std of its mean, but no tighter than the
// in-run bias instability of a consumer MEMS gyro (~20°/h) nor looser than kBiasPriorMaxSigma.
constexpr double kBiasInstability = 1e-4;  // rad/s
constexpr double kBiasPriorMaxSigma = 0.005;  // rad/s
// Without a rest the bias comes from the gyro–gravity fit, whose own σ ignores the linear
// accelerations and timing jitter of hand-held motion; up to a cheap MEMS gyro's ~3°/s.
constexpr double kFittedBiasMinSigma = 0.002, kFittedBiasMaxSigma = 0.05;  // rad/s
// A bias change beyond this many σ of its prior is more than the rest allows: reported.
constexpr double kBiasShiftWarnSigmas = 3;
// The magnetometer's time offset: free within a few samples of a 100 Hz stream (its σ only keeps
// a motion without turns well-posed).
constexpr double kTimeOffsetPriorSigma = 0.05;  // s
// A common gyro scale error: a consumer MEMS gyro's sensitivity tolerance is a few percent.
constexpr double kGyroScalePriorSigma = 0.02;
// ψ0 held at another compass's estimate (CalibrateOptions::shared_heading0): far below any
// estimate's σ, so the fit keeps it; that estimate's own σ is added to the covariance after.
constexpr double kSharedHeadingHold = 1e-4;  // rad

// A long log's coarse phases run on about this many samples (every k-th) and only bring the
// start near, so they stop at a decrease of 1 χ² (docs/performance.md).
constexpr size_t kCoarseSamples = 50000;
constexpr double kCoarseStopDecrease = 1.0;

/// obs[0], obs[k], obs[2k], ...: the samples of a coarse phase.
std::vector<Observation> every_kth(const std::vector<Observation>& obs, size_t k) {
  std::vector<Observation> out;
  out.reserve(obs.size() / k + 1);
  for (size_t i = 0; i < obs.size(); i += k) out.push_back(obs[i]);
  return out;
}

template <class T> Span<T> span_of(std::vector<T>& v) { return {v.data(), v.size()}; }
template <class T> Span<const T> span_of(const std::vector<T>& v) { return {v.data(), v.size()}; }

/// The buffers the core solver works in for one set of samples (RefineWorkspace).
struct SampleSet {
  const std::vector<Observation>& obs;
  std::vector<Eigen::Vector3d> r;
  std::vector<double> r2, scratch;
  std::vector<char> rejected;
  std::vector<float> weight;
  RefineWorkspace<double> ws;
  double downweighted_s = 0;

  SampleSet(const std::vector<Observation>& o, std::vector<RefineChain<double>>& chains, int ref,
            const RefineParams<double>& par, bool by_attitude)
      : obs(o), rejected(o.size(), 0), weight(o.size()) {
    reserve_huge(r, o.size(), true);
    reserve_huge(r2, o.size(), true);
    r.resize(o.size());
    r2.resize(o.size());
    scratch.resize(o.size());
    downweighted_s = refine_attitude_weights(span_of(obs), span_of(weight), par, by_attitude);
    ws = {span_of(r), span_of(r2), span_of(scratch), span_of(rejected), span_of(std::as_const(weight)), span_of(chains), ref};
  }
  SampleSet(const SampleSet&) = delete;
};

/// The two parts of a long pass on two threads (util/parallel.hpp).
struct ThreadedParts {
  template <class First, class Second> void operator()(First& first, Second& second) const {
    run_in_parallel(first, second);
  }
};

const char* parameter_group(int i) {
  if (i < 12) return i % 4 == 0 ? "hard-iron offsets" : (i >= 8 ? "the vertical axis (S row 3)" : "soft-iron gains");
  if (i == kRefHeading0) return "the initial heading";
  if (i == kRefTanIncl) return "the inclination";
  if (i == kRefTimeOffset) return "the magnetometer time offset";
  if (i == kRefGyroScale) return "the gyro scale";
  if (i > kRefGyroScale) return "the gyro's axes";
  return "the gyro bias";
}

/// The parameter group the information matrix's weakest direction loads most, and its condition.
std::pair<const char*, double> weakest_direction(const RefineMatrix<double>& info) {
  const WeakestDirection<double> w = refine_weakest_direction(info);
  return {parameter_group(w.parameter), w.condition};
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

/// One phase of the solve: the samples it runs on, its stages (refine_solve_stages) and its stop.
struct SolvePhase {
  size_t stride;       ///< every stride-th sample
  int first_stage, max_stages;
  bool gated_from_start;  ///< the first pass already gated, with the σ² of the phase before
  double stop_decrease;
  bool noise_after;  ///< re-estimates σ² from the phase's last pass for the next phase
};

/// The order of work: which samples start the EKF, then the phases; the last runs on all samples.
struct SolveSchedule {
  size_t start_stride = 1;
  std::vector<SolvePhase> phases;
};

/// The plain schedule: the EKF and the stages on every sample. A long log instead solves on a
/// subsample first, whose first two stages (ungated, then one gate) run on every 4th of it, and
/// ends gated from the first full pass, so that the full data take 2–3 passes (docs/performance.md).
SolveSchedule solve_schedule(size_t samples, const RefinedOptions& opt, const RefineParams<double>& par) {
  const int gated = opt.gate_chi2 > 0 ? 1 : 0;
  if (samples <= opt.coarse_phase_above) return {1, {{1, 0, 3, false, par.stop_decrease, false}}};
  const size_t k = samples / kCoarseSamples;
  return {k,
          {{4 * k, 0, 2, false, kCoarseStopDecrease, true},
           {k, gated, 8, true, kCoarseStopDecrease, false},
           {1, gated, 3, true, par.stop_decrease, false}}};
}

/// What every stage of a solve shares.
struct Problem {
  const Log& log;
  double m0;
  RefinePriors<double> priors;
  RefineParams<double> params;
};

/// refine_solve_stages on a sample set; an unobservable step becomes DegenerateData.
void solve_stages(const Problem& pb, const SampleSet& set, int first_stage, int max_stages, RefineEstimate<double>& est,
                  RefinePass<double>& pass, double first_gate, double stop_decrease) {
  const RefineStatus s = refine_solve_stages(set.ws, span_of(set.obs), pb.m0, pb.priors, pb.params, first_stage, max_stages,
                                             est, pass, first_gate, stop_decrease, ThreadedParts{});
  if (s == RefineStatus::Unobservable)
    throw DegenerateData(pb.log.path + ": " + describe_unobservable(pass.ne.information()) + ": " +
                         "turn one full turn level, tilt about 30° and turn once more");
}

/// The solve continued on the same samples with other priors (no re-gating).
void solve_again(const Problem& pb, const SampleSet& set, const RefinePriors<double>& pr, RefineEstimate<double>& est,
                 RefinePass<double>& pass) {
  const RefineStatus s = refine_iterate(set.ws, span_of(set.obs), pb.m0, pr, pb.params, true, est, pass, 0.0,
                                        pb.params.stop_decrease, ThreadedParts{});
  if (s == RefineStatus::Unobservable) throw DegenerateData(pb.log.path + ": " + describe_unobservable(pass.ne.information()));
}

/// The options' priors in radians: δb from the alignment (σ clamped above), ψ0 and θ where guessed.
RefinePriors<double> refine_priors(const CalibrateOptions& opt, const Eigen::Vector3d& bias_sigma) {
  RefinePriors<double> pr;
  if (opt.refined.estimate_gyro_bias) pr.bias_sigma = bias_sigma;
  if (opt.refined.estimate_time_offset) pr.time_offset_sigma = kTimeOffsetPriorSigma;
  if (opt.refined.estimate_gyro_scale || opt.refined.estimate_gyro_shape) pr.gyro_scale_sigma = kGyroScalePriorSigma;
  if (opt.refined.estimate_gyro_shape) {
    pr.gyro_shape_sigma = kGyroScalePriorSigma;
    pr.gyro_axis_scale_sigma = opt.refined.gyro_axis_scale_sigma;
    pr.gyro_axis_skew_sigma = opt.refined.gyro_axis_skew_sigma;
  }
  if (opt.heading0) {
    pr.has_heading0 = true;
    pr.heading0 = *opt.heading0;
    pr.heading0_sigma = opt.heading0_sigma;
  } else if (opt.shared_heading0) {
    pr.has_heading0 = true;
    pr.heading0 = opt.shared_heading0->heading0;
    pr.heading0_sigma = kSharedHeadingHold;
  }
  if (opt.inclination) {
    pr.has_inclination = true;
    pr.inclination = *opt.inclination;
    pr.inclination_sigma = opt.inclination_sigma;
  }
  return pr;
}

RefineParams<double> refine_params(const CalibrateOptions& opt) {
  RefineParams<double> par;
  par.gate_chi2 = opt.refined.gate_chi2;
  par.max_iterations = opt.refined.max_iterations;
  par.gyro_scale = opt.refined.estimate_gyro_scale || opt.refined.estimate_gyro_shape;
  par.gyro_shape = opt.refined.estimate_gyro_shape;
  return par;
}

/// Starts S at the prior, with the heading and inclination that put its mean corrected field on
/// the model's (eq. 14): the closed form's start may lie in a valley the motion leaves flat (a
/// rotation of S about the vertical against ψ0 in level flight) far from the prior. The prior is
/// brought to the solve's scale (horizontal field m0) first, with its σ: the prior is free along
/// its scale, but its σ are absolute, so at another m0 they would weigh more or less.
void start_from_prior(const std::vector<Observation>& obs, double m0, RefinePriors<double>& pr, RefineEstimate<double>& est) {
  const GlobalInitResult<double> start = prior_start(obs, s_from_state<double>(pr.s));
  if (!start.ok) return;
  const double k = m0 * start.S.norm() / s_from_state<double>(pr.s).norm();
  pr.s *= k;
  pr.s_sigma *= k;
  est.p.head<12>() = pr.s;
  est.p(kRefHeading0) = start.heading0;
  est.p(kRefTanIncl) = start.tan_incl;
}

/// Which coefficients the flight changed: moved by more than the prior's σ (at the fitted
/// scale), or determined to under half the prior's σ; the rest it kept at the prior.
PriorUse prior_use(const CalibrationPrior& prior, const RefinePriors<double>& pr, const RefineVector<double>& p,
                   const RefineMatrix<double>& cov, std::vector<std::string>& notes) {
  constexpr double kDetermined = 0.5;
  PriorUse u;
  u.source = prior.source;
  const Eigen::Matrix<double, 12, 1> x = p.head<12>();
  const double k = refine_s_prior_scale(pr, x);
  for (int i = 0; i < 12; ++i) {
    const bool moved = std::abs(x(i) - k * pr.s(i)) > pr.s_sigma(i);
    const bool determined = std::sqrt(cov(i, i)) < kDetermined * pr.s_sigma(i);
    (moved || determined ? u.changed : u.kept).push_back(s_coefficient_name(i));
    if (moved) u.contradicted.push_back(s_coefficient_name(i));
  }
  std::string note = "prior: the log's calibration (" + prior.source + "); the flight changed " +
                     std::to_string(u.changed.size()) + " of S's 12 coefficients";
  for (size_t i = 0; i < u.changed.size(); ++i) note += (i ? ", " : ": ") + u.changed[i];
  if (!u.kept.empty()) note += "; kept at the prior: " + std::to_string(u.kept.size());
  notes.push_back(note + " (--no-prior: start from nothing)");
  return u;
}

/// RefinePriors::s_regressor_noise_information: per sample of body up u (A·u = e_z), the noise n
/// in φ enters r along a direction (δS, δψ) as A·(δS₃ₓ₃ − δψ·[u]×·K)·n (K = S₃ₓ₃), so it adds
/// σn²·w/σ²·|δS₃ₓ₃ − δψ·[u]×·K|² to the curvature. Summed per chain (means of u and u·uᵀ); the
/// reference chain's heading is ψ0, the others' are eliminated as the solve eliminates them.
Eigen::Matrix<double, 13, 13> regressor_noise_information(const SampleSet& set, const Eigen::Matrix3d& K, double per_weight) {
  const int chains = static_cast<int>(set.ws.chains.size());
  std::vector<double> w(chains, 0.0);
  std::vector<Eigen::Vector3d> u(chains, Eigen::Vector3d::Zero());
  std::vector<Eigen::Matrix3d> uu(chains, Eigen::Matrix3d::Zero());
  for (size_t i = 0; i < set.obs.size(); ++i) {
    const int c = set.obs[i].chain;
    if (set.rejected[i] || c < 0 || c >= chains) continue;
    const Eigen::Vector3d up = set.obs[i].q_b2t.conjugate() * Eigen::Vector3d::UnitZ();
    w[c] += set.weight[i];
    u[c] += set.weight[i] * up;
    uu[c] += set.weight[i] * up * up.transpose();
  }
  Eigen::Matrix<double, 13, 13> F = Eigen::Matrix<double, 13, 13>::Zero();
  for (int c = 0; c < chains; ++c) {
    if (!(w[c] > 0)) continue;
    const double a = per_weight * w[c];
    Eigen::Matrix<double, 13, 1> h = Eigen::Matrix<double, 13, 1>::Zero();  // the coupling to this chain's heading
    const Eigen::Matrix3d UK = skew(u[c]) * K * per_weight;
    for (int row = 0; row < 3; ++row)
      for (int col = 0; col < 3; ++col) {
        F(4 * row + 1 + col, 4 * row + 1 + col) += a;
        h(4 * row + 1 + col) = -UK(row, col);
      }
    const double hh = per_weight * (w[c] * K.squaredNorm() - (K.transpose() * uu[c] * K).trace());
    if (c == set.ws.ref) {
      F.col(12) += h;
      F.row(12) += h.transpose();
      F(12, 12) += hh;
    } else if (hh > 0) {
      F -= h * h.transpose() / hh;
    }
  }
  return F;
}

/// The weight of the samples the last pass used (their information counts them so).
double used_weight(const SampleSet& set) {
  double w = 0;
  for (size_t i = 0; i < set.obs.size(); ++i) w += set.rejected[i] ? 0.0 : set.weight[i];
  return w;
}

/// RefinedOptions::weigh_by_misfit: the residual beyond the noise at rest, σs² = σ²_post − σn²,
/// is taken as a systematic error (the field along the path) that does not average down. In the
/// worst case a residual of RMS σs over samples of total weight W moves aᵀp by up to
/// σs·√(W·aᵀH⁻¹a) (Cauchy–Schwarz; H the data's information per unit σ²), where the covariance
/// counts σ²_post·κ·aᵀH⁻¹a: the data's information is divided by this (at least 1).
double misfit_deflation(double sigma2_post, double noise_at_rest, double inflation, double weight) {
  const double noise2 = std::isfinite(noise_at_rest) ? noise_at_rest * noise_at_rest : 0.0;
  const double systematic2 = std::max(0.0, sigma2_post - noise2);
  const double f = (std::min(noise2, sigma2_post) * inflation + systematic2 * weight) / (sigma2_post * inflation);
  return std::isfinite(f) ? std::max(1.0, f) : 1.0;
}

/// RefinePriors::s_regressor_noise (and its matrix) from the magnetometer's noise at rest: the
/// noise's share, at most kNoiseShare of the readings' least spread (weighted, about their mean),
/// since a noise at rest above what the motion shows would make the sums indefinite.
void set_regressor_noise(const SampleSet& set, const RefineEstimate<double>& est, double noise_at_rest, RefinePriors<double>& pr) {
  if (!std::isfinite(noise_at_rest)) return;
  constexpr double kNoiseShare = 0.9;
  double weight = 0;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  Eigen::Matrix3d sum_sq = Eigen::Matrix3d::Zero();
  for (size_t i = 0; i < set.obs.size(); ++i) {
    if (set.rejected[i]) continue;
    const double w = set.weight[i];
    weight += w;
    sum += w * set.obs[i].m_raw;
    sum_sq += w * set.obs[i].m_raw * set.obs[i].m_raw.transpose();
  }
  if (!(weight > 0)) return;
  const Eigen::Matrix3d spread = sum_sq / weight - (sum / weight) * (sum / weight).transpose();
  const double least = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(spread, Eigen::EigenvaluesOnly).eigenvalues()(0);
  const double per_weight = std::min(noise_at_rest * noise_at_rest, kNoiseShare * std::max(0.0, least)) / est.sigma2;
  pr.s_regressor_noise = per_weight * weight;
  pr.s_regressor_noise_information = regressor_noise_information(set, s_from_state<double>(est.p).rightCols<3>(), per_weight);
}

/// The S prior against data whose residuals are correlated (refine_correlation_inflation) and
/// whose regressor is noisy: after the first solve, the prior is weighted against the data's
/// information as the covariance will count it (σ² a posteriori, the inflation), the noise's
/// false information on S's matrix is taken out (RefinePriors::s_regressor_noise, from the noise at
/// rest), and the solve continues on all samples. Otherwise the many correlated samples of a weak
/// motion outweigh the prior in the directions the motion does not determine and pull S along
/// the field's inhomogeneity and the noise. Returns the priors the solve used and, in
/// `counted`, the S prior as the covariance counts it (its σ, widened where the data overrode it).
/// One fit made the firmware's offsets, and one its matrix: where the data contradict one of a
/// group (offsets, diagonal, off-diagonal) beyond its σ, the rest of that group is not trusted
/// to its σ either, and widens as much.
Eigen::Matrix<double, 12, 1> group_widening(const Eigen::Matrix<double, 12, 1>& widen) {
  const auto group = [](int i) { return i % 4 == 0 ? 0 : i % 4 - 1 == i / 4 ? 1 : 2; };
  double most[3] = {1, 1, 1};
  for (int i = 0; i < 12; ++i) most[group(i)] = std::max(most[group(i)], widen(i));
  Eigen::Matrix<double, 12, 1> out;
  for (int i = 0; i < 12; ++i) out(i) = most[group(i)];
  return out;
}

/// The S prior's σ as the covariance counts them where the data are weighed by their misfit
/// (nothing independent of the log's field checks the prior) and the flight contradicts a
/// coefficient (its counted σ beyond the prior's): the prior is then wrong by about that much,
/// and so may be every coefficient the motion cannot tell from it (docs/derivation.md §6, step 6).
/// Moving coefficient i by δ moves the others' best estimate by cov(j, i)/cov(i, i)·δ (the
/// conditional mean of a Gaussian of covariance `cov`), so each j is counted as uncertain by at
/// least that share of i's contradiction: in level flight an offset against the cross terms that
/// act as offsets there (k_yz·m̄z), the vertical offset against k_zz.
Eigen::Matrix<double, 12, 1> traded_prior_sigma(const RefineMatrix<double>& cov, const Eigen::Matrix<double, 12, 1>& prior_sigma,
                                                const Eigen::Matrix<double, 12, 1>& counted) {
  Eigen::Matrix<double, 12, 1> out = counted;
  for (int i = 0; i < 12; ++i) {
    if (!(counted(i) > prior_sigma(i)) || !(cov(i, i) > 0)) continue;
    for (int j = 0; j < 12; ++j)
      if (j != i) out(j) = std::max(out(j), std::abs(cov(j, i) / cov(i, i)) * counted(i));
  }
  return out;
}

struct WeighedPrior {
  RefinePriors<double> solved, counted;
};
WeighedPrior reweigh_s_prior(const Problem& pb, const SampleSet& set, RefineEstimate<double>& est, RefinePass<double>& pass,
                             double noise_at_rest, bool by_misfit) {
  RefinePriors<double> pr = pb.priors;
  WeighedPrior out{pr, pr};
  const double sigma2_post = pass.sum_sq_used / std::max(1.0, 3.0 * pass.used - kRefCounted);
  const double inflation = refine_correlation_inflation(span_of(set.r), span_of(set.rejected));
  const double deflation = by_misfit ? misfit_deflation(sigma2_post, noise_at_rest, inflation, used_weight(set)) : 1.0;
  // The data's information as counted / as solved.
  const double data_share = pass.sigma2 / sigma2_post / inflation / deflation;
  if (!(data_share > 0) || !std::isfinite(data_share)) return out;
  pr.s_sigma *= std::sqrt(data_share);
  // The inclination prior (the World Magnetic Model's, or a guess) is information of the same
  // kind: weighed alike, or the S prior outweighs it by the inflation and a wrong prior offset
  // on the vertical pulls the inclination instead (level flight trades the two one for one).
  pr.inclination_sigma *= std::sqrt(data_share);
  set_regressor_noise(set, est, noise_at_rest, pr);
  // A wrong prior: where the data pull a coefficient beyond kPriorConsistent of the prior's σ,
  // that σ widens to 1/kPriorConsistent of the pull (a Huber prior, reweighted until it
  // settles), so that what the data
  // determine overrides the prior; what they do not determine stays at it.
  constexpr double kPriorConsistent = 2;
  constexpr int kPriorRounds = 6;
  const Eigen::Matrix<double, 12, 1> sigma = pr.s_sigma;  // as solved
  const auto huber = [&](const Eigen::Matrix<double, 12, 1>& base, Eigen::Matrix<double, 12, 1> widen) {
    for (int round = 0; round < kPriorRounds; ++round) {
      pr.s_sigma = base.cwiseProduct(widen);
      const RefineStatus s = refine_iterate(set.ws, span_of(set.obs), pb.m0, pr, pb.params, true, est, pass, 0.0,
                                            pb.params.stop_decrease, ThreadedParts{});
      if (s == RefineStatus::Unobservable) throw DegenerateData(pb.log.path + ": " + describe_unobservable(pass.ne.information()) +
                                                                " with the log's calibration as the prior (--no-prior: without it)");
      const Eigen::Matrix<double, 12, 1> x = est.p.head<12>();
      const Eigen::Matrix<double, 12, 1> pull = x - refine_s_prior_scale(pb.priors, x) * pb.priors.s;
      const Eigen::Matrix<double, 12, 1> next = (pull.cwiseQuotient(pb.priors.s_sigma).cwiseAbs() / kPriorConsistent).cwiseMax(1.0);
      if (((next - widen).array().abs() <= 0.05 * widen.array()).all()) break;
      widen = next.cwiseMax(widen);
    }
    return widen;
  };
  // Weighed by their misfit, the data pull a wrong prior too little to widen it: which
  // coefficients they contradict is found with the data counted in full (and widens its group,
  // group_widening), and the solve then goes on from those σ with the data weighed.
  Eigen::Matrix<double, 12, 1> widen = Eigen::Matrix<double, 12, 1>::Ones();
  if (deflation > 1) widen = group_widening(huber(sigma * std::sqrt(deflation), widen));
  const Eigen::Matrix<double, 12, 1> widened = huber(sigma, widen);
  out.solved = pr;
  // As the covariance counts it, a coefficient the data moved is uncertain by as much as they
  // moved it: where the motion cannot tell it from another (an offset from a cross term in
  // level flight), the truth may lie as far again, the pull shared between the two.
  const Eigen::Matrix<double, 12, 1> pull = est.p.head<12>() - refine_s_prior_scale(pb.priors, Eigen::Matrix<double, 12, 1>(est.p.head<12>())) * pb.priors.s;
  out.counted.s_sigma = pb.priors.s_sigma.cwiseMax(pull.cwiseAbs());
  // The full data's widening stands for what they contradict, however little the weighed data
  // then moved it: by the full pull (the prior is wrong by that much), across its group.
  if (deflation > 1)
    for (int i = 0; i < 12; ++i)
      if (widened(i) > 1) out.counted.s_sigma(i) = std::max(out.counted.s_sigma(i), pb.priors.s_sigma(i) * widened(i) * kPriorConsistent);
  return out;
}

/// The gyro's priors (the rest's bias, E's datasheet σ) against data whose residuals are
/// correlated: weighed as the covariance counts the data (N/κ samples, σ² a posteriori), as
/// reweigh_s_prior weighs the S prior, and the solve continues on all samples. Otherwise the
/// many correlated samples move the bias by tens of its σ to take up what the model lacks.
/// Returns the share N/κ / N of the data's information (1: not weighed).
double reweigh_gyro_priors(const Problem& pb, const SampleSet& set, const RefinedOptions& ro, RefineEstimate<double>& est,
                           RefinePass<double>& pass, RefinePriors<double>& pr) {
  const double sigma2_post = pass.sum_sq_used / std::max(1.0, 3.0 * pass.used - kRefCounted);
  const double inflation = refine_correlation_inflation(span_of(set.r), span_of(set.rejected));
  const double data_share = pass.sigma2 / sigma2_post / inflation;
  if (!(data_share > 0) || !std::isfinite(data_share) || data_share >= 1) return 1;
  const double k = std::sqrt(data_share);
  const Eigen::Vector3d bias_sigma = pr.bias_sigma;
  const bool axes = ro.gyro_axes_determined_only && ro.gyro_axes_prior_counted && pr.gyro_axis_scale_sigma > 0;
  const Eigen::Matrix<double, kRefGyroCorrection, kRefGyroCorrection> e_prior = axes ? refine_gyro_axes_prior_information(pr)
      : Eigen::Matrix<double, kRefGyroCorrection, kRefGyroCorrection>::Zero();
  if (ro.bias_prior_counted) pr.bias_sigma *= k;
  if (ro.gyro_axes_prior_counted) {
    pr.gyro_scale_sigma *= k;
    pr.gyro_shape_sigma *= k;
    pr.gyro_axis_scale_sigma *= k;
    pr.gyro_axis_skew_sigma *= k;
  }
  if (axes) {
    // E's information from the data (the last pass's, less E's prior, the bias's prior as now
    // weighed), the other parameters marginalised, against E's prior at its own σ, the data
    // at N/κ: in the prior's whitened coordinates each eigenvector the data know less well than
    // the prior is held at 0, since a prior the data do not check only moves the attitude
    // (docs/accuracy.md §2, "A datasheet prior"). The rest keep the prior as weighed.
    constexpr double kHeld = 1e12;  // the held combinations' information, in the prior's units
    RefineMatrix<double> H = pass.ne.information();
    H.block<kRefGyroCorrection, kRefGyroCorrection>(kRefGyroScale, kRefGyroScale) -= e_prior;
    for (int i = 0; i < 3; ++i) H(kRefGyroBias + i, kRefGyroBias + i) += 1 / pr.bias_sigma(i) / pr.bias_sigma(i) - 1 / bias_sigma(i) / bias_sigma(i);
    constexpr int n_other = kRefSize - kRefGyroCorrection;
    static_assert(kRefGyroScale + kRefGyroCorrection == kRefSize, "E's coefficients come last");
    const Eigen::LDLT<Eigen::Matrix<double, n_other, n_other>> other(H.topLeftCorner<n_other, n_other>());
    const Eigen::Matrix<double, n_other, kRefGyroCorrection> Hoe = H.topRightCorner<n_other, kRefGyroCorrection>();
    const Eigen::Matrix<double, kRefGyroCorrection, kRefGyroCorrection> He =
        H.bottomRightCorner<kRefGyroCorrection, kRefGyroCorrection>() - Hoe.transpose() * other.solve(Hoe);
    // In the coordinates that whiten E's own prior (x = Lᵀe, prior information I), the data at
    // N/κ know x along the eigenvector uᵢ as λᵢ.
    const Eigen::LLT<Eigen::Matrix<double, kRefGyroCorrection, kRefGyroCorrection>> llt(e_prior);
    const Eigen::Matrix<double, kRefGyroCorrection, kRefGyroCorrection> L = llt.matrixL(), Li = L.inverse();
    const Eigen::Matrix<double, kRefGyroCorrection, kRefGyroCorrection> M = Li * He * Li.transpose() * data_share;
    const SymmetricEigen<double, kRefGyroCorrection> eig = symmetric_eigen<double, kRefGyroCorrection>(
        Eigen::Matrix<double, kRefGyroCorrection, kRefGyroCorrection>((M + M.transpose()) / 2));
    if (other.info() == Eigen::Success && eig.converged) {
      Eigen::Matrix<double, kRefGyroCorrection, kRefGyroCorrection> info = refine_gyro_axes_prior_information(pr);
      for (int i = 0; i < kRefGyroCorrection; ++i) {
        if (eig.values(i) >= 1) continue;
        const Eigen::Matrix<double, kRefGyroCorrection, 1> v = L * eig.vectors.col(i);
        info += kHeld / data_share * v * v.transpose();
      }
      pr.gyro_correction_information = info;
    }
  }
  solve_again(pb, set, pr, est, pass);
  return data_share;
}

}  // namespace

Eigen::Vector3d gyro_bias_prior_sigma(const Alignment& al) {
  return al.bias_from_rest ? al.gyro_bias_sigma.cwiseMax(kBiasInstability).cwiseMin(kBiasPriorMaxSigma)
                           : al.gyro_bias_sigma.cwiseMax(kFittedBiasMinSigma).cwiseMin(kFittedBiasMaxSigma);
}

CalibrationResult run_refined(const Log& log, const Alignment& al, const std::vector<Observation>& obs,
                              const CalibrateOptions& opt, const GlobalInitResult<double>& gi) {
  const RefineParams<double> params = refine_params(opt);
  const SolveSchedule schedule = solve_schedule(obs.size(), opt.refined, params);
  // The closed form, not the guesses, starts the EKF; it runs on the schedule's start samples.
  // The start's subsample also serves the phase of the same stride.
  std::vector<Observation> subsample =
      schedule.start_stride > 1 ? every_kth(obs, schedule.start_stride) : std::vector<Observation>();
  FilterSetup f;
  RefineEstimate<double> est;
  {
    const std::vector<Observation>& start = schedule.start_stride > 1 ? subsample : obs;
    f = filter_setup(start, CalibrateOptions{}, gi);
    if (opt.horizontal_field) f.m0 = *opt.horizontal_field;
    const Eigen::Matrix<double, 3, 4> S_gi = f.m0 * gi.S;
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
  }
  const std::optional<CalibrationPrior> prior = opt.refined.log_prior ? calibration_prior(log) : std::nullopt;
  RefinePriors<double> priors = refine_priors(opt, gyro_bias_prior_sigma(al));
  if (prior) {
    priors = with_calibration_prior(priors, *prior, obs);
    start_from_prior(obs, f.m0, priors, est);
  }
  // Chains start in the reference chain's frame (calibrate.cpp aligns them), so at its heading.
  const int chains = chain_count(obs), ref = main_chain(obs);
  std::vector<RefineChain<double>> chain_state(chains);
  for (RefineChain<double>& c : chain_state) c.psi = est.p(kRefHeading0);
  const Problem pb{log, f.m0, priors, params};
  RefinePass<double> pass;
  std::unique_ptr<SampleSet> all;  // the last phase's, on every sample: the result reads it
  for (size_t i = 0; i < schedule.phases.size(); ++i) {
    const SolvePhase& ph = schedule.phases[i];
    if (ph.stride == 1) std::vector<Observation>().swap(subsample);  // not needed any more
    const bool own = ph.stride > 1 && ph.stride != schedule.start_stride;
    const std::vector<Observation> sub = own ? every_kth(obs, ph.stride) : std::vector<Observation>();
    const std::vector<Observation>& samples = ph.stride == 1 ? obs : own ? sub : subsample;
    auto set = std::make_unique<SampleSet>(samples, chain_state, ref, pb.params, opt.refined.weight_by_attitude);
    if (i == 0) {  // σ² of the start's residuals weights the first stage
      refine_accumulate(pass, set->ws, span_of(set->obs), est, f.m0, 1.0, false, 0.0, pb.params, ThreadedParts{});
      est.sigma2 = refine_residual_variance(set->ws);
    }
    solve_stages(pb, *set, ph.first_stage, ph.max_stages, est, pass, ph.gated_from_start ? opt.refined.gate_chi2 : 0.0,
                 ph.stop_decrease);
    if (ph.noise_after) est.sigma2 = refine_residual_variance(set->ws);
    if (i + 1 == schedule.phases.size()) all = std::move(set);
  }
  const bool gyro_matrix_free = opt.refined.estimate_gyro_shape;
  const double noise_at_rest =
      prior || gyro_matrix_free ? magnetometer_noise_at_rest(log, al) : std::numeric_limits<double>::quiet_NaN();
  const WeighedPrior weighted =
      prior ? reweigh_s_prior(pb, *all, est, pass, noise_at_rest, opt.refined.weigh_by_misfit) : WeighedPrior{pb.priors, pb.priors};
  RefinePriors<double> gyro_solved = weighted.solved;
  // A free gyro matrix bends the tilt together with S's scale and the inclination, a direction
  // the attitude alone leaves flat, along which the regressor's noise would shrink S
  // (docs/accuracy.md §2): its false information is taken out as with the S prior.
  const bool noise_taken_out = gyro_matrix_free && !prior && std::isfinite(noise_at_rest);
  if (noise_taken_out) set_regressor_noise(*all, est, noise_at_rest, gyro_solved);
  const double gyro_share = opt.refined.bias_prior_counted || opt.refined.gyro_axes_prior_counted
                                ? reweigh_gyro_priors(pb, *all, opt.refined, est, pass, gyro_solved)
                                : 1.0;
  if (noise_taken_out && gyro_share >= 1) solve_again(pb, *all, gyro_solved, est, pass);
  // Residuals of consecutive samples are correlated (refine_correlation_inflation): N samples
  // know what N/κ independent ones would.
  const double kappa = refine_correlation_inflation(span_of(std::as_const(all->r)), span_of(std::as_const(all->rejected)));
  const std::vector<char>& rejected = all->rejected;
  const RefineVector<double>& p = est.p;
  const Eigen::Vector3d bias = al.gyro_bias + est.p.segment<3>(kRefGyroBias);
  const int iterations = est.iterations;

  const long used = pass.used;
  const double sigma2_post = pass.sum_sq_used / std::max(1.0, 3.0 * used - kRefCounted);
  // The information matrix was weighted with the pass's σ²; rescale the data's to the
  // a-posteriori noise and N/κ effective samples (the priors' are in their own σ). With the S
  // prior, the solve weighted it as reweigh_s_prior did: its share of the normal equations is
  // replaced by the prior's own information, in its σ widened where the data overrode it.
  RefinePriors<double> other_priors = pb.priors;
  other_priors.has_s = false;
  if (pb.priors.has_s) other_priors.has_inclination = false;  // weighed with the S prior (reweigh_s_prior)
  other_priors.gyro_correction_information = gyro_solved.gyro_correction_information * gyro_share;  // its own σ
  NormalEquations<double, kRefSize> other_prior_ne, other_solved_ne;
  refine_add_priors(other_priors, est, other_prior_ne);
  const RefineMatrix<double> other_prior_info = other_prior_ne.information();
  RefinePriors<double> other_solved = other_priors;  // as the solve weighed them (reweigh_gyro_priors)
  other_solved.bias_sigma = gyro_solved.bias_sigma;
  other_solved.gyro_scale_sigma = gyro_solved.gyro_scale_sigma;
  other_solved.gyro_shape_sigma = gyro_solved.gyro_shape_sigma;
  other_solved.gyro_axis_scale_sigma = gyro_solved.gyro_axis_scale_sigma;
  other_solved.gyro_axis_skew_sigma = gyro_solved.gyro_axis_skew_sigma;
  other_solved.gyro_correction_information = gyro_solved.gyro_correction_information;
  refine_add_priors(other_solved, est, other_solved_ne);
  RefineMatrix<double> prior_info = other_prior_info, s_prior_solved = RefineMatrix<double>::Zero();
  if (pb.priors.has_s) {
    prior_info.topLeftCorner<12, 12>() += refine_s_prior_information(weighted.counted);
    s_prior_solved.topLeftCorner<12, 12>() = refine_s_prior_information(weighted.solved);
    if (pb.priors.has_inclination) {  // in tan θ, as refine_add_priors adds it
      const double d = 1 + p(kRefTanIncl) * p(kRefTanIncl);
      prior_info(kRefTanIncl, kRefTanIncl) += 1 / std::pow(weighted.counted.inclination_sigma * d, 2);
      s_prior_solved(kRefTanIncl, kRefTanIncl) = 1 / std::pow(weighted.solved.inclination_sigma * d, 2);
    }
  }
  const double deflation = prior && opt.refined.weigh_by_misfit
                               ? misfit_deflation(sigma2_post, noise_at_rest, kappa, used_weight(*all))
                               : 1.0;
  RefineMatrix<double> info =
      (pass.ne.information() - other_solved_ne.information() - s_prior_solved) * (pass.sigma2 / sigma2_post) / kappa / deflation + prior_info;
  if (pb.priors.has_s && deflation > 1) {  // traded_prior_sigma
    const Eigen::LDLT<RefineMatrix<double>> first(info);
    if (first.info() == Eigen::Success && first.vectorD().minCoeff() > 0) {
      RefinePriors<double> traded = weighted.counted;
      traded.s_sigma = traded_prior_sigma(first.solve(RefineMatrix<double>::Identity()), pb.priors.s_sigma, weighted.counted.s_sigma);
      info.topLeftCorner<12, 12>() += refine_s_prior_information(traded) - refine_s_prior_information(weighted.counted);
    }
  }
  const Eigen::LDLT<RefineMatrix<double>> ldlt(info);
  if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 0))
    throw DegenerateData(log.path + ": " + describe_unobservable(info));
  // Batch-means inflation of the covariance (refine_correlation_inflation): consecutive residuals
  // are correlated; a cluster-robust sandwich predicts far too small an error on real logs
  // (docs/accuracy.md §3).
  RefineMatrix<double> cov = ldlt.solve(RefineMatrix<double>::Identity());
  if (opt.shared_heading0 && !opt.heading0) {
    // ψ0 held at the other compass's estimate: the solution moves with that estimate by
    // dp/dψ0 = H⁻¹·e_ψ0 / σ_hold² (the held prior's pull), so its σ enters as σ²·g·gᵀ.
    const Eigen::Matrix<double, kRefSize, 1> g = cov.col(kRefHeading0) / (kSharedHeadingHold * kSharedHeadingHold);
    cov += (opt.shared_heading0->sigma * opt.shared_heading0->sigma) * g * g.transpose();
  }
  const Eigen::Matrix<double, 14, 14> magnetometer_cov = cov.topLeftCorner<14, 14>();
  // The gyro's angle random walk moves the attitude the residuals are taken in, a correlation the
  // batch means see only up to their longest block: its density from the rest's noise, q = N·σ²
  // of the mean over the rest's duration (refine_attitude_noise).
  const double walk_density = al.bias_from_rest ? al.gyro_bias_sigma.squaredNorm() / 3 * (al.rest_to - al.rest_from) : 0;
  if (walk_density > 0) {
    const Eigen::LDLT<RefineMatrix<double>> solved(pass.ne.information());
    if (solved.info() == Eigen::Success) {
      const RefineMatrix<double> Hinv = solved.solve(RefineMatrix<double>::Identity());
      // A thinned log (calibrate.cpp's observation_stride) sums it on two threads; below the
      // thinning its sums keep their order.
      RefineParams<double> noise_params = pb.params;
      if (log.mag.size() > std::max<std::size_t>(opt.refined.thin_above, 1))
        noise_params.attitude_noise_parallel_samples = noise_params.parallel_samples;
      const RefineMatrix<double> B =
          refine_attitude_noise(all->ws, span_of(all->obs), est, pb.m0, pass.sigma2, noise_params, ThreadedParts{});
      cov += walk_density * Hinv * B * Hinv;
    }
  }

  CalibrationResult r;
  r.S = s_from_state<double>(p);
  r.has_field = true;
  r.heading0 = wrap_pi(p(kRefHeading0));
  r.inclination = std::atan(p(kRefTanIncl));
  r.horizontal_field = f.m0;
  r.heading0_sigma = std::sqrt(cov(kRefHeading0, kRefHeading0));
  r.inclination_sigma = std::sqrt(cov(kRefTanIncl, kRefTanIncl)) / (1 + p(kRefTanIncl) * p(kRefTanIncl));
  if (opt.shared_heading0 && !opt.heading0) {
    char note[300];
    std::snprintf(note, sizeof note,
                  "initial heading held at magnetometer instance %d's, %.2f° ± %.2f° (one attitude, one field): S's "
                  "rotation about the vertical follows that compass's, its σ counted",
                  opt.shared_heading0->instance, rad2deg(opt.shared_heading0->heading0), rad2deg(opt.shared_heading0->sigma));
    r.notes.push_back(note);
  }
  r.S_covariance = cov.topLeftCorner<12, 12>();
  r.magnetometer_covariance = magnetometer_cov;
  Eigen::Matrix<double, 3, 4> sig;
  for (int i = 0; i < 12; ++i) sig(i / 4, i % 4) = std::sqrt(cov(i, i));
  r.S_sigma = sig;
  if (opt.refined.estimate_gyro_bias) {
    r.gyro_bias = bias;
    r.gyro_bias_sigma = cov.block<3, 3>(kRefGyroBias, kRefGyroBias).diagonal().cwiseSqrt();
  }
  if (opt.refined.estimate_gyro_bias) {  // the rest measured the bias: say when the fit overrules it
    const Eigen::Vector3d z = p.segment<3>(kRefGyroBias).cwiseQuotient(pb.priors.bias_sigma);
    if (z.cwiseAbs().maxCoeff() > kBiasShiftWarnSigmas) {
      char msg[640];
      std::snprintf(msg, sizeof msg,
                    "the fit moved the gyro bias by [%.5f %.5f %.5f] rad/s, up to %.0f σ of what the %s allows: the "
                    "attitude bends to what the model lacks (field inhomogeneity along the path, timing, fast motion); "
                    "on a long log through all orientations --gyro-datasheet fits the gyro's scale and axes within a "
                    "datasheet's spread with the bias held near the rest's (on a short one its predicted error is too "
                    "small: docs/accuracy.md), --no-gyro-bias keeps the bias measured",
                    p(kRefGyroBias), p(kRefGyroBias + 1), p(kRefGyroBias + 2), z.cwiseAbs().maxCoeff(),
                    al.bias_from_rest ? "rest" : "gyro–gravity fit");
      r.warnings.push_back(msg);
    }
  }
  if (opt.refined.estimate_gyro_scale || opt.refined.estimate_gyro_shape)
    r.gyro_correction = p.segment<kRefGyroCorrection>(kRefGyroScale);
  if (opt.refined.estimate_gyro_shape) {  // E's entries are linear in e: Cov(E) = L·Cov(e)·Lᵀ
    Eigen::Matrix<double, 9, kRefGyroCorrection> L;
    for (int k = 0; k < kRefGyroCorrection; ++k)
      L.col(k) = gyro_rate_correction<double>(GyroCorrection<double>::Unit(k)).reshaped();
    const Eigen::Matrix<double, 9, 9> cE = L * cov.block<kRefGyroCorrection, kRefGyroCorrection>(kRefGyroScale, kRefGyroScale) * L.transpose();
    r.gyro_rate_correction = gyro_rate_correction<double>(*r.gyro_correction);
    r.gyro_rate_correction_sigma = cE.diagonal().cwiseSqrt().reshaped(3, 3);
  } else if (opt.refined.estimate_gyro_scale) {
    r.gyro_scale_correction = p(kRefGyroScale);
    r.gyro_scale_correction_sigma = std::sqrt(cov(kRefGyroScale, kRefGyroScale));
  }
  if (opt.refined.estimate_time_offset) {
    r.magnetometer_time_offset_s = p(kRefTimeOffset);
    r.magnetometer_time_offset_sigma_s = std::sqrt(cov(kRefTimeOffset, kRefTimeOffset));
  }
  r.residual_rms = std::sqrt(pass.sum_sq_used / std::max(1.0, 3.0 * used));
  if (prior) {
    r.prior = prior_use(*prior, pb.priors, p, cov, r.notes);
    if (opt.refined.weigh_by_misfit) {
      char note[240];
      std::snprintf(note, sizeof note, "the residual (%.3g) beyond the noise at rest (%.3g) counted as a systematic error "
                    "that does not average down: the data's information divided by %.0f", std::sqrt(sigma2_post), noise_at_rest, deflation);
      r.notes.push_back(note);
    }
    // The heading test stands on the vehicle's own level, not the paper's +z: for an FRD log that
    // is upside down, where what the flight left at the prior counts in full.
    const Eigen::Vector3d up = al.mean_specific_force.squaredNorm() > 0 ? al.mean_specific_force : al.q0.conjugate() * Eigen::Vector3d::UnitZ();
    r.prediction_up = up.normalized();
  }

  // From the gate's last decision, which the ranges and the count at rest below also read (the
  // last pass may have been weighted with the one before: they differ by < 1e-4 of the weight).
  r.samples_rejected = static_cast<long>(std::count(rejected.begin(), rejected.end(), char(1)));
  r.samples_used = static_cast<long>(obs.size()) - r.samples_rejected;
  r.rejected_ranges = ranges_of(obs, rejected);
  r.iterations = iterations;
  r.downweighted_s = all->downweighted_s;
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
    r.warnings.push_back(msg);
  }
  return r;
}

}  // namespace ironcal::app::detail
