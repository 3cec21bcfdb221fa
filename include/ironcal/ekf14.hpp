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
#pragma once

#include "ironcal/distortion.hpp"
#include "ironcal/filter_common.hpp"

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

/// Everything the EKF carries; copy it to save, assign it to restore.
template <typename Scalar = double> struct Ekf14State {
  Ekf14Vector<Scalar> x;
  Ekf14Matrix<Scalar> L;  ///< square root of the covariance: P = L·Lᵀ
  UpdateCounters counters;
};

/// X0 of section V.A: S0 (the paper: [0 | I]), the guessed ψ0 and θ (radians).
template <typename Scalar>
Ekf14State<Scalar> ekf14_init(const Ekf14Params<Scalar>& p, Scalar heading0, Scalar inclination,
                              const Mat34<Scalar>& S0 = identity_calibration<Scalar>()) {
  Ekf14State<Scalar> s;
  s.x.template head<12>() = s_to_state<Scalar>(S0);
  s.x(kHeading0) = heading0;
  s.x(kTanIncl) = std::tan(inclination);
  s.L.setZero();
  for (int r = 0; r < 3; ++r) {
    s.L(4 * r, 4 * r) = p.prior_sigma_offset;
    for (int c = 1; c < 4; ++c) s.L(4 * r + c, 4 * r + c) = p.prior_sigma_gain;
  }
  s.L(kHeading0, kHeading0) = p.prior_sigma_heading0;
  s.L(kTanIncl, kTanIncl) = p.prior_sigma_tan_incl;
  return s;
}

/// h(X) of eqs. (15)–(17) at strapdown attitude R_b2t for raw sample m_raw, and optionally its
/// Jacobian J_h_wrt_x (3×14).
template <typename Scalar>
Vec3<Scalar> ekf14_measurement(const Ekf14Vector<Scalar>& x, const Mat3<Scalar>& R_b2t, const Vec3<Scalar>& m_raw,
                               Ekf14Jacobian<Scalar>* J_h_wrt_x = nullptr) {
  const Mat34<Scalar> S = s_from_state<Scalar>(x);
  const Vec4<Scalar> phi = regressor(m_raw);
  const Mat3<Scalar> A = heading_rotation(x(kHeading0)) * R_b2t;
  const Vec3<Scalar> w = A * (S * phi);
  const Scalar t = x(kTanIncl);
  const Vec3<Scalar> h(w.x(), w.y(), w.z() / t);
  if (J_h_wrt_x) {
    Ekf14Jacobian<Scalar>& J = *J_h_wrt_x;
    for (int i = 0; i < 3; ++i) {
      const Scalar d = i == 2 ? Scalar(1) / t : Scalar(1);
      for (int j = 0; j < 3; ++j) J.template block<1, 4>(i, 4 * j) = (d * A(i, j)) * phi.transpose();
    }
    J.col(kHeading0) = Vec3<Scalar>(w.y(), -w.x(), 0);
    J.col(kTanIncl) = Vec3<Scalar>(0, 0, -w.z() / (t * t));
  }
  return h;
}

/// The constant measurement Z of eq. (14).
template <typename Scalar> Vec3<Scalar> ekf14_z(const Ekf14Params<Scalar>& p) {
  return Vec3<Scalar>(0, p.horizontal_field, -p.horizontal_field);
}

/// One step, eqs. (18)–(22): identity prediction, then the update with one magnetometer sample
/// at strapdown attitude q_b2t. The square-root form keeps P symmetric positive definite.
template <typename Scalar>
UpdateStatus ekf14_step(Ekf14State<Scalar>& s, const Ekf14Params<Scalar>& p, const Quat<Scalar>& q_b2t,
                        const Vec3<Scalar>& m_raw, Scalar* nis_out = nullptr) {
  if (std::abs(s.x(kTanIncl)) < Scalar(1e-6)) {  // eq. (17) divides by tan θ
    s.counters.count(UpdateStatus::RefusedInnovation);
    return UpdateStatus::RefusedInnovation;
  }
  Ekf14Jacobian<Scalar> H;
  const Vec3<Scalar> h = ekf14_measurement<Scalar>(s.x, q_b2t.toRotationMatrix(), m_raw, &H);
  const Vec3<Scalar> innovation = ekf14_z(p) - h;
  const UpdateStatus st =
      kalman_update<Scalar, 14>(s.x, s.L, H, innovation, p.measurement_sigma, p.gate_chi2, nis_out);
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

}  // namespace ironcal
