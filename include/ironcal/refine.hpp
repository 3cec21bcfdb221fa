// Batch refinement of the paper's measurement model (eq. 14) over all samples, and the closed-form
// global initialisation that needs no guess of the initial heading or the inclination.
//
// Residual of one sample (the model of eq. 12 written without the division by tan θ, so that it
// holds at any inclination, zero included):
//   r = R_ψ0 · Exp(g·δs) · Exp(−G·δb) · R_b2t · Exp(−τ·ω) · S·φ − m0·[0, 1, −tan θ]ᵀ
// with parameters p = [S (12, eq. 4), ψ0, tan θ, δb (gyro bias correction, rad/s), τ (the
// magnetometer's time offset, s), δs (a common gyro scale correction: the rate is (1 + δs)·ω)],
// G and g the strapdown's bias and scale sensitivities (strapdown.hpp) and ω the body rate: a
// sample stamped t was measured at t − τ, where the attitude is R_b2t·Exp(−τ·ω).
// Gauss–Newton iterates on Σ rᵀr/σ²: each pass streams the samples once and accumulates JᵀJ
// (19×19, from its Kronecker structure) and Jᵀr; nothing grows with the log.
//
// Global initialisation (docs/derivation.md, "closed form"): for a fixed field direction
// e = R_ψ0ᵀ·[0, 1, −tan θ]ᵀ = [−sin ψ0, cos ψ0, −tan θ]ᵀ the best S is linear least squares, and
// the remaining cost is a quadratic form eᵀ M e with M = N·I − Q, Q_ij = tr(B_i Φ⁻¹ B_jᵀ),
// Φ = Σ φφᵀ, B_i = Σ (row i of R_b2t)ᵀ φᵀ. Minimising it over tan θ (free) and the unit horizontal
// part of e is a 2×2 eigenproblem: the global minimum of the attitude-fixed problem, from any start.
#pragma once

#include "ironcal/distortion.hpp"
#include "ironcal/strapdown.hpp"
#include "ironcal/symmetric_eigen.hpp"

#include <Eigen/Cholesky>

namespace ironcal {

/// Named indices of the refinement's parameter vector.
enum RefineIndex : int {
  kRefHeading0 = 12, kRefTanIncl = 13, kRefGyroBias = 14, kRefTimeOffset = 17, kRefGyroScale = 18, kRefGyroShape = 19,
  kRefSize = 24
};
/// The gyro rate correction's coefficients (GyroCorrection, strapdown.hpp): δs, then its shape.
constexpr int kRefGyroCorrection = 6;
/// The parameters a residual's degrees of freedom count: all but the gyro's shape, which only
/// --gyro-matrix frees (5 in 3N ≥ 10⁴ residuals when it does).
constexpr int kRefCounted = kRefSize - (kRefGyroCorrection - 1);
static_assert(kRefCounted == kRefGyroShape, "the gyro's shape comes last, so skipping it skips the tail");
/// The parameters after S (ψ0, tan θ, δb, τ, δs, the gyro's shape): the dense part of J.
constexpr int kRefRest = kRefSize - 12;

template <typename Scalar> using RefineVector = Eigen::Matrix<Scalar, kRefSize, 1>;
template <typename Scalar> using RefineMatrix = Eigen::Matrix<Scalar, kRefSize, kRefSize>;
template <typename Scalar> using RefineJacobian = Eigen::Matrix<Scalar, 3, kRefSize>;

/// One sample's residual and the non-trivial parts of its Jacobian J = [A ⊗ φᵀ | J_rest]
/// (J_rest: the columns of ψ0, tan θ, δb, τ and the gyro correction e;
/// A = R_ψ0·Exp(g·e)·Exp(−G·δb)·R_b2t·Exp(−τ·ω)).
template <typename Scalar> struct RefineLinearization {
  Vec3<Scalar> r;
  Mat3<Scalar> A;
  Vec4<Scalar> phi;
  Eigen::Matrix<Scalar, 3, kRefRest> J_rest;
  bool shape = true;  ///< J_rest's columns of the gyro's shape are set (RefineModel::gyro_shape)
};

/// What the residual needs from p, computed once per pass instead of once per sample.
template <typename Scalar> struct RefineModel {
  Mat34<Scalar> S;
  Mat3<Scalar> Rpsi;
  Vec3<Scalar> field;  ///< m0·[0, 1, −tan θ]ᵀ
  Vec3<Scalar> db;     ///< δb
  GyroCorrection<Scalar> ds = GyroCorrection<Scalar>::Zero();  ///< e (δs and the shape)
  Scalar m0 = 0;
  Scalar tau = 0;      ///< τ, s
  /// The columns of the gyro's shape e₁…e₅ are computed (else zero, and RefineNormalEquations
  /// skips them: held by their priors, they cost the pass nothing).
  bool gyro_shape = true;
  RefineModel() = default;
  RefineModel(const RefineVector<Scalar>& p, Scalar m0_)
      : S(s_from_state<Scalar>(p)), Rpsi(heading_rotation(p(kRefHeading0))),
        field(0, m0_, -m0_ * p(kRefTanIncl)), db(p.template segment<3>(kRefGyroBias)),
        ds(p.template segment<kRefGyroCorrection>(kRefGyroScale)), m0(m0_),
        tau(p(kRefTimeOffset)) {}
};

/// Linearises the model (header). A non-zero δb rotates the attitude by Exp(−G·δb), the one-step
/// first-order model of a bias change; for large G·δb chain the attitude instead
/// (BiasCorrectionChain, strapdown.hpp) and linearise at δb = 0, as the app does. `omega` is the
/// body rate at the sample (rad/s): the field turns in the body as dm/dt = −ω × m, so the τ
/// column is −A·(ω × S·φ); without it τ is not observed (its prior holds it). `scale_sensitivity`
/// is g (BiasCorrectionChain, 3×6): zero leaves e unobserved (its prior holds it).
template <typename Scalar>
RefineLinearization<Scalar> refine_linearize(const RefineModel<Scalar>& model, const Mat3<Scalar>& R_b2t,
                                             const Mat3<Scalar>& bias_sensitivity, const Vec3<Scalar>& m_raw,
                                             const Vec3<Scalar>& omega = Vec3<Scalar>::Zero(),
                                             const Mat3x6<Scalar>& scale_sensitivity = Mat3x6<Scalar>::Zero()) {
  RefineLinearization<Scalar> out;
  Mat3<Scalar> R = R_b2t;
  if (model.db.squaredNorm() > 0) R = quat_exp<Scalar>(-(bias_sensitivity * model.db)).toRotationMatrix() * R_b2t;
  if (model.ds.squaredNorm() > 0) R = quat_exp<Scalar>(scale_sensitivity * model.ds).toRotationMatrix() * R;
  if (model.tau != 0) R = R * quat_exp<Scalar>(-model.tau * omega).toRotationMatrix();
  out.phi = regressor(m_raw);
  const Vec3<Scalar> Sphi = model.S * out.phi;
  const Vec3<Scalar> v = R * Sphi;
  const Vec3<Scalar> w = model.Rpsi * v;
  out.r = w - model.field;
  out.A = model.Rpsi * R;
  out.J_rest.col(0) = Vec3<Scalar>(w.y(), -w.x(), 0);
  out.J_rest.col(1) = Vec3<Scalar>(0, 0, model.m0);
  // Exact at δb = 0; for small G·δb the Gauss–Newton step needs no more.
  out.J_rest.template block<3, 3>(0, kRefGyroBias - 12) = model.Rpsi * skew(v) * bias_sensitivity;
  // Exp(−τω) and [ω]× commute: exact at any τ.
  out.J_rest.col(kRefTimeOffset - 12) = -(out.A * omega.cross(Sphi));
  if (model.gyro_shape) {
    out.J_rest.template middleCols<kRefGyroCorrection>(kRefGyroScale - 12) = -(model.Rpsi * skew(v) * scale_sensitivity);
  } else {  // only δs's column: the shape's are held by their priors
    out.J_rest.col(kRefGyroScale - 12) = -(model.Rpsi * skew(v) * scale_sensitivity.col(0));
    out.J_rest.template rightCols<kRefGyroCorrection - 1>().setZero();
  }
  out.shape = model.gyro_shape;
  return out;
}

/// Residual r of one sample (header) and optionally its full Jacobian J_r_wrt_p (3×24).
template <typename Scalar>
Vec3<Scalar> refine_residual(const RefineVector<Scalar>& p, Scalar m0, const Mat3<Scalar>& R_b2t,
                             const Mat3<Scalar>& bias_sensitivity, const Vec3<Scalar>& m_raw,
                             RefineJacobian<Scalar>* J_r_wrt_p = nullptr,
                             const Vec3<Scalar>& omega = Vec3<Scalar>::Zero(),
                             const Mat3x6<Scalar>& scale_sensitivity = Mat3x6<Scalar>::Zero()) {
  const RefineLinearization<Scalar> lin =
      refine_linearize(RefineModel<Scalar>(p, m0), R_b2t, bias_sensitivity, m_raw, omega, scale_sensitivity);
  if (J_r_wrt_p) {
    RefineJacobian<Scalar>& J = *J_r_wrt_p;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) J.template block<1, 4>(i, 4 * j) = lin.A(i, j) * lin.phi.transpose();
    J.template rightCols<kRefRest>() = lin.J_rest;
  }
  return lin.r;
}

/// Normal equations of the refinement from the structure of J. A is a rotation, so JᵀJ's
/// 12×12 block is Σ (AᵀA) ⊗ φφᵀ = I₃ ⊗ Σφφᵀ, its S×rest block Σ φ ⊗ (Aᵀ·J_rest) and Jᵀr's S part
/// Σ φ ⊗ (Aᵀr): about 200 multiply-adds a sample instead of the ~510 of a dense 18×18 rank-3
/// update (docs/performance.md). Memory is constant: one streaming pass per iteration.
template <typename Scalar> struct RefineNormalEquations {
  Eigen::Matrix<Scalar, 4, 4> Phi = Eigen::Matrix<Scalar, 4, 4>::Zero();      ///< Σ w φφᵀ
  Eigen::Matrix<Scalar, 12, kRefRest> C = Eigen::Matrix<Scalar, 12, kRefRest>::Zero();  ///< S × rest
  Eigen::Matrix<Scalar, kRefRest, kRefRest> E = Eigen::Matrix<Scalar, kRefRest, kRefRest>::Zero();  ///< rest × rest
  RefineVector<Scalar> Jtr = RefineVector<Scalar>::Zero();
  Scalar cost = 0;  ///< Σ weight·|r|² (+ priors)
  long samples = 0;

  void add(const RefineLinearization<Scalar>& lin, Scalar weight) {
    if (!lin.shape) return add_columns<kRefRest - (kRefGyroCorrection - 1)>(lin, weight);
    add_columns<kRefRest>(lin, weight);
  }
  /// The sums over J_rest's first K columns (the others are zero).
  template <int K> void add_columns(const RefineLinearization<Scalar>& lin, Scalar weight) {
    const auto J = lin.J_rest.template leftCols<K>();
    const Eigen::Matrix<Scalar, 3, K> AtJ = lin.A.transpose() * J;
    const Vec3<Scalar> Atr = lin.A.transpose() * lin.r;
    const Vec4<Scalar> wphi = weight * lin.phi;
    Phi.noalias() += wphi * lin.phi.transpose();
    for (int j = 0; j < 3; ++j) {
      C.template block<4, K>(4 * j, 0).noalias() += wphi * AtJ.row(j);
      Jtr.template segment<4>(4 * j) += wphi * Atr(j);
    }
    E.template topLeftCorner<K, K>().noalias() += (weight * J.transpose()).lazyProduct(J);
    Jtr.template segment<K>(12).noalias() += weight * (J.transpose() * lin.r);
    cost += weight * lin.r.squaredNorm();
    ++samples;
  }
  /// Adds the sums of another part of the samples (parts accumulated in parallel).
  void merge(const RefineNormalEquations& o) {
    Phi += o.Phi, C += o.C, E += o.E, Jtr += o.Jtr;
    cost += o.cost;
    samples += o.samples;
  }
  /// A Gaussian prior on parameter i ≥ 12 (a prior on one entry of S would break I₃ ⊗ Σφφᵀ).
  void add_prior(int i, Scalar residual, Scalar sigma) {
    eigen_assert(i >= 12 && i < kRefSize);
    const Scalar w = Scalar(1) / (sigma * sigma);
    E(i - 12, i - 12) += w;
    Jtr(i) += w * residual;
    cost += w * residual * residual;
  }
  RefineMatrix<Scalar> information() const {
    RefineMatrix<Scalar> H;
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b)
        H.template block<4, 4>(4 * a, 4 * b) = a == b ? Phi : Eigen::Matrix<Scalar, 4, 4>::Zero();
    H.template topRightCorner<12, kRefRest>() = C;
    H.template bottomLeftCorner<kRefRest, 12>() = C.transpose();
    H.template bottomRightCorner<kRefRest, kRefRest>() = E;
    return H;
  }
};

/// Streaming normal equations Σ Jᵀ W J, Σ Jᵀ W r, Σ rᵀ W r of a least-squares problem.
template <typename Scalar, int N> struct NormalEquations {
  Eigen::Matrix<Scalar, N, N> JtJ = Eigen::Matrix<Scalar, N, N>::Zero();
  Eigen::Matrix<Scalar, N, 1> Jtr = Eigen::Matrix<Scalar, N, 1>::Zero();
  Scalar cost = 0;  ///< Σ weight·|r|²
  long samples = 0;

  void add(const Eigen::Matrix<Scalar, 3, N>& J, const Vec3<Scalar>& r, Scalar weight) {
    JtJ.template selfadjointView<Eigen::Upper>().rankUpdate(J.transpose(), weight);
    Jtr.noalias() += weight * (J.transpose() * r);
    cost += weight * r.squaredNorm();
    ++samples;
  }
  /// A Gaussian prior on parameter i: (p_i − mean)/sigma as one more residual.
  void add_prior(int i, Scalar residual, Scalar sigma) {
    const Scalar w = Scalar(1) / (sigma * sigma);
    JtJ(i, i) += w;
    Jtr(i) += w * residual;
    cost += w * residual * residual;
  }
  /// The full symmetric information matrix.
  Eigen::Matrix<Scalar, N, N> information() const {
    return JtJ.template selfadjointView<Eigen::Upper>();
  }
};

/// Solves (JᵀJ + λ·diag(JᵀJ)) δ = −Jᵀr with Jacobi scaling (Levenberg–Marquardt step; λ = 0 is
/// Gauss–Newton). Returns false when the scaled system is not positive definite.
template <typename Scalar, int N, typename Normal>
bool solve_normal_step(const Normal& ne, Scalar lambda, Eigen::Matrix<Scalar, N, 1>& step) {
  const Eigen::Matrix<Scalar, N, N> H = ne.information();
  Eigen::Matrix<Scalar, N, 1> d = H.diagonal().cwiseMax(Scalar(1e-30)).cwiseSqrt().cwiseInverse();
  Eigen::Matrix<Scalar, N, N> Hs = d.asDiagonal() * H * d.asDiagonal();
  Hs.diagonal().array() += lambda;
  const Eigen::LLT<Eigen::Matrix<Scalar, N, N>> llt(Hs);
  if (llt.info() != Eigen::Success) return false;
  step = -(d.asDiagonal() * llt.solve(d.asDiagonal() * ne.Jtr));
  return step.allFinite();
}

/// The closed-form global initialisation (header). One sample in at a time.
template <typename Scalar = double> struct GlobalInitAccumulator {
  Eigen::Matrix<Scalar, 4, 4> Phi = Eigen::Matrix<Scalar, 4, 4>::Zero();  ///< Σ φφᵀ
  Mat34<Scalar> B[3] = {Mat34<Scalar>::Zero(), Mat34<Scalar>::Zero(), Mat34<Scalar>::Zero()};
  long samples = 0;

  void add(const Mat3<Scalar>& R_b2t, const Vec3<Scalar>& m_raw) {
    const Vec4<Scalar> phi = regressor(m_raw);
    Phi.noalias() += phi * phi.transpose();
    for (int i = 0; i < 3; ++i) B[i].noalias() += R_b2t.row(i).transpose() * phi.transpose();
    ++samples;
  }
};

template <typename Scalar = double> struct GlobalInitResult {
  bool ok = false;
  Mat34<Scalar> S = Mat34<Scalar>::Zero();
  Scalar heading0 = 0;     ///< rad
  Scalar tan_incl = 0;
  Scalar rms = 0;          ///< RMS residual per axis at the optimum, log units
  /// How well the data pin the vertical (M₃₃/N) and the heading (eigenvalue gap of the 2×2
  /// problem /N), both relative to m0²·N; near 0 means "not observable".
  Scalar vertical_observability = 0, heading_observability = 0;
};

template <typename Scalar>
GlobalInitResult<Scalar> solve_global_init(const GlobalInitAccumulator<Scalar>& acc, Scalar m0) {
  GlobalInitResult<Scalar> out;
  const Scalar n = Scalar(acc.samples);
  if (acc.samples < 12) return out;
  const Eigen::LDLT<Eigen::Matrix<Scalar, 4, 4>> phi_solve(acc.Phi);
  if (phi_solve.info() != Eigen::Success || !(phi_solve.vectorD().minCoeff() > 0)) return out;
  Mat34<Scalar> BPinv[3];
  for (int i = 0; i < 3; ++i) BPinv[i] = phi_solve.solve(acc.B[i].transpose()).transpose();
  Mat3<Scalar> M;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) M(i, j) = (i == j ? n : Scalar(0)) - (BPinv[i].cwiseProduct(acc.B[j])).sum();
  M = Scalar(0.5) * (M + M.transpose()).eval();
  out.vertical_observability = M(2, 2) / n;
  if (!(M(2, 2) > Scalar(1e-9) * n)) return out;
  const Eigen::Matrix<Scalar, 2, 2> Mh =
      M.template topLeftCorner<2, 2>() - M.template topRightCorner<2, 1>() * M.template bottomLeftCorner<1, 2>() / M(2, 2);
  const SymmetricEigen<Scalar, 2> eig = symmetric_eigen<Scalar, 2>(Mh);
  out.heading_observability = (eig.values(1) - eig.values(0)) / n;
  Vec3<Scalar> e;
  e.template head<2>() = eig.vectors.col(0).normalized();
  e(2) = -(M(2, 0) * e(0) + M(2, 1) * e(1)) / M(2, 2);
  Mat34<Scalar> Y = m0 * (e(0) * BPinv[0] + e(1) * BPinv[1] + e(2) * BPinv[2]);
  if (Y.template rightCols<3>().determinant() < 0) {  // ±e fit equally; k must keep the axes' handedness
    e = -e;
    Y = -Y;
  }
  out.S = Y;
  out.heading0 = std::atan2(-e(0), e(1));
  out.tan_incl = -e(2);
  out.rms = m0 * std::sqrt(std::max(Scalar(0), e.dot(M * e)) / (Scalar(3) * n));
  out.ok = out.S.allFinite();
  return out;
}

// Compiled once for builds that define IRONCAL_CORE_INSTANCES (src/pipeline/filter_instances_*.cpp):
// the solver's step in double and float, the closed-form start in double, the scalar the
// application runs it in (float users instantiate it from this header).
#define IRONCAL_REFINE_STEP_INSTANCES(EXTERN, Scalar)                                          \
  EXTERN template bool solve_normal_step<Scalar, kRefSize, NormalEquations<Scalar, kRefSize>>( \
      const NormalEquations<Scalar, kRefSize>&, Scalar, RefineVector<Scalar>&);
#define IRONCAL_GLOBAL_INIT_INSTANCES(EXTERN, Scalar) \
  EXTERN template GlobalInitResult<Scalar> solve_global_init<Scalar>(const GlobalInitAccumulator<Scalar>&, Scalar);
#ifdef IRONCAL_CORE_INSTANCES
IRONCAL_REFINE_STEP_INSTANCES(extern, double)
IRONCAL_REFINE_STEP_INSTANCES(extern, float)
IRONCAL_GLOBAL_INIT_INSTANCES(extern, double)
#endif

}  // namespace ironcal
