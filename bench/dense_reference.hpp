// Textbook dense Kalman updates of the same two filters, the yardsticks for the core: a full
// N×N covariance P, a dense 3×N H, K = P·Hᵀ·(H·P·Hᵀ + R)⁻¹ with an explicit 3×3 inverse, then
// either the Joseph form P = (I−KH)·P·(I−KH)ᵀ + K·R·Kᵀ (DenseForm::Joseph), or the short
// symmetrised form P −= K·(P·Hᵀ)ᵀ, P = (P + Pᵀ)/2 an engineer would write first
// (DenseForm::Symmetrised). All products dense, fixed-size Eigen.
#pragma once

#include "ironcal/ekf14.hpp"
#include "ironcal/kf12.hpp"

namespace ironcal::bench {

template <typename Scalar, int N> struct DenseState {
  Eigen::Matrix<Scalar, N, 1> x;
  Eigen::Matrix<Scalar, N, N> P;
  UpdateCounters counters;
};

/// Same starting point as the core's filters.
template <typename Scalar, int N> DenseState<Scalar, N> dense_from(const Ekf14State<Scalar>& s) {
  DenseState<Scalar, N> d;
  d.x = s.x;
  d.P = ekf14_covariance(s);
  return d;
}
template <typename Scalar, int N> DenseState<Scalar, N> dense_from(const Kf12State<Scalar>& s) {
  DenseState<Scalar, N> d;
  d.x = s.x;
  d.P = covariance_of(kf12_sqrt_covariance(s));
  return d;
}

/// Cofactor inverse of a 3×3 matrix; false when it is singular or not finite.
template <typename Scalar> bool inverse3(const Mat3<Scalar>& a, Mat3<Scalar>& inv) {
  Mat3<Scalar> c;
  c(0, 0) = a(1, 1) * a(2, 2) - a(1, 2) * a(2, 1);
  c(0, 1) = a(0, 2) * a(2, 1) - a(0, 1) * a(2, 2);
  c(0, 2) = a(0, 1) * a(1, 2) - a(0, 2) * a(1, 1);
  c(1, 0) = a(1, 2) * a(2, 0) - a(1, 0) * a(2, 2);
  c(1, 1) = a(0, 0) * a(2, 2) - a(0, 2) * a(2, 0);
  c(1, 2) = a(0, 2) * a(1, 0) - a(0, 0) * a(1, 2);
  c(2, 0) = a(1, 0) * a(2, 1) - a(1, 1) * a(2, 0);
  c(2, 1) = a(0, 1) * a(2, 0) - a(0, 0) * a(2, 1);
  c(2, 2) = a(0, 0) * a(1, 1) - a(0, 1) * a(1, 0);
  const Scalar det = a(0, 0) * c(0, 0) + a(0, 1) * c(1, 0) + a(0, 2) * c(2, 0);
  if (!(std::abs(det) > Scalar(0)) || !std::isfinite(det)) return false;
  inv = c / det;
  return true;
}

enum class DenseForm { Joseph, Symmetrised };

/// One dense vector update with R = σ²·I₃ (the core checks the same inputs).
template <typename Scalar, int N, DenseForm Form = DenseForm::Joseph>
UpdateStatus dense_update(DenseState<Scalar, N>& s, const Eigen::Matrix<Scalar, 3, N>& H,
                          const Vec3<Scalar>& innovation, Scalar sigma) {
  using MatN = Eigen::Matrix<Scalar, N, N>;
  using MatN3 = Eigen::Matrix<Scalar, N, 3>;
  if (!innovation.allFinite() || !H.allFinite()) return UpdateStatus::NonFiniteInput;
  const Scalar r = sigma * sigma;
  MatN3 PHt;
  PHt.noalias() = s.P * H.transpose();
  Mat3<Scalar> Sinn;
  Sinn.noalias() = H * PHt;
  Sinn.diagonal().array() += r;
  Mat3<Scalar> Sinv;
  if (!inverse3(Sinn, Sinv)) return UpdateStatus::RefusedInnovation;
  MatN3 K;
  K.noalias() = PHt * Sinv;
  s.x.noalias() += K * innovation;
  if constexpr (Form == DenseForm::Symmetrised) {
    s.P.noalias() -= K * PHt.transpose();
    const MatN Psym = Scalar(0.5) * (s.P + s.P.transpose());
    s.P = Psym;
  } else {
    MatN IKH = MatN::Identity();
    IKH.noalias() -= K * H;
    MatN IKHP;
    IKHP.noalias() = IKH * s.P;
    s.P.noalias() = IKHP * IKH.transpose();
    s.P.noalias() += r * (K * K.transpose());
  }
  return UpdateStatus::Updated;
}

/// ekf14_step with the dense update (measurement model and Jacobian from the core).
template <typename Scalar, DenseForm Form = DenseForm::Joseph>
UpdateStatus dense_ekf14_step(DenseState<Scalar, 14>& s, const Ekf14Params<Scalar>& p, const Quat<Scalar>& q_b2t,
                              const Vec3<Scalar>& m_raw) {
  if (std::abs(s.x(kTanIncl)) < Scalar(1e-6)) {
    s.counters.count(UpdateStatus::RefusedInnovation);
    return UpdateStatus::RefusedInnovation;
  }
  Ekf14Jacobian<Scalar> H;
  const Vec3<Scalar> h = ekf14_measurement<Scalar>(s.x, q_b2t.toRotationMatrix(), m_raw, &H);
  const UpdateStatus st = dense_update<Scalar, 14, Form>(s, H, ekf14_z(p) - h, p.measurement_sigma);
  s.counters.count(st);
  return st;
}

/// kf12_step with the dense update.
template <typename Scalar, DenseForm Form = DenseForm::Joseph>
UpdateStatus dense_kf12_step(DenseState<Scalar, 12>& s, const Kf12Params<Scalar>& p, const Vec3<Scalar>& field_sd,
                             const Quat<Scalar>& q_b2t, const Vec3<Scalar>& m_raw) {
  const Vec3<Scalar> z = q_b2t.conjugate() * field_sd;
  const Eigen::Matrix<Scalar, 3, 12> H = kf12_measurement_matrix(m_raw);
  const UpdateStatus st = dense_update<Scalar, 12, Form>(s, H, z - H * s.x, p.measurement_sigma);
  s.counters.count(st);
  return st;
}

}  // namespace ironcal::bench
