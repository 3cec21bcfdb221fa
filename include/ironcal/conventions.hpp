// ironcal conventions: frames, rotations, heading and the heading error, written once.
//
// Navigation frame t: x east, y magnetic north, z up (the paper's, section III).
// Earth field in t: m_t = [0, m0, -m0·tan(incl)], incl = inclination (dip), positive down.
// Attitude: R_b2t (body to navigation) as a unit quaternion, Hamilton, w first (Eigen's).
// Heading: clockwise from magnetic north, of the body forward axis projected on the horizontal.
//
// The paper's R_ψ0 (eq. 11) maps the strapdown's navigation frame to the true one. ironcal
// runs the strapdown from heading 0 and defines ψ0 as the true initial heading (clockwise), so
// R_b2t(true) = heading_rotation(ψ0) · R_b2t(strapdown) with heading_rotation(ψ) the matrix
// printed in eq. 11. The paper writes its transpose in eq. 12; that is the same filter with
// the opposite sign of ψ0 (docs/derivation.md).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>

namespace ironcal {

template <typename Scalar> using Vec3 = Eigen::Matrix<Scalar, 3, 1>;
template <typename Scalar> using Vec4 = Eigen::Matrix<Scalar, 4, 1>;
template <typename Scalar> using Mat3 = Eigen::Matrix<Scalar, 3, 3>;
template <typename Scalar> using Mat34 = Eigen::Matrix<Scalar, 3, 4>;
template <typename Scalar> using Quat = Eigen::Quaternion<Scalar>;

template <typename Scalar> constexpr Scalar kPi = Scalar(3.14159265358979323846);
/// Standard gravity, m/s²: the g of accelerometers that log in g, and the simulator's.
template <typename Scalar> constexpr Scalar kStandardGravity = Scalar(9.80665);
template <typename Scalar> constexpr Scalar deg2rad(Scalar deg) { return deg * kPi<Scalar> / Scalar(180); }
template <typename Scalar> constexpr Scalar rad2deg(Scalar rad) { return rad * Scalar(180) / kPi<Scalar>; }

/// Wraps an angle to (-π, π] (radians).
template <typename Scalar> Scalar wrap_pi(Scalar a) {
  a = std::remainder(a, Scalar(2) * kPi<Scalar>);
  return a <= -kPi<Scalar> ? a + Scalar(2) * kPi<Scalar> : a;
}

/// The paper's R_ψ0 (eq. 11): the rotation that turns a heading-0 navigation frame into one
/// where the body has heading `psi` (clockwise, radians). Equals a rotation of -psi about up.
template <typename Scalar> Mat3<Scalar> heading_rotation(Scalar psi) {
  const Scalar c = std::cos(psi), s = std::sin(psi);
  Mat3<Scalar> r;
  r << c, s, 0, -s, c, 0, 0, 0, 1;
  return r;
}

/// Earth field in the navigation frame, m_t = [0, m0, -m0·tan(incl)] (section III).
/// `m0` horizontal intensity (log units), `inclination` radians, positive down.
template <typename Scalar> Vec3<Scalar> earth_field(Scalar m0, Scalar inclination) {
  return Vec3<Scalar>(0, m0, -m0 * std::tan(inclination));
}

/// Azimuth of a navigation-frame vector: clockwise from north (+y), radians in (-π, π].
template <typename Scalar> Scalar azimuth(const Vec3<Scalar>& v_nav) {
  return std::atan2(v_nav.x(), v_nav.y());
}

/// Heading of the body axis `forward_body` (unit, default +y) at attitude R_b2t (radians).
template <typename Scalar>
Scalar heading_of(const Quat<Scalar>& q_b2t, const Vec3<Scalar>& forward_body = Vec3<Scalar>(0, 1, 0)) {
  return azimuth<Scalar>(q_b2t * forward_body);
}

/// Heading error of a calibrated field sample at a known attitude (DESIGN.md): the azimuth of
/// R_b2t · m_body_calibrated in the navigation frame. Zero when the calibration is perfect;
/// needs no forward axis. Radians.
template <typename Scalar>
Scalar heading_error(const Quat<Scalar>& q_b2t, const Vec3<Scalar>& m_body_calibrated) {
  return azimuth<Scalar>(q_b2t * m_body_calibrated);
}

/// Heading of the forward axis from a calibrated body field and a known roll/pitch
/// (tilt compensation): the field's azimuth in the heading-0 frame is -heading.
/// `q_level_b2t` is any attitude with the right roll and pitch (its heading is removed).
template <typename Scalar>
Scalar tilt_compensated_heading(const Quat<Scalar>& q_level_b2t, const Vec3<Scalar>& m_body_calibrated,
                                const Vec3<Scalar>& forward_body = Vec3<Scalar>(0, 1, 0)) {
  const Scalar field_az = azimuth<Scalar>(q_level_b2t * m_body_calibrated);
  const Scalar fwd_az = heading_of<Scalar>(q_level_b2t, forward_body);
  return wrap_pi<Scalar>(fwd_az - field_az);
}

/// Skew-symmetric matrix [v]×, so that [v]× u = v × u.
template <typename Scalar> Mat3<Scalar> skew(const Vec3<Scalar>& v) {
  Mat3<Scalar> m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

/// Exponential map of a rotation vector (radians) to a unit quaternion; exact for any angle.
template <typename Scalar> Quat<Scalar> quat_exp(const Vec3<Scalar>& rotvec) {
  const Scalar angle = rotvec.norm();
  if (angle < Scalar(1e-6)) {  // second-order series, then normalise
    Quat<Scalar> q(Scalar(1) - angle * angle / Scalar(8), rotvec.x() / 2, rotvec.y() / 2, rotvec.z() / 2);
    return q.normalized();
  }
  const Scalar s = std::sin(angle / 2) / angle;
  return Quat<Scalar>(std::cos(angle / 2), rotvec.x() * s, rotvec.y() * s, rotvec.z() * s);
}

/// Logarithm of a unit quaternion: its rotation vector (radians), angle in [0, π].
template <typename Scalar> Vec3<Scalar> quat_log(const Quat<Scalar>& q_in) {
  Quat<Scalar> q = q_in.w() < 0 ? Quat<Scalar>(-q_in.w(), -q_in.x(), -q_in.y(), -q_in.z()) : q_in;
  const Vec3<Scalar> v = q.vec();
  const Scalar sn = v.norm();
  if (sn < Scalar(1e-9)) return Scalar(2) * v;
  return v * (Scalar(2) * std::atan2(sn, q.w()) / sn);
}

/// Quaternion of a heading-0 frame rotated to heading `psi` (clockwise), i.e. heading_rotation(psi).
template <typename Scalar> Quat<Scalar> heading_quat(Scalar psi) {
  return Quat<Scalar>(Eigen::AngleAxis<Scalar>(-psi, Vec3<Scalar>::UnitZ()));
}

/// A flight controller's attitude (body → north/east/down) in the navigation frame (x east,
/// y north, z up): 180° about (1, 1, 0)/√2 after it. True or magnetic north does not matter:
/// the initial heading ψ0 takes the difference.
template <typename Scalar> Quat<Scalar> ned_to_navigation(const Quat<Scalar>& q_body_to_ned) {
  const Scalar h = std::sqrt(Scalar(0.5));
  return Quat<Scalar>(Scalar(0), h, h, Scalar(0)) * q_body_to_ned;
}

}  // namespace ironcal
