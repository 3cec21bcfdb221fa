// The distortion model of the paper, section II.
//   eq. (1)  m   = k·m_b + b          (k 3×3 soft iron, b hard iron; m raw, m_b true body field)
//   eq. (2)  m_b = S·[1, mx, my, mz]ᵀ, S = [-k⁻¹b | k⁻¹] (3×4)
// S is what every estimator produces and every consumer applies.
#pragma once

#include "ironcal/conventions.hpp"

#include <Eigen/LU>

namespace ironcal {

/// The regressor φ = [1, mx, my, mz]ᵀ of eq. (2) for a raw sample.
template <typename Scalar> Vec4<Scalar> regressor(const Vec3<Scalar>& m_raw) {
  return Vec4<Scalar>(1, m_raw.x(), m_raw.y(), m_raw.z());
}

/// eq. (2): calibrated body field of a raw sample.
template <typename Scalar> Vec3<Scalar> compensate(const Mat34<Scalar>& S, const Vec3<Scalar>& m_raw) {
  return S.template leftCols<1>() + S.template rightCols<3>() * m_raw;
}

/// eq. (1): raw reading of a true body field under distortion (k, b).
template <typename Scalar>
Vec3<Scalar> distort(const Mat3<Scalar>& k, const Vec3<Scalar>& b, const Vec3<Scalar>& m_body) {
  return k * m_body + b;
}

/// S of eq. (2) from (k, b). `ok` false when k is singular (S then is zero).
template <typename Scalar>
Mat34<Scalar> s_from_soft_hard(const Mat3<Scalar>& k, const Vec3<Scalar>& b, bool* ok = nullptr) {
  Mat34<Scalar> S = Mat34<Scalar>::Zero();
  Eigen::FullPivLU<Mat3<Scalar>> lu(k);
  if (!lu.isInvertible()) {
    if (ok) *ok = false;
    return S;
  }
  const Mat3<Scalar> kinv = lu.inverse();
  S.template leftCols<1>() = -kinv * b;
  S.template rightCols<3>() = kinv;
  if (ok) *ok = true;
  return S;
}

/// Soft iron k = (S's right 3×3)⁻¹. `ok` false when that block is singular.
template <typename Scalar> Mat3<Scalar> soft_iron_of(const Mat34<Scalar>& S, bool* ok = nullptr) {
  Eigen::FullPivLU<Mat3<Scalar>> lu(S.template rightCols<3>().eval());
  if (ok) *ok = lu.isInvertible();
  return lu.isInvertible() ? Mat3<Scalar>(lu.inverse()) : Mat3<Scalar>::Zero();
}

/// Hard iron b = -k·(S's first column).
template <typename Scalar> Vec3<Scalar> hard_iron_of(const Mat34<Scalar>& S, bool* ok = nullptr) {
  return -soft_iron_of<Scalar>(S, ok) * S.template leftCols<1>();
}

/// The identity calibration S = [0 | I] (the paper's X0, section V.A).
template <typename Scalar> Mat34<Scalar> identity_calibration() {
  Mat34<Scalar> S = Mat34<Scalar>::Zero();
  S.template rightCols<3>().setIdentity();
  return S;
}

/// S as the state vector of eq. (4): [s11 s12 s13 s14 s21 … s34] (row-major).
template <typename Scalar> Eigen::Matrix<Scalar, 12, 1> s_to_state(const Mat34<Scalar>& S) {
  Eigen::Matrix<Scalar, 12, 1> x;
  for (int r = 0; r < 3; ++r) x.template segment<4>(4 * r) = S.row(r).transpose();
  return x;
}

/// Inverse of s_to_state: the first 12 entries of a state vector as S.
template <typename Scalar, typename Derived> Mat34<Scalar> s_from_state(const Eigen::MatrixBase<Derived>& x) {
  Mat34<Scalar> S;
  for (int r = 0; r < 3; ++r) S.row(r) = x.template segment<4>(4 * r).transpose();
  return S;
}

}  // namespace ironcal
