// The paper's 12-state Kalman filter (section III, eqs. 4–10).
//
// State X = the 12 coefficients of S, row by row (eq. 4), constant (eq. 6, 9).
// Measurement (eq. 5): Z = m_b = R_t2b·m_t = H·X + V with H = I₃ ⊗ φᵀ, φ = [1, mx, my, mz]ᵀ.
// m_t needs the local inclination and the initial heading: this filter trusts both (Params),
// which is exactly its weakness when they are wrong (paper, cases 2 and 3).
//
// Structure: H = I₃ ⊗ φᵀ, isotropic noise and the same prior for each row of S keep
// P = I₃ ⊗ P₄ forever, so the filter is one 4×4 square-root recursive least squares shared by
// the three rows (X as 4×3, one gain for all three innovations): the same estimate as the
// 12-state update for about a tenth of the work (docs/performance.md). The general 12-state
// update (kalman_update<12>) is the tests' reference for it (test_core.cpp).
#pragma once

#include "ironcal/distortion.hpp"
#include "ironcal/filter_common.hpp"

namespace ironcal {

/// Tuning and the trusted field of the 12-state KF. Field quantities are in log units.
template <typename Scalar = double> struct Kf12Params {
  Scalar horizontal_field = Scalar(1);   ///< m0, the horizontal intensity S maps to
  Scalar inclination = Scalar(0);        ///< rad, positive down; trusted
  Scalar heading0 = Scalar(0);           ///< rad, true initial heading of the strapdown's frame; trusted
  Scalar measurement_sigma = Scalar(0.001);  ///< σ of V (eq. 5), log units; the paper's 1 mGauss
  Scalar prior_sigma_offset = Scalar(1);     ///< 1-σ of the prior on S's first column, log units
  Scalar prior_sigma_gain = Scalar(1);       ///< 1-σ of the prior on S's 3×3 block (dimensionless)
};

/// Everything the KF carries; copy it to save, assign it to restore.
template <typename Scalar = double> struct Kf12State {
  Eigen::Matrix<Scalar, 12, 1> x;  ///< eq. (4)
  Eigen::Matrix<Scalar, 4, 4> L4;  ///< the shared square root: P = I₃ ⊗ L4·L4ᵀ
  UpdateCounters counters;
};

/// The 12×12 square root of the covariance, P = L·Lᵀ.
template <typename Scalar> Eigen::Matrix<Scalar, 12, 12> kf12_sqrt_covariance(const Kf12State<Scalar>& s) {
  Eigen::Matrix<Scalar, 12, 12> L = Eigen::Matrix<Scalar, 12, 12>::Zero();
  for (int r = 0; r < 3; ++r) L.template block<4, 4>(4 * r, 4 * r) = s.L4;
  return L;
}

/// The field the strapdown frame sees: heading_rotation(ψ0)ᵀ·m_t (eq. 11 with known ψ0, θ).
template <typename Scalar> Vec3<Scalar> kf12_field_in_strapdown_frame(const Kf12Params<Scalar>& p) {
  return heading_rotation(p.heading0).transpose() * earth_field(p.horizontal_field, p.inclination);
}

/// Initial state: X0 = S0 (the paper uses [0 | I]) and a diagonal prior.
template <typename Scalar>
Kf12State<Scalar> kf12_init(const Kf12Params<Scalar>& p, const Mat34<Scalar>& S0 = identity_calibration<Scalar>()) {
  Kf12State<Scalar> s;
  s.x = s_to_state<Scalar>(S0);
  s.L4.setZero();
  s.L4(0, 0) = p.prior_sigma_offset;
  for (int c = 1; c < 4; ++c) s.L4(c, c) = p.prior_sigma_gain;
  return s;
}

/// H of eq. (5): I₃ ⊗ φᵀ.
template <typename Scalar> Eigen::Matrix<Scalar, 3, 12> kf12_measurement_matrix(const Vec3<Scalar>& m_raw) {
  Eigen::Matrix<Scalar, 3, 12> H = Eigen::Matrix<Scalar, 3, 12>::Zero();
  const Vec4<Scalar> phi = regressor(m_raw);
  for (int r = 0; r < 3; ++r) H.template block<1, 4>(r, 4 * r) = phi.transpose();
  return H;
}

/// One step, eqs. (6)–(10): predict (identity) and update with one magnetometer sample taken at
/// strapdown attitude `q_b2t`. `field_sd` = kf12_field_in_strapdown_frame(p), computed once.
template <typename Scalar>
UpdateStatus kf12_step(Kf12State<Scalar>& s, const Kf12Params<Scalar>& p, const Vec3<Scalar>& field_sd,
                       const Quat<Scalar>& q_b2t, const Vec3<Scalar>& m_raw) {
  const Vec3<Scalar> z = q_b2t.conjugate() * field_sd;  // eq. (3)
  // The shared update: kalman_update's three scalar steps, each on its own row's block with the
  // same φ and the same L4, collapse into one Potter step (eqs. 7–10) with a 3-column innovation.
  Eigen::Map<Eigen::Matrix<Scalar, 4, 3>> X(s.x.data());  // column r = row r of S
  const Vec4<Scalar> phi = regressor(m_raw);
  const Vec3<Scalar> innovation = z - X.transpose() * phi;
  const Scalar r = p.measurement_sigma * p.measurement_sigma;
  UpdateStatus st = UpdateStatus::Updated;
  if (!innovation.allFinite() || !phi.allFinite()) st = UpdateStatus::NonFiniteInput;
  else if (!(r > 0)) st = UpdateStatus::RefusedInnovation;
  if (st == UpdateStatus::Updated) {
    const Vec4<Scalar> f = s.L4.transpose() * phi;
    const Scalar alpha = f.squaredNorm() + r;
    const Vec4<Scalar> K = (s.L4 * f) / alpha;
    X.noalias() += K * innovation.transpose();
    const Scalar gamma = Scalar(1) / (Scalar(1) + std::sqrt(r / alpha));
    s.L4.noalias() -= (gamma * K) * f.transpose();
  }
  s.counters.count(st);
  return st;
}

/// The calibration S of a KF state.
template <typename Scalar> Mat34<Scalar> kf12_calibration(const Kf12State<Scalar>& s) {
  return s_from_state<Scalar>(s.x);
}

// Builds that link the application library define IRONCAL_CORE_INSTANCES and take the filter
// compiled once there (src/pipeline/filter_instances_*.cpp); header-only users instantiate it.
#define IRONCAL_KF12_INSTANCES(EXTERN, Scalar)                                                              \
  EXTERN template Kf12State<Scalar> kf12_init<Scalar>(const Kf12Params<Scalar>&, const Mat34<Scalar>&);     \
  EXTERN template UpdateStatus kf12_step<Scalar>(Kf12State<Scalar>&, const Kf12Params<Scalar>&,              \
                                                 const Vec3<Scalar>&, const Quat<Scalar>&, const Vec3<Scalar>&);
#ifdef IRONCAL_CORE_INSTANCES
IRONCAL_KF12_INSTANCES(extern, double)
IRONCAL_KF12_INSTANCES(extern, float)
#endif

}  // namespace ironcal
