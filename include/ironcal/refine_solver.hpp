// The default method's solver (docs/derivation.md §4, "refinement", "attitude chains", "gate"):
// Gauss–Newton over every sample on p = [S, ψ0, tan θ, δb, τ, e] (refine.hpp, the residual of eq. 14
// without the division by tan θ), with
// - every attitude chain's own initial heading eliminated by a Schur complement,
// - the attitude re-expressed for each bias change (BiasCorrectionChain, strapdown.hpp),
// - χ² gating of disturbed samples on a robust σ, stage by stage until the gate settles,
// - priors on δb, τ and the gyro correction e, and on ψ0 and the inclination where they are known.
// Header-only, no heap, no exceptions: the caller owns every buffer (RefineWorkspace), and a
// pass may sum its samples as two parts through the caller's `Parts` policy (two threads in the
// app, one after the other here), with a split that depends on the sample count only, so the
// result is the same either way.
#pragma once

#include "ironcal/conventions.hpp"
#include "ironcal/refine.hpp"
#include "ironcal/strapdown.hpp"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <type_traits>
#include <utility>

namespace ironcal {

/// A view of a caller-owned array.
template <typename T> struct Span {
  T* ptr = nullptr;
  std::size_t n = 0;
  T& operator[](std::size_t i) const { return ptr[i]; }
  std::size_t size() const { return n; }
  T* begin() const { return ptr; }
  T* end() const { return ptr + n; }
};

/// The solver's tuned constants (docs/derivation.md §4; their effect measured in docs/accuracy.md).
template <typename Scalar> struct RefineParams {
  /// Gate: a sample with |r|²/σ² above this is rejected: χ² with 3 degrees of freedom at 0.999,
  /// so a clean sample is refused 1 time in 1000. 0 keeps every sample.
  Scalar gate_chi2 = Scalar(16.27);
  int max_iterations = 30;  ///< Gauss–Newton passes per stage
  /// A step whose predicted decrease −δ·Jᵀr (χ²) is below this ends a stage: the step is under
  /// 0.1 σ, and each step shrinks the next ~1000× near the solution.
  Scalar stop_decrease = Scalar(1e-2);
  /// The gate has settled when the samples that changed side carry less than this share of the
  /// weight (a few at its edge always flip).
  Scalar gate_settled = Scalar(1e-4);
  /// Above this many samples a pass is summed as two parts (Parts policy).
  std::size_t parallel_samples = 20000;
  /// From this many samples refine_attitude_noise sums in two parts too (none by default: the
  /// app splits it for the thinned very long logs only, whose other passes are split already).
  std::size_t attitude_noise_parallel_samples = std::numeric_limits<std::size_t>::max();
  /// Attitude weighting: consecutive samples within run_angle (rad, 0.6°) of each other share
  /// the error of one spot (field inhomogeneity, attitude error there), so a run counts as at
  /// most samples_per_run samples and the fit weighs orientations, not time.
  Scalar run_angle = Scalar(0.01);
  float samples_per_run = 3;
  /// The gyro correction e (δs, or also its shape) is estimated: every pass chains the attitude
  /// (BiasCorrectionChain), which gives its sensitivity; else e stays where its prior holds it.
  bool gyro_scale = false;
  /// The gyro's shape e₁…e₅ too (with gyro_scale): their columns are summed; else skipped.
  bool gyro_shape = false;
};

/// Gaussian priors, radians: on the bias change δb always (σ per axis), on the magnetometer's
/// time offset τ always (s; the default holds it at 0), on ψ0 and the inclination θ where a
/// guess is given.
template <typename Scalar> struct RefinePriors {
  Vec3<Scalar> bias_sigma = Vec3<Scalar>::Constant(Scalar(1e-9));
  Scalar time_offset = 0, time_offset_sigma = Scalar(1e-9);
  Scalar gyro_scale_sigma = Scalar(1e-9);  ///< δs, around 0
  Scalar gyro_shape_sigma = Scalar(1e-9);  ///< e₁…e₅ (the scale factors' and axes' differences), around 0
  /// Where positive, the prior on e is on E's entries instead (gyro_rate_correction): each axis's
  /// scale error E_ii with this σ, each pair's non-orthogonality E_ij with gyro_axis_skew_sigma,
  /// independently, as a datasheet gives them; gyro_scale_sigma and gyro_shape_sigma then unused.
  Scalar gyro_axis_scale_sigma = 0, gyro_axis_skew_sigma = 0;
  /// Where nonzero, e's prior information itself (around 0), in place of all the σ above: the
  /// datasheet's, with the combinations the motion does not determine held at 0 (refined.cpp).
  Eigen::Matrix<Scalar, kRefGyroCorrection, kRefGyroCorrection> gyro_correction_information =
      Eigen::Matrix<Scalar, kRefGyroCorrection, kRefGyroCorrection>::Zero();
  bool has_heading0 = false, has_inclination = false;
  Scalar heading0 = 0, heading0_sigma = 1, inclination = 0, inclination_sigma = 1;
  /// A prior on S up to its scale (a firmware's calibration, docs/derivation.md "the log's
  /// calibration as a prior"): s in s_to_state order, σ per coefficient.
  bool has_s = false;
  Eigen::Matrix<Scalar, 12, 1> s = Eigen::Matrix<Scalar, 12, 1>::Zero(), s_sigma = Eigen::Matrix<Scalar, 12, 1>::Ones();
  /// Errors in variables: the magnetometer's noise n in the regressor φ adds σn²·|S₃ₓ₃|² to each
  /// sample's expected |r|², information the data do not carry, which shrinks the entries of S
  /// the motion leaves flat (k_zz in level flight, S's scale where a free gyro matrix bends the
  /// tilt with the inclination). This is σn²·Σw/σ² of the pass, subtracted (0: none; set only with
  /// a prior on S or on the gyro's matrix, which keeps the normal equations positive definite).
  Scalar s_regressor_noise = 0;
  /// The same noise's false information as a matrix on [S, ψ0], subtracted from the curvature
  /// (s_regressor_noise stays the cost's and the gradient's): the heading columns carry the
  /// noise too (∂r/∂ψ = −[e_z]×·A·S·φ), so a rotation of S about the vertical with the headings
  /// carries none of it, where s_regressor_noise·I alone would take out what the data never had.
  /// Zero: s_regressor_noise on S's matrix entries.
  Eigen::Matrix<Scalar, 13, 13> s_regressor_noise_information = Eigen::Matrix<Scalar, 13, 13>::Zero();
};

/// The information of the S prior on S's 12 coefficients: Σ ((x − k·s)/σ)² minimised over the
/// scale k is xᵀΛx with Λ = W − W s sᵀ W / (sᵀ W s), W = diag(1/σ²). The overall scale is
/// free because S's is set by the field m0 the refinement normalises to, not by the firmware's.
template <typename Scalar> Eigen::Matrix<Scalar, 12, 12> refine_s_prior_information(const RefinePriors<Scalar>& pr) {
  const Eigen::Matrix<Scalar, 12, 1> w = pr.s_sigma.cwiseProduct(pr.s_sigma).cwiseInverse();
  const Eigen::Matrix<Scalar, 12, 1> ws = w.cwiseProduct(pr.s);
  Eigen::Matrix<Scalar, 12, 12> info = w.asDiagonal();
  const Scalar n = pr.s.dot(ws);
  if (n > 0) info -= ws * ws.transpose() / n;
  return info;
}

/// The information of the prior on E's entries (gyro_axis_scale_sigma > 0) on e:
/// E_xx = e₀ + e₁, E_yy = e₀ + e₂, E_zz = e₀, E_xy/xz/yz = e₃/e₄/e₅, each entry independent.
template <typename Scalar>
Eigen::Matrix<Scalar, kRefGyroCorrection, kRefGyroCorrection> refine_gyro_axes_prior_information(const RefinePriors<Scalar>& pr) {
  Eigen::Matrix<Scalar, 6, kRefGyroCorrection> a = Eigen::Matrix<Scalar, 6, kRefGyroCorrection>::Zero();
  a(0, 0) = a(0, 1) = a(1, 0) = a(1, 2) = a(2, 0) = a(3, 3) = a(4, 4) = a(5, 5) = 1;
  Eigen::Matrix<Scalar, 6, 1> w;
  w << Vec3<Scalar>::Constant(1 / (pr.gyro_axis_scale_sigma * pr.gyro_axis_scale_sigma)),
      Vec3<Scalar>::Constant(1 / (pr.gyro_axis_skew_sigma * pr.gyro_axis_skew_sigma));
  return a.transpose() * w.asDiagonal() * a;
}

/// The scale k that brings the S prior closest to `x` (refine_s_prior_information).
template <typename Scalar> Scalar refine_s_prior_scale(const RefinePriors<Scalar>& pr, const Eigen::Matrix<Scalar, 12, 1>& x) {
  const Eigen::Matrix<Scalar, 12, 1> ws = pr.s_sigma.cwiseProduct(pr.s_sigma).cwiseInverse().cwiseProduct(pr.s);
  const Scalar n = pr.s.dot(ws);
  return n > 0 ? x.dot(ws) / n : Scalar(1);
}

/// One attitude chain's share of a pass: its sums, its heading, and the back-substitution of
/// that heading once eliminated: δψ_c = −(g_c + h_c·δp)/H_c.
template <typename Scalar> struct RefineChain {
  RefineNormalEquations<Scalar> ne, ne_second;
  RefineModel<Scalar> model;
  RefineVector<Scalar> elim_h = RefineVector<Scalar>::Zero();
  Scalar elim_g = 0, elim_H = 0;
  Scalar psi = 0, psi_prev = 0, psi_step = 0;
  Eigen::Matrix<Scalar, kRefSize, 3> attitude_total = Eigen::Matrix<Scalar, kRefSize, 3>::Zero();  ///< refine_attitude_noise
  Eigen::Matrix<Scalar, kRefSize, 3> attitude_total_second = Eigen::Matrix<Scalar, kRefSize, 3>::Zero();  ///< its second part
  /// refine_attitude_noise in two parts: Σ Δt·P (P the sum of the run's columns before the sample)
  /// and Σ Δt, per part.
  Eigen::Matrix<Scalar, kRefSize, 3> attitude_weighted = Eigen::Matrix<Scalar, kRefSize, 3>::Zero();
  Eigen::Matrix<Scalar, kRefSize, 3> attitude_weighted_second = Eigen::Matrix<Scalar, kRefSize, 3>::Zero();
  Scalar attitude_duration = 0, attitude_duration_second = 0;
};

/// Caller-owned buffers of one sample set: per sample (n) and per attitude chain.
template <typename Scalar> struct RefineWorkspace {
  Span<Vec3<Scalar>> r;     ///< residual of each sample
  Span<Scalar> r2;          ///< |r|²
  Span<Scalar> scratch;     ///< for the median of r2
  Span<char> rejected;      ///< the gate's decision
  Span<const float> weight; ///< attitude weights (refine_attitude_weights)
  Span<RefineChain<Scalar>> chains;
  int ref = 0;              ///< the chain whose heading is p's
};

/// The state of the iterations. p's δb is the bias change since the integration; the other
/// chains' headings are in RefineWorkspace::chains.
template <typename Scalar> struct RefineEstimate {
  RefineVector<Scalar> p = RefineVector<Scalar>::Zero();
  Scalar sigma2 = 1;
  int iterations = 0;
};

/// The sums of the last pass: the reference chain's normal equations with every other chain's
/// heading eliminated, plus the priors.
template <typename Scalar> struct RefinePass {
  NormalEquations<Scalar, kRefSize> ne;
  Scalar sum_sq_used = 0;
  long used = 0;
  Scalar sigma2 = 1;  ///< the noise variance the pass was weighted with
};

enum class RefineStatus { Ok, Unobservable };

/// Sums a pass's two parts one after the other (the app runs them on two threads).
struct SequentialParts {
  template <class First, class Second> void operator()(First&& first, Second&& second) const {
    first();
    second();
  }
};

/// σ² per axis from |r|² robustly: the median of a χ²(3) variable is 2.366 σ². Reorders `values`.
template <typename Scalar> Scalar robust_axis_variance(Span<Scalar> values) {
  constexpr Scalar kChi2MedianDof3 = Scalar(2.365974);
  if (values.size() == 0) return 1;
  std::nth_element(values.begin(), values.begin() + values.size() / 2, values.end());
  return std::max(values[values.size() / 2] / kChi2MedianDof3, Scalar(1e-30));
}

/// Attitude weights (RefineParams::run_angle); returns the time (s) of the runs weighted down.
template <typename Scalar, class Sample>
Scalar refine_attitude_weights(Span<const Sample> obs, Span<float> w, const RefineParams<Scalar>& par, bool by_attitude) {
  std::fill(w.begin(), w.end(), 1.0f);
  Scalar downweighted = 0;
  if (!by_attitude) return downweighted;
  for (std::size_t begin = 0; begin < obs.size();) {
    std::size_t end = begin + 1;
    while (end < obs.size() && obs[end].q_b2t.angularDistance(obs[begin].q_b2t) < par.run_angle) ++end;
    const auto n = static_cast<float>(end - begin);
    if (n > par.samples_per_run) {
      std::fill(w.begin() + begin, w.begin() + end, par.samples_per_run / n);
      downweighted += obs[end - 1].t - obs[begin].t;
    }
    begin = end;
  }
  return downweighted;
}

namespace refine_detail {

/// The sample's body rate where its type has one (`omega`, rad/s), else zero (τ unobserved).
template <class Sample, class = void> struct HasOmega : std::false_type {};
template <class Sample> struct HasOmega<Sample, decltype(void(std::declval<const Sample&>().omega))> : std::true_type {};
template <typename Scalar, class Sample> Vec3<Scalar> body_rate(const Sample& o) {
  if constexpr (HasOmega<Sample>::value) return o.omega.template cast<Scalar>();
  else return Vec3<Scalar>::Zero();
}

/// Steps the bias chain to sample o; a new attitude chain starts it afresh.
template <typename Scalar, class Sample>
void chain_to(BiasCorrectionChain<Scalar>& chain, int& chain_index, const Sample& o) {
  if (o.chain != chain_index) {
    chain = BiasCorrectionChain<Scalar>(chain.db, chain.ds, chain.shape);
    chain_index = o.chain;
  }
  chain.next(o.q_b2t, o.bias_sensitivity);
}

/// Each chain's model at p with the bias and scale changes zeroed (the chain applies them to the
/// attitude, and the model is linearised at δb = 0, δs = 0 on the chained attitude); whether a
/// pass must chain the attitude.
template <typename Scalar>
bool set_chain_models(const RefineWorkspace<Scalar>& ws, const RefineEstimate<Scalar>& est, Scalar m0,
                      const RefineParams<Scalar>& par) {
  RefineVector<Scalar> p_lin = est.p;
  p_lin.template segment<3>(kRefGyroBias).setZero();
  p_lin.template segment<kRefGyroCorrection>(kRefGyroScale).setZero();
  for (std::size_t c = 0; c < ws.chains.size(); ++c) {
    RefineVector<Scalar> p_c = p_lin;
    if (static_cast<int>(c) != ws.ref) p_c(kRefHeading0) = ws.chains[c].psi;
    ws.chains[c].model = RefineModel<Scalar>(p_c, m0);
    ws.chains[c].model.gyro_shape = par.gyro_shape;
  }
  return est.p.template segment<3>(kRefGyroBias).squaredNorm() > 0 ||
         est.p.template segment<kRefGyroCorrection>(kRefGyroScale).squaredNorm() > 0 || par.gyro_scale;
}

struct PartSums {
  double sum_sq_used = 0;
  long used = 0;
};

/// Samples [from, to) into each chain's `second ? ne_second : ne`; `chain` holds the
/// re-expressed attitude up to `from`, of attitude chain `chain_index` (−1: none yet).
template <typename Scalar, class Sample>
PartSums accumulate_part(const RefineWorkspace<Scalar>& ws, Span<const Sample> obs, std::size_t from, std::size_t to,
                         bool second, bool chained, BiasCorrectionChain<Scalar> chain, int chain_index, Scalar w,
                         char* rejected, Scalar regate) {
  PartSums out;
  for (RefineChain<Scalar>& c : ws.chains) (second ? c.ne_second : c.ne) = RefineNormalEquations<Scalar>();
  for (std::size_t i = from; i < to; ++i) {
    const Sample& o = obs[i];
    RefineChain<Scalar>& c = ws.chains[o.chain];
    RefineLinearization<Scalar> lin;
    if (chained) {
      chain_to(chain, chain_index, o);
      lin = refine_linearize<Scalar>(c.model, chain.R, chain.G, o.m_raw, body_rate<Scalar>(o), chain.g);
    } else {
      lin = refine_linearize<Scalar>(c.model, o.q_b2t.toRotationMatrix(), o.bias_sensitivity, o.m_raw, body_rate<Scalar>(o));
    }
    const Scalar r2 = lin.r.squaredNorm();
    ws.r2[i] = r2;
    ws.r[i] = lin.r;
    if (regate > 0) rejected[i] = r2 * w > regate;
    if (rejected && rejected[i]) continue;
    (second ? c.ne_second : c.ne).add(lin, w * ws.weight[i]);
    out.sum_sq_used += r2;
    ++out.used;
  }
  return out;
}

/// B += dt·M·Mᵀ for a kRefSize×3 M whose rows from `size` on are zero (the gyro's shape, unless
/// estimated), with the rounding of Eigen's product of (dt·M)·Mᵀ (dt taken out,
/// each entry's three products summed in order, then scaled and added), which is symmetric to the
/// bit: one triangle is computed and mirrored, without the general product's packing per call.
template <typename Scalar>
void add_scaled_gram(RefineMatrix<Scalar>& B, const Eigen::Matrix<Scalar, kRefSize, 3>& M, Scalar dt, int size = kRefSize) {
  for (int j = 0; j < size; ++j)
    for (int i = j; i < size; ++i) {
      Scalar acc = M(i, 0) * M(j, 0);
      acc += M(i, 1) * M(j, 1);
      acc += M(i, 2) * M(j, 2);
      B(i, j) += dt * acc;
      if (i != j) B(j, i) = B(i, j);
    }
}

/// The lower triangle of add_scaled_gram's sum, not mirrored (mirror_lower): the inner loop
/// runs down a column, so the compiler vectorizes it.
template <typename Scalar>
void add_scaled_gram_lower(RefineMatrix<Scalar>& B, const Eigen::Matrix<Scalar, kRefSize, 3>& M, Scalar dt, int size = kRefSize) {
  Scalar* __restrict b = B.data();
  const Scalar* __restrict m = M.data();
  for (int j = 0; j < size; ++j) {
    const Scalar m0 = dt * m[j], m1 = dt * m[kRefSize + j], m2 = dt * m[2 * kRefSize + j];
    for (int i = j; i < size; ++i) b[j * kRefSize + i] += m[i] * m0 + m[kRefSize + i] * m1 + m[2 * kRefSize + i] * m2;
  }
}
template <typename Scalar> void mirror_lower(RefineMatrix<Scalar>& B, int size = kRefSize) {
  for (int j = 0; j < size; ++j)
    for (int i = j + 1; i < size; ++i) B(j, i) = B(i, j);
}

/// B += M·Nᵀ + N·Mᵀ on the leading size × size block, symmetric to the bit.
template <typename Scalar>
void add_symmetric_cross(RefineMatrix<Scalar>& B, const Eigen::Matrix<Scalar, kRefSize, 3>& M,
                         const Eigen::Matrix<Scalar, kRefSize, 3>& N, int size = kRefSize) {
  for (int j = 0; j < size; ++j)
    for (int i = j; i < size; ++i) {
      Scalar acc = M(i, 0) * N(j, 0) + N(i, 0) * M(j, 0);
      acc += M(i, 1) * N(j, 1) + N(i, 1) * M(j, 1);
      acc += M(i, 2) * N(j, 2) + N(i, 2) * M(j, 2);
      B(i, j) += acc;
      if (i != j) B(j, i) = B(i, j);
    }
}

/// The reference chain's normal equations plus every other chain's with its heading eliminated:
/// ψ_c couples only to the shared parameters, so the Schur complement of its one diagonal entry
/// leaves the normal equations of p exact (docs/derivation.md, "attitude chains").
template <typename Scalar> void reduce(RefinePass<Scalar>& pass, const RefineWorkspace<Scalar>& ws) {
  const RefineChain<Scalar>& refc = ws.chains[ws.ref];
  RefineMatrix<Scalar> H = refc.ne.information();
  RefineVector<Scalar> g = refc.ne.Jtr;
  Scalar cost = refc.ne.cost;
  for (std::size_t c = 0; c < ws.chains.size(); ++c) {
    RefineChain<Scalar>& ch = ws.chains[c];
    ch.elim_h.setZero();
    ch.elim_g = ch.elim_H = 0;
    if (static_cast<int>(c) == ws.ref) continue;
    RefineMatrix<Scalar> Hc = ch.ne.information();
    RefineVector<Scalar> h = Hc.col(kRefHeading0);
    const Scalar hcc = h(kRefHeading0), gc = ch.ne.Jtr(kRefHeading0);
    h(kRefHeading0) = 0;
    Hc.row(kRefHeading0).setZero();
    Hc.col(kRefHeading0).setZero();
    RefineVector<Scalar> gs = ch.ne.Jtr;
    gs(kRefHeading0) = 0;
    H += Hc;
    g += gs;
    if (hcc > 0) {
      H -= h * h.transpose() / hcc;
      g -= h * (gc / hcc);
      ch.elim_h = h;
      ch.elim_g = gc;
      ch.elim_H = hcc;
    }
    cost += ch.ne.cost;
  }
  pass.ne = NormalEquations<Scalar, kRefSize>();
  pass.ne.JtJ = H;
  pass.ne.Jtr = g;
  pass.ne.cost = cost;
}

}  // namespace refine_detail

/// One streaming pass: residuals of every sample, normal equations of the accepted ones
/// (`gated`: the workspace's rejected flags hold; else every sample counts). With `regate` > 0
/// the pass also gates: a sample is rejected when |r|²/σ² exceeds it.
template <typename Scalar, class Sample, class Parts = SequentialParts>
void refine_accumulate(RefinePass<Scalar>& pass, const RefineWorkspace<Scalar>& ws, Span<const Sample> obs,
                       const RefineEstimate<Scalar>& est, Scalar m0, Scalar sigma2, bool gated, Scalar regate,
                       const RefineParams<Scalar>& par, Parts&& parts = Parts()) {
  pass.sigma2 = sigma2;
  const Scalar w = Scalar(1) / sigma2;
  // p's δb and e are the bias and rate-correction changes: the chain applies them to the attitude.
  const bool chained = refine_detail::set_chain_models(ws, est, m0, par);
  const BiasCorrectionChain<Scalar> chain(est.p.template segment<3>(kRefGyroBias),
                                          est.p.template segment<kRefGyroCorrection>(kRefGyroScale), par.gyro_shape);
  const std::size_t n = obs.size();
  const std::size_t split = n < par.parallel_samples ? n : chained ? n / 3 * 2 : n / 2;
  char* rejected = gated ? ws.rejected.ptr : nullptr;
  refine_detail::PartSums first, second;
  auto run_first = [&] {
    first = refine_detail::accumulate_part(ws, obs, 0, split, false, chained, chain, -1, w, rejected, regate);
  };
  auto run_second = [&] {
    BiasCorrectionChain<Scalar> at_split = chain;
    int index = -1;
    if (chained)
      for (std::size_t i = 0; i < split; ++i) refine_detail::chain_to(at_split, index, obs[i]);
    second = refine_detail::accumulate_part(ws, obs, split, n, true, chained, at_split, index, w, rejected, regate);
  };
  if (split < n) {
    parts(run_first, run_second);
    for (RefineChain<Scalar>& c : ws.chains) c.ne.merge(c.ne_second);
  } else {
    run_first();
  }
  refine_detail::reduce(pass, ws);
  pass.sum_sq_used = first.sum_sq_used + second.sum_sq_used;
  pass.used = first.used + second.used;
}

/// The priors' rows of the normal equations (angles wrapped; tan θ's σ by the chain rule).
template <typename Scalar>
void refine_add_priors(const RefinePriors<Scalar>& pr, const RefineEstimate<Scalar>& est, NormalEquations<Scalar, kRefSize>& ne) {
  for (int i = 0; i < 3; ++i) ne.add_prior(kRefGyroBias + i, est.p(kRefGyroBias + i), pr.bias_sigma(i));
  ne.add_prior(kRefTimeOffset, est.p(kRefTimeOffset) - pr.time_offset, pr.time_offset_sigma);
  const bool e_matrix = !pr.gyro_correction_information.isZero(0);
  if (e_matrix || pr.gyro_axis_scale_sigma > 0) {
    const Eigen::Matrix<Scalar, kRefGyroCorrection, kRefGyroCorrection> info =
        e_matrix ? pr.gyro_correction_information : refine_gyro_axes_prior_information(pr);
    const Eigen::Matrix<Scalar, kRefGyroCorrection, 1> e = est.p.template segment<kRefGyroCorrection>(kRefGyroScale),
                                                       g = info * e;
    ne.JtJ.template block<kRefGyroCorrection, kRefGyroCorrection>(kRefGyroScale, kRefGyroScale) += info;
    ne.Jtr.template segment<kRefGyroCorrection>(kRefGyroScale) += g;
    ne.cost += e.dot(g);
  } else {
    ne.add_prior(kRefGyroScale, est.p(kRefGyroScale), pr.gyro_scale_sigma);
    for (int i = 1; i < kRefGyroCorrection; ++i) ne.add_prior(kRefGyroScale + i, est.p(kRefGyroScale + i), pr.gyro_shape_sigma);
  }
  if (pr.has_heading0) ne.add_prior(kRefHeading0, wrap_pi(est.p(kRefHeading0) - pr.heading0), pr.heading0_sigma);
  if (pr.has_inclination) {
    const Scalar t = est.p(kRefTanIncl);
    ne.add_prior(kRefTanIncl, t - std::tan(pr.inclination), pr.inclination_sigma * (1 + t * t));
  }
  if (pr.has_s) {
    const Eigen::Matrix<Scalar, 12, 12> info = refine_s_prior_information(pr);
    const Eigen::Matrix<Scalar, 12, 1> x = est.p.template head<12>(), g = info * x;
    ne.JtJ.template topLeftCorner<12, 12>() += info;  // information() reads the upper triangle
    ne.Jtr.template head<12>() += g;
    ne.cost += x.dot(g);
  }
  if (pr.s_regressor_noise > 0) {
    const Eigen::Matrix<Scalar, 12, 1> x = est.p.template head<12>();
    const bool matrix = !pr.s_regressor_noise_information.isZero(0);
    if (matrix) ne.JtJ.template topLeftCorner<13, 13>() -= pr.s_regressor_noise_information;
    for (int i = 0; i < 12; ++i) {
      if (i % 4 == 0) continue;  // offsets: the regressor's 1 carries no noise
      if (!matrix) ne.JtJ(i, i) -= pr.s_regressor_noise;
      ne.Jtr(i) -= pr.s_regressor_noise * x(i);
      ne.cost -= pr.s_regressor_noise * x(i) * x(i);
    }
  }
}

/// Gauss–Newton from `est` until the cost stops falling; `pass` keeps the last linearisation.
/// `first_gate` > 0: the first pass re-gates the samples with the current σ². Unobservable when
/// the normal equations are not positive definite (the motion does not determine p).
template <typename Scalar, class Sample, class Parts = SequentialParts>
RefineStatus refine_iterate(const RefineWorkspace<Scalar>& ws, Span<const Sample> obs, Scalar m0, const RefinePriors<Scalar>& pr,
                            const RefineParams<Scalar>& par, bool gated, RefineEstimate<Scalar>& est, RefinePass<Scalar>& pass,
                            Scalar first_gate, Scalar stop_decrease, Parts&& parts = Parts()) {
  Scalar prev_cost = INFINITY;
  RefineVector<Scalar> p_prev = est.p, step = RefineVector<Scalar>::Zero();
  for (RefineChain<Scalar>& c : ws.chains) c.psi_prev = c.psi, c.psi_step = 0;
  for (int it = 0; it < par.max_iterations; ++it, ++est.iterations) {
    refine_accumulate(pass, ws, obs, est, m0, est.sigma2, gated, it == 0 ? first_gate : Scalar(0), par, parts);
    refine_add_priors(pr, est, pass.ne);
    if (pass.ne.cost > prev_cost * (1 + Scalar(1e-12)) && it > 0) {  // overshoot: halve the last step
      step *= Scalar(0.5);
      est.p = p_prev + step;
      for (RefineChain<Scalar>& c : ws.chains) c.psi = c.psi_prev + (c.psi_step *= Scalar(0.5));
      if (step.cwiseAbs().maxCoeff() < Scalar(1e-15)) break;
      continue;
    }
    const bool converged = it > 0 && prev_cost - pass.ne.cost < Scalar(1e-10) * pass.ne.cost;
    prev_cost = pass.ne.cost;
    if (converged) break;
    if (!solve_normal_step<Scalar, kRefSize>(pass.ne, Scalar(0), step)) return RefineStatus::Unobservable;
    // The eliminated headings' step, and their share of the predicted decrease.
    Scalar decrease_psi = 0;
    for (RefineChain<Scalar>& c : ws.chains) {
      c.psi_step = c.elim_H > 0 ? -(c.elim_g + c.elim_h.dot(step)) / c.elim_H : Scalar(0);
      decrease_psi += c.elim_H > 0 ? c.elim_g * c.elim_g / c.elim_H : Scalar(0);
    }
    p_prev = est.p;
    for (RefineChain<Scalar>& c : ws.chains) c.psi_prev = c.psi;
    est.p += step;
    for (RefineChain<Scalar>& c : ws.chains) c.psi += c.psi_step;
    if (-step.dot(pass.ne.Jtr) + decrease_psi < stop_decrease) break;
  }
  return RefineStatus::Ok;
}

/// The noise variance of the last pass's residuals, robustly (robust_axis_variance).
template <typename Scalar> Scalar refine_residual_variance(const RefineWorkspace<Scalar>& ws) {
  std::copy(ws.r2.begin(), ws.r2.end(), ws.scratch.begin());
  return robust_axis_variance(ws.scratch);
}

/// Gates on the last pass's residuals with a robust σ; returns the share of the total weight
/// whose samples changed side (a flip of a sample weighted 1/100 barely moves the solution).
template <typename Scalar>
Scalar refine_update_gate(const RefineWorkspace<Scalar>& ws, const RefineParams<Scalar>& par, RefineEstimate<Scalar>& est) {
  est.sigma2 = refine_residual_variance(ws);
  Scalar changed = 0, total = 0;
  for (std::size_t i = 0; i < ws.r2.size(); ++i) {
    const char rej = ws.r2[i] / est.sigma2 > par.gate_chi2;
    changed += rej != ws.rejected[i] ? ws.weight[i] : 0.0f;
    total += ws.weight[i];
    ws.rejected[i] = rej;
  }
  return total > 0 ? changed / total : 0;
}

/// Ungated iterations (stage 0), then gated ones until the accepted set stops changing, from
/// `first_stage` to at most `max_stages` (one stage when gating is off).
template <typename Scalar, class Sample, class Parts = SequentialParts>
RefineStatus refine_solve_stages(const RefineWorkspace<Scalar>& ws, Span<const Sample> obs, Scalar m0,
                                 const RefinePriors<Scalar>& pr, const RefineParams<Scalar>& par, int first_stage,
                                 int max_stages, RefineEstimate<Scalar>& est, RefinePass<Scalar>& pass, Scalar first_gate,
                                 Scalar stop_decrease, Parts&& parts = Parts()) {
  const int stages = par.gate_chi2 > 0 ? max_stages : 1;
  for (int stage = first_stage; stage < stages; ++stage) {
    const RefineStatus s = refine_iterate(ws, obs, m0, pr, par, stage > 0, est, pass,
                                          stage == first_stage ? first_gate : Scalar(0), stop_decrease, parts);
    if (s != RefineStatus::Ok) return s;
    if (stage + 1 == stages) break;
    if (refine_update_gate(ws, par, est) <= par.gate_settled && stage > 0) break;
  }
  return RefineStatus::Ok;
}

/// Residuals of consecutive samples are correlated (the gyro's random walk, a slowly varying
/// field), so N samples carry less information than N independent ones. Batch means estimate
/// the inflation 1 + 2·Σρ_k: for blocks of b samples, b·var(block mean)/var(sample) tends to it
/// as b grows. The largest over b = 10 … N/20 is taken (conservative), never below 1.
template <typename Scalar>
Scalar refine_correlation_inflation(Span<const Vec3<Scalar>> r, Span<const char> rejected) {
  const std::size_t n = r.size();
  Scalar c0 = 0;
  long used = 0;
  for (std::size_t i = 0; i < n; ++i)
    if (!rejected[i]) c0 += r[i].squaredNorm(), ++used;
  if (used < 200 || !(c0 > 0)) return 1;
  const Scalar var = c0 / used;
  Scalar factor = 1;
  for (std::size_t b = 10; b <= n / 20; b *= 3) {
    Scalar sum_sq = 0;
    long blocks = 0;
    for (std::size_t start = 0; start + b <= n; start += b) {
      Vec3<Scalar> mean = Vec3<Scalar>::Zero();
      long k = 0;
      for (std::size_t i = start; i < start + b; ++i)
        if (!rejected[i]) mean += r[i], ++k;
      if (k < static_cast<long>(b / 2)) continue;
      mean /= static_cast<Scalar>(k);
      sum_sq += static_cast<Scalar>(k) * mean.squaredNorm();
      ++blocks;
    }
    if (blocks >= 20) factor = std::max(factor, sum_sq / blocks / var);
  }
  return factor;
}

/// The sum that the gyro's angle random walk adds to the covariance: the attitude error of
/// sample i is φ_i = Σ_{j≤i} R_j·n_j (nav frame, the left perturbation Exp(−φ) of the bias
/// column), so the estimate moves by δp = −H⁻¹ Σ_i J_iᵀ W_i K_i φ_i with K_i = [w_i]×·R_ψ0, and
/// Cov = H⁻¹·B·H⁻¹·q with B = Σ_j M_j M_jᵀ Δt_j, M_j = Σ_{i≥j, same chain} J_iᵀ W_i K_i, q the
/// walk's density (rad²/s per axis). The weights W_i are the last pass's (its σ², attitude weights, gate);
/// other chains' headings are taken as fixed. Two passes: each chain's total, then B. From
/// par.attitude_noise_parallel_samples samples one pass in two parts (Parts policy), which needs
/// no total first: with P_i the sum of the run's columns before i, per chain
/// Σ Δt (T−P)(T−P)ᵀ = D·TTᵀ − T·Qᵀ − Q·Tᵀ + Σ Δt·PPᵀ (D = Σ Δt, Q = Σ Δt·P); the second part
/// starts at the split with the bias chain stepped there and P = 0, and the run it cuts takes the
/// first part's P0 afterwards (P = P0 + P′ expands alike), so each sample is linearized once.
template <typename Scalar, class Sample, class Parts = SequentialParts>
RefineMatrix<Scalar> refine_attitude_noise(const RefineWorkspace<Scalar>& ws, Span<const Sample> obs,
                                           const RefineEstimate<Scalar>& est, Scalar m0, Scalar sigma2,
                                           const RefineParams<Scalar>& par, Parts&& parts = Parts()) {
  using Cols = Eigen::Matrix<Scalar, kRefSize, 3>;
  const bool chained = refine_detail::set_chain_models(ws, est, m0, par);
  for (RefineChain<Scalar>& c : ws.chains) c.attitude_total.setZero(), c.attitude_total_second.setZero();
  const Vec3<Scalar> db = est.p.template segment<3>(kRefGyroBias);
  const GyroCorrection<Scalar> ds = est.p.template segment<kRefGyroCorrection>(kRefGyroScale);
  const Scalar w = Scalar(1) / sigma2;
  auto column = [&](std::size_t i, BiasCorrectionChain<Scalar>& chain, int& index) -> Cols {
    const Sample& o = obs[i];
    const RefineModel<Scalar>& model = ws.chains[o.chain].model;
    RefineLinearization<Scalar> lin;
    if (chained) {
      refine_detail::chain_to(chain, index, o);
      lin = refine_linearize<Scalar>(model, chain.R, chain.G, o.m_raw, refine_detail::body_rate<Scalar>(o), chain.g);
    } else {
      lin = refine_linearize<Scalar>(model, o.q_b2t.toRotationMatrix(), o.bias_sensitivity, o.m_raw,
                                     refine_detail::body_rate<Scalar>(o));
    }
    Cols out = Cols::Zero();
    if (ws.rejected[i]) return out;
    const Mat3<Scalar> X = (w * ws.weight[i]) * skew<Scalar>(lin.r + model.field) * model.Rpsi;
    const Mat3<Scalar> AtX = lin.A.transpose() * X;
    for (int a = 0; a < 3; ++a) out.template block<4, 3>(4 * a, 0) = lin.phi * AtX.row(a);
    out.template bottomRows<kRefRest>() = lin.J_rest.transpose() * X;
    return out;
  };
  const std::size_t n = obs.size();
  // The second part also steps the bias chain over the first, so it takes less than half.
  const std::size_t split = n < par.attitude_noise_parallel_samples ? n : chained ? n / 5 * 3 : n / 2;
  const auto is_first = [&](std::size_t i) { return i == 0 || obs[i].chain != obs[i - 1].chain; };
  BiasCorrectionChain<Scalar> chain_at_split(db, ds, par.gyro_shape);
  int index_at_split = -1;
  Cols before_split = Cols::Zero();  // Σ over the samples of obs[split]'s chain before the split
  const int gram_size = par.gyro_shape ? kRefSize : kRefCounted;
  if (split < n) {
    for (RefineChain<Scalar>& c : ws.chains)
      c.attitude_weighted.setZero(), c.attitude_weighted_second.setZero(), c.attitude_duration = c.attitude_duration_second = 0;
    RefineMatrix<Scalar> G = RefineMatrix<Scalar>::Zero(), G_second = RefineMatrix<Scalar>::Zero();
    Cols P0 = Cols::Zero(), Q_cut = Cols::Zero();  // P at the split; Σ Δt·P′ over the run the split cuts
    Scalar D_cut = 0;
    auto one_pass_first = [&] {
      BiasCorrectionChain<Scalar> chain(db, ds, par.gyro_shape);
      int index = -1;
      Cols P = Cols::Zero();
      // A run's total is its last P: added to its chain's where the run ends, not per sample.
      for (std::size_t i = 0; i < split; ++i) {
        const bool first = is_first(i);
        if (first && i > 0) ws.chains[obs[i - 1].chain].attitude_total += P;
        if (first) P.setZero();
        const Cols c = column(i, chain, index);
        RefineChain<Scalar>& ch = ws.chains[obs[i].chain];
        if (!first) {
          const Scalar dt = static_cast<Scalar>(obs[i].t - obs[i - 1].t);
          refine_detail::add_scaled_gram_lower(G, P, dt, gram_size);
          ch.attitude_weighted += dt * P;
          ch.attitude_duration += dt;
        }
        P += c;
      }
      if (split > 0) ws.chains[obs[split - 1].chain].attitude_total += P;
      P0 = P;
    };
    auto one_pass_second = [&] {
      for (std::size_t i = 0; i < split; ++i) refine_detail::chain_to(chain_at_split, index_at_split, obs[i]);
      BiasCorrectionChain<Scalar> chain = chain_at_split;
      int index = index_at_split;
      Cols P = Cols::Zero();
      bool cut = true;
      for (std::size_t i = split; i < n; ++i) {
        const bool first = is_first(i);
        if (first && i > split) ws.chains[obs[i - 1].chain].attitude_total_second += P;
        if (first) P.setZero(), cut = false;
        const Cols c = column(i, chain, index);
        RefineChain<Scalar>& ch = ws.chains[obs[i].chain];
        if (!first) {
          const Scalar dt = static_cast<Scalar>(obs[i].t - obs[i - 1].t);
          refine_detail::add_scaled_gram_lower(G_second, P, dt, gram_size);
          if (cut) {
            Q_cut += dt * P;
            D_cut += dt;
          } else {
            ch.attitude_weighted_second += dt * P;
            ch.attitude_duration_second += dt;
          }
        }
        P += c;
      }
      if (n > split) ws.chains[obs[n - 1].chain].attitude_total_second += P;
    };
    parts(one_pass_first, one_pass_second);
    G += G_second;
    refine_detail::mirror_lower(G, gram_size);
    // The cut run: Σ Δt (P0 + P′)(P0 + P′)ᵀ = Σ Δt·P′P′ᵀ + D·P0P0ᵀ + P0·Q′ᵀ + Q′·P0ᵀ.
    if (D_cut > 0) {
      RefineChain<Scalar>& ch = ws.chains[obs[split].chain];
      refine_detail::add_scaled_gram(G, P0, D_cut, gram_size);
      refine_detail::add_symmetric_cross(G, P0, Q_cut, gram_size);
      ch.attitude_weighted += Q_cut + D_cut * P0;
      ch.attitude_duration += D_cut;
    }
    for (RefineChain<Scalar>& c : ws.chains) {
      const Cols T = c.attitude_total + c.attitude_total_second;
      const Cols Q = c.attitude_weighted + c.attitude_weighted_second;
      refine_detail::add_scaled_gram(G, T, c.attitude_duration + c.attitude_duration_second, gram_size);
      refine_detail::add_symmetric_cross(G, T, Cols(-Q), gram_size);
      c.attitude_total = T;
    }
    return G;
  }
  auto totals_first = [&] {
    BiasCorrectionChain<Scalar> chain(db, ds, par.gyro_shape);
    int index = -1;
    Cols since_change = Cols::Zero();
    for (std::size_t i = 0; i < split; ++i) {
      if (is_first(i)) since_change.setZero();
      const Cols c = column(i, chain, index);
      ws.chains[obs[i].chain].attitude_total += c;
      since_change += c;
    }
    before_split = since_change;
  };
  auto totals_second = [&] {
    for (std::size_t i = 0; i < split; ++i) refine_detail::chain_to(chain_at_split, index_at_split, obs[i]);
    BiasCorrectionChain<Scalar> chain = chain_at_split;
    int index = index_at_split;
    for (std::size_t i = split; i < n; ++i) ws.chains[obs[i].chain].attitude_total_second += column(i, chain, index);
  };
  if (split < n) {
    parts(totals_first, totals_second);
    for (RefineChain<Scalar>& c : ws.chains) c.attitude_total += c.attitude_total_second;
  } else {
    totals_first();
  }
  auto sum_b = [&](std::size_t from, std::size_t to, BiasCorrectionChain<Scalar> chain, int index, Cols before) {
    RefineMatrix<Scalar> B = RefineMatrix<Scalar>::Zero();
    for (std::size_t i = from; i < to; ++i) {
      const bool first = is_first(i);
      if (first) before.setZero();  // Σ over the chain's samples before i
      const Cols M = ws.chains[obs[i].chain].attitude_total - before;
      if (!first) refine_detail::add_scaled_gram(B, M, static_cast<Scalar>(obs[i].t - obs[i - 1].t), gram_size);
      before += column(i, chain, index);
    }
    return B;
  };
  RefineMatrix<Scalar> B, B_second = RefineMatrix<Scalar>::Zero();
  auto b_first = [&] { B = sum_b(0, split, BiasCorrectionChain<Scalar>(db, ds, par.gyro_shape), -1, Cols::Zero()); };
  auto b_second = [&] { B_second = sum_b(split, n, chain_at_split, index_at_split, before_split); };
  if (split < n) {
    parts(b_first, b_second);
    B += B_second;
  } else {
    b_first();
  }
  return B;
}

/// The weakest direction of an information matrix (correlation-normalised): the parameter it
/// loads most (RefineIndex), and the condition number.
template <typename Scalar> struct WeakestDirection {
  int parameter = 0;
  Scalar condition = 0;
};
template <typename Scalar> WeakestDirection<Scalar> refine_weakest_direction(const RefineMatrix<Scalar>& info) {
  const Scalar tiny = std::is_same<Scalar, float>::value ? Scalar(1e-30) : Scalar(1e-300);
  const RefineVector<Scalar> d = info.diagonal().cwiseMax(tiny).cwiseSqrt().cwiseInverse();
  const RefineMatrix<Scalar> corr = d.asDiagonal() * info * d.asDiagonal();
  const SymmetricEigen<Scalar, kRefSize> eig = symmetric_eigen<Scalar, kRefSize>(corr);
  WeakestDirection<Scalar> w;
  eig.vectors.col(0).cwiseAbs().maxCoeff(&w.parameter);
  w.condition = eig.values(kRefSize - 1) / std::max(eig.values(0), tiny);
  return w;
}

// Compiled once for builds that define IRONCAL_CORE_INSTANCES (src/pipeline/filter_instances_*.cpp):
// the stages' steps in double and float, the result's diagnostics in double (float users
// instantiate them from this header). Functions templated on the sample type are instantiated
// where they are used.
#define IRONCAL_REFINE_SOLVER_INSTANCES(EXTERN, Scalar)                                                          \
  EXTERN template Scalar robust_axis_variance<Scalar>(Span<Scalar>);                                             \
  EXTERN template void refine_add_priors<Scalar>(const RefinePriors<Scalar>&, const RefineEstimate<Scalar>&,     \
                                                 NormalEquations<Scalar, kRefSize>&);                            \
  EXTERN template Scalar refine_update_gate<Scalar>(const RefineWorkspace<Scalar>&, const RefineParams<Scalar>&, \
                                                    RefineEstimate<Scalar>&);
#define IRONCAL_REFINE_DIAGNOSTIC_INSTANCES(EXTERN, Scalar)                                                \
  EXTERN template Scalar refine_correlation_inflation<Scalar>(Span<const Vec3<Scalar>>, Span<const char>); \
  EXTERN template WeakestDirection<Scalar> refine_weakest_direction<Scalar>(const RefineMatrix<Scalar>&);
#ifdef IRONCAL_CORE_INSTANCES
IRONCAL_REFINE_SOLVER_INSTANCES(extern, double)
IRONCAL_REFINE_SOLVER_INSTANCES(extern, float)
IRONCAL_REFINE_DIAGNOSTIC_INSTANCES(extern, double)
#endif

}  // namespace ironcal
