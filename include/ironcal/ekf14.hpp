// The paper's 14-state extended Kalman filter (section IV, eqs. 11–22).
//
// State X = [s11 … s34, ψ0, tan θ_incl] (eq. 13), constant (eqs. 18, 21).
// Measurement (eq. 14): Z = [0, m0, −m0]ᵀ = h(X) + V with (eqs. 12, 15–17)
//   w = R_ψ0 · R_b2t · S·φ,   h = [w1, w2, w3 / tan θ]ᵀ,
// where R_b2t is the strapdown attitude integrated from heading 0 and ψ0 the true initial
// heading (conventions.hpp explains the sign against the paper's eq. 12).
// The Jacobian, which the paper omits, is derived in docs/derivation.md:
//   ∂h/∂S_row j = D·A(:, j)·φᵀ with A = R_ψ0·R_b2t, D = diag(1, 1, 1/tan θ)
//   ∂h/∂ψ0      = [w2, −w1, 0]ᵀ
//   ∂h/∂tan θ   = [0, 0, −w3 / tan²θ]ᵀ
//
// Update (eqs. 19–22), one vector update for the three components. The 12 S columns of H are
// M ⊗ φᵀ (M = D·A), so P·Hᵀ is P's three 4-column blocks times φ, mixed by M: the dense H is
// never formed. P's eigenvalues span ≈1e9 (prior ≈1, σ²/N ≈1e-9), which double holds and float
// does not (docs/derivation.md), so the representation depends on Scalar:
//   double: P itself, P −= V·Vᵀ with V = P·Hᵀ·C⁻ᵀ, C·Cᵀ = H·P·Hᵀ + R (exactly symmetric);
//   float:  a square root W (16×14), P = Wᵀ·W, with the block form of Potter's update (Andrews):
//           W −= F·(C + σI)⁻ᵀ·C⁻¹·Fᵀ·W, F = W·Hᵀ (P positive semi-definite by construction).
//           Two zero rows pad W's columns to 16 floats, four whole SIMD registers, where 14
//           leave Eigen a scalar remainder.
#pragma once

#include "ironcal/distortion.hpp"
#include "ironcal/filter_common.hpp"

#include <limits>
#include <type_traits>

namespace ironcal {

/// Named indices of the EKF state (eq. 13).
enum Ekf14Index : int { kS11 = 0, kHeading0 = 12, kTanIncl = 13, kEkf14Size = 14 };

template <typename Scalar> using Ekf14Vector = Eigen::Matrix<Scalar, 14, 1>;
template <typename Scalar> using Ekf14Matrix = Eigen::Matrix<Scalar, 14, 14>;
template <typename Scalar> using Ekf14Jacobian = Eigen::Matrix<Scalar, 3, 14>;

/// Tuning of the 14-state EKF. Field quantities are in log units.
template <typename Scalar = double> struct Ekf14Params {
  Scalar horizontal_field = Scalar(1);       ///< m0 of eq. (14)
  Scalar measurement_sigma = Scalar(0.001);  ///< σ of V, log units; the paper's 1 mGauss
  Scalar prior_sigma_offset = Scalar(1);     ///< 1-σ prior on S's first column, log units
  Scalar prior_sigma_gain = Scalar(1);       ///< 1-σ prior on S's 3×3 block (dimensionless)
  Scalar prior_sigma_heading0 = Scalar(0.35);   ///< rad (20°)
  Scalar prior_sigma_tan_incl = Scalar(0.3);    ///< of tan θ (≈ 5° at 57°, more at high dip)
  Scalar gate_chi2 = Scalar(0);              ///< χ²(3) innovation gate; 0 = off (the paper)
};

/// True when Scalar has the digits to carry P itself (P's eigenvalues span ≈1e9: double does,
/// float does not); otherwise Ekf14State carries a square root of P.
template <typename Scalar> constexpr bool ekf14_covariance_form() { return std::numeric_limits<Scalar>::digits > 40; }

/// What Ekf14State carries for the covariance: P (14×14), or W (16×14) with P = Wᵀ·W.
template <typename Scalar>
using Ekf14Factor = std::conditional_t<ekf14_covariance_form<Scalar>(), Eigen::Matrix<Scalar, 14, 14>,
                                       Eigen::Matrix<Scalar, 16, 14>>;

/// Everything the EKF carries; copy it to save, assign it to restore.
template <typename Scalar = double> struct Ekf14State {
  Ekf14Vector<Scalar> x;
  Ekf14Factor<Scalar> C;  ///< P, or W with P = Wᵀ·W; read it with ekf14_covariance
  UpdateCounters counters;
};

/// The covariance P of a state.
template <typename Scalar> Ekf14Matrix<Scalar> ekf14_covariance(const Ekf14State<Scalar>& s) {
  if constexpr (ekf14_covariance_form<Scalar>()) return s.C;
  else return s.C.transpose() * s.C;
}

/// Sets the covariance of a state to P (e.g. a prior with correlations); false, state unchanged,
/// unless P is symmetric positive definite.
template <typename Scalar> bool ekf14_set_covariance(Ekf14State<Scalar>& s, const Ekf14Matrix<Scalar>& P) {
  const Eigen::LLT<Ekf14Matrix<Scalar>> llt(P);
  if (llt.info() != Eigen::Success || !P.allFinite() || !P.isApprox(P.transpose())) return false;
  if constexpr (ekf14_covariance_form<Scalar>()) s.C = (Scalar(0.5) * (P + P.transpose())).eval();
  else {
    s.C.setZero();
    s.C.template topRows<14>() = llt.matrixU();  // P = Uᵀ·U
  }
  return true;
}

/// X0 of section V.A: S0 (the paper: [0 | I]), the guessed ψ0 and θ (radians).
template <typename Scalar>
Ekf14State<Scalar> ekf14_init(const Ekf14Params<Scalar>& p, Scalar heading0, Scalar inclination,
                              const Mat34<Scalar>& S0 = identity_calibration<Scalar>()) {
  Ekf14State<Scalar> s;
  s.x.template head<12>() = s_to_state<Scalar>(S0);
  s.x(kHeading0) = heading0;
  s.x(kTanIncl) = std::tan(inclination);
  Ekf14Vector<Scalar> sd;  // prior standard deviations
  for (int r = 0; r < 3; ++r) sd.template segment<4>(4 * r) << p.prior_sigma_offset, p.prior_sigma_gain,
      p.prior_sigma_gain, p.prior_sigma_gain;
  sd(kHeading0) = p.prior_sigma_heading0;
  sd(kTanIncl) = p.prior_sigma_tan_incl;
  if constexpr (ekf14_covariance_form<Scalar>()) s.C = sd.cwiseAbs2().asDiagonal();
  else {
    s.C.setZero();
    s.C.template topRows<14>() = sd.asDiagonal();
  }
  return s;
}

/// h(X) of eqs. (15)–(17) and the pieces of its Jacobian: H = [M ⊗ φᵀ, dh_dheading0, dh_dtan_incl].
template <typename Scalar> struct Ekf14Linearization {
  Vec3<Scalar> h;
  Mat3<Scalar> M;   ///< D·A, D = diag(1, 1, 1/tan θ), A = R_ψ0·R_b2t
  Vec4<Scalar> phi;
  Vec3<Scalar> dh_dheading0, dh_dtan_incl;
};

template <typename Scalar>
Ekf14Linearization<Scalar> ekf14_linearize(const Ekf14Vector<Scalar>& x, const Mat3<Scalar>& R_b2t,
                                           const Vec3<Scalar>& m_raw) {
  Ekf14Linearization<Scalar> lin;
  lin.phi = regressor(m_raw);
  const Mat34<Scalar> S = s_from_state<Scalar>(x);
  const Mat3<Scalar> A = heading_rotation(x(kHeading0)) * R_b2t;
  const Vec3<Scalar> w = A * (S * lin.phi);
  const Scalar t = x(kTanIncl);
  lin.h = Vec3<Scalar>(w.x(), w.y(), w.z() / t);
  lin.M = A;
  lin.M.row(2) *= Scalar(1) / t;
  lin.dh_dheading0 = Vec3<Scalar>(w.y(), -w.x(), 0);
  lin.dh_dtan_incl = Vec3<Scalar>(0, 0, -w.z() / (t * t));
  return lin;
}

/// The dense 3×14 Jacobian of a linearisation.
template <typename Scalar> Ekf14Jacobian<Scalar> ekf14_jacobian(const Ekf14Linearization<Scalar>& lin) {
  Ekf14Jacobian<Scalar> J;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) J.template block<1, 4>(i, 4 * j) = lin.M(i, j) * lin.phi.transpose();
  J.col(kHeading0) = lin.dh_dheading0;
  J.col(kTanIncl) = lin.dh_dtan_incl;
  return J;
}

/// h(X) at strapdown attitude R_b2t for raw sample m_raw, and optionally its Jacobian J_h_wrt_x.
template <typename Scalar>
Vec3<Scalar> ekf14_measurement(const Ekf14Vector<Scalar>& x, const Mat3<Scalar>& R_b2t, const Vec3<Scalar>& m_raw,
                               Ekf14Jacobian<Scalar>* J_h_wrt_x = nullptr) {
  const Ekf14Linearization<Scalar> lin = ekf14_linearize<Scalar>(x, R_b2t, m_raw);
  if (J_h_wrt_x) *J_h_wrt_x = ekf14_jacobian(lin);
  return lin.h;
}

/// The constant measurement Z of eq. (14).
template <typename Scalar> Vec3<Scalar> ekf14_z(const Ekf14Params<Scalar>& p) {
  return Vec3<Scalar>(0, p.horizontal_field, -p.horizontal_field);
}

/// The update of eqs. (19)–(22) for one linearisation, R = σ²I₃. `gate_chi2` > 0 refuses
/// innovations with νᵀ(HPHᵀ+R)⁻¹ν above it (3 degrees of freedom).
template <typename Scalar>
UpdateStatus ekf14_update(Ekf14State<Scalar>& s, const Ekf14Linearization<Scalar>& lin, const Vec3<Scalar>& innovation,
                          Scalar sigma, Scalar gate_chi2, Scalar* nis_out = nullptr) {
  using Mat14x3 = Eigen::Matrix<Scalar, 14, 3>;
  constexpr bool kCovariance = ekf14_covariance_form<Scalar>();
  if (!innovation.allFinite() || !lin.M.allFinite() || !lin.phi.allFinite() || !lin.dh_dheading0.allFinite() ||
      !lin.dh_dtan_incl.allFinite())
    return UpdateStatus::NonFiniteInput;
  const Scalar r = sigma * sigma;
  if (!(r > 0)) return UpdateStatus::RefusedInnovation;
  // X·Hᵀ for X = P or X = W: column i is Σ_j M(i,j)·(X's column block j)·φ plus the ψ0 and tan θ
  // columns (dh/dψ0 = [w2, −w1, 0], dh/dtan θ = [0, 0, ·]: their zeros skipped).
  const auto times_Ht = [&lin](const auto& X) {
    using XHtType = Eigen::Matrix<Scalar, std::decay_t<decltype(X)>::RowsAtCompileTime, 3>;
    XHtType G;
    for (int j = 0; j < 3; ++j) G.col(j).noalias() = X.template middleCols<4>(4 * j).lazyProduct(lin.phi);
    XHtType XHt;
    XHt.noalias() = G.lazyProduct(lin.M.transpose());
    XHt.col(0) += lin.dh_dheading0(0) * X.col(kHeading0);
    XHt.col(1) += lin.dh_dheading0(1) * X.col(kHeading0);
    XHt.col(2) += lin.dh_dtan_incl(2) * X.col(kTanIncl);
    return XHt;
  };
  Mat14x3 U;                          // P·Hᵀ
  Eigen::Matrix<Scalar, 16, 3> F;     // W·Hᵀ (square-root form)
  Mat3<Scalar> Sinn;
  if constexpr (kCovariance) {
    U = times_Ht(s.C);
    // H·U, the same structure applied to U's rows.
    Mat3<Scalar> E;
    for (int j = 0; j < 3; ++j) E.row(j).noalias() = lin.phi.transpose() * U.template middleRows<4>(4 * j);
    Sinn.noalias() = lin.M * E;
    Sinn.row(0) += lin.dh_dheading0(0) * U.row(kHeading0);
    Sinn.row(1) += lin.dh_dheading0(1) * U.row(kHeading0);
    Sinn.row(2) += lin.dh_dtan_incl(2) * U.row(kTanIncl);
  } else {
    F = times_Ht(s.C);
    Sinn.noalias() = F.transpose().lazyProduct(F);
    U.noalias() = s.C.transpose().lazyProduct(F);
  }
  Sinn.diagonal().array() += r;
  // C·Cᵀ = H·P·Hᵀ + R (eq. 20), from the lower triangle; refused unless positive definite.
  const Scalar c00 = std::sqrt(Sinn(0, 0));
  const Scalar c10 = Sinn(1, 0) / c00, c20 = Sinn(2, 0) / c00;
  const Scalar c11 = std::sqrt(Sinn(1, 1) - c10 * c10);
  const Scalar c21 = (Sinn(2, 1) - c20 * c10) / c11;
  const Scalar c22 = std::sqrt(Sinn(2, 2) - c20 * c20 - c21 * c21);
  if (!(c00 > 0) || !(c11 > 0) || !(c22 > 0) || !std::isfinite(c10 + c20 + c21 + c22))
    return UpdateStatus::RefusedInnovation;
  Vec3<Scalar> y;  // C⁻¹·ν
  y(0) = innovation(0) / c00;
  y(1) = (innovation(1) - c10 * y(0)) / c11;
  y(2) = (innovation(2) - c20 * y(0) - c21 * y(1)) / c22;
  const Scalar nis = y.squaredNorm();
  if (nis_out) *nis_out = nis;
  if (!std::isfinite(nis)) return UpdateStatus::RefusedInnovation;
  if (gate_chi2 > 0 && nis > gate_chi2) return UpdateStatus::Gated;
  // V = U·C⁻ᵀ: K·ν = V·y (eq. 21) and K·H·P = V·Vᵀ (eq. 22).
  Mat14x3 V;
  V.col(0) = U.col(0) / c00;
  V.col(1) = (U.col(1) - c10 * V.col(0)) / c11;
  V.col(2) = (U.col(2) - c20 * V.col(0) - c21 * V.col(1)) / c22;
  s.x.noalias() += V * y;
  if constexpr (kCovariance) {
    // Entry (i,j) is P(i,j) − Σ_k V(i,k)·V(j,k) in the same order as (j,i): P stays symmetric.
    for (int j = 0; j < 14; ++j) s.C.col(j) -= V.col(0) * V(j, 0) + V.col(1) * V(j, 1) + V.col(2) * V(j, 2);
  } else {
    // Z = V·(C + σI)⁻¹ (lower triangular, solved from the last column), then W −= F·Zᵀ.
    const Scalar sg = std::sqrt(r);
    Mat14x3 Z;
    Z.col(2) = V.col(2) / (c22 + sg);
    Z.col(1) = (V.col(1) - c21 * Z.col(2)) / (c11 + sg);
    Z.col(0) = (V.col(0) - c10 * Z.col(1) - c20 * Z.col(2)) / (c00 + sg);
    s.C.noalias() -= F.lazyProduct(Z.transpose());  // lazy: Eigen would pick its blocked GEMM
  }
  return UpdateStatus::Updated;
}

/// One step, eqs. (18)–(22): identity prediction, then the update with one magnetometer sample
/// at strapdown attitude q_b2t.
template <typename Scalar>
UpdateStatus ekf14_step(Ekf14State<Scalar>& s, const Ekf14Params<Scalar>& p, const Quat<Scalar>& q_b2t,
                        const Vec3<Scalar>& m_raw, Scalar* nis_out = nullptr) {
  if (std::abs(s.x(kTanIncl)) < Scalar(1e-6)) {  // eq. (17) divides by tan θ
    s.counters.count(UpdateStatus::RefusedInnovation);
    return UpdateStatus::RefusedInnovation;
  }
  const Ekf14Linearization<Scalar> lin = ekf14_linearize<Scalar>(s.x, q_b2t.toRotationMatrix(), m_raw);
  const UpdateStatus st =
      ekf14_update<Scalar>(s, lin, ekf14_z(p) - lin.h, p.measurement_sigma, p.gate_chi2, nis_out);
  s.counters.count(st);
  return st;
}

template <typename Scalar> Mat34<Scalar> ekf14_calibration(const Ekf14State<Scalar>& s) {
  return s_from_state<Scalar>(s.x);
}

/// Inclination (rad) of an EKF state, from its tan θ.
template <typename Scalar> Scalar ekf14_inclination(const Ekf14State<Scalar>& s) {
  return std::atan(s.x(kTanIncl));
}

// Compiled once for builds that define IRONCAL_CORE_INSTANCES (src/pipeline/filter_instances_*.cpp).
#define IRONCAL_EKF14_INSTANCES(EXTERN, Scalar)                                                                  \
  EXTERN template bool ekf14_set_covariance<Scalar>(Ekf14State<Scalar>&, const Ekf14Matrix<Scalar>&);            \
  EXTERN template Ekf14State<Scalar> ekf14_init<Scalar>(const Ekf14Params<Scalar>&, Scalar, Scalar,              \
                                                        const Mat34<Scalar>&);                                   \
  EXTERN template UpdateStatus ekf14_update<Scalar>(Ekf14State<Scalar>&, const Ekf14Linearization<Scalar>&,      \
                                                    const Vec3<Scalar>&, Scalar, Scalar, Scalar*);               \
  EXTERN template UpdateStatus ekf14_step<Scalar>(Ekf14State<Scalar>&, const Ekf14Params<Scalar>&,               \
                                                  const Quat<Scalar>&, const Vec3<Scalar>&, Scalar*);
#ifdef IRONCAL_CORE_INSTANCES
IRONCAL_EKF14_INSTANCES(extern, double)
IRONCAL_EKF14_INSTANCES(extern, float)
#endif

}  // namespace ironcal
