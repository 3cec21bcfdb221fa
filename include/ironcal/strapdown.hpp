// Strapdown attitude: static-period detection, initial alignment, quaternion integration.
//
// The paper (section II, V.A) relies on the AHRS's gyro-integrated attitude after an initial
// alignment: roll and pitch from the mean specific force of a static period, the gyro bias from
// its mean rate, the heading given. ironcal integrates bias-corrected rates with the rotation
// exponential of the mean rate over each interval (exact for a constant rate over a step) and
// accumulates the sensitivity of the attitude to a gyro bias error, so that an estimator can
// correct the bias afterwards: R_true ≈ Exp(-G·δb)·R with G = ∫ R_b2t dt (nav-frame error).
#pragma once

#include "ironcal/conventions.hpp"

namespace ironcal {

/// Tuning of the static-period detector. The test is on a short exponential average of each
/// sample's deviation from the running mean, so that white noise does not end the period but a
/// slow start of a turn does.
template <typename Scalar = double> struct StaticDetectorParams {
  Scalar gyro_deviation = Scalar(0.01);   ///< rad/s (0.6°/s); averaged deviation that ends the period
  Scalar accel_deviation = Scalar(0.3);   ///< m/s²; same for the specific force
  Scalar smoothing = Scalar(0.1);         ///< weight of a new sample in the average (0–1]
  Scalar min_duration = Scalar(1.0);      ///< s; shorter periods are not enough to align
};

/// Running state of the static-period detector (one sample in, status out).
template <typename Scalar = double> struct StaticDetectorState {
  Vec3<Scalar> gyro_sum = Vec3<Scalar>::Zero();
  Vec3<Scalar> accel_sum = Vec3<Scalar>::Zero();
  Vec3<Scalar> gyro_dev = Vec3<Scalar>::Zero(), accel_dev = Vec3<Scalar>::Zero();  ///< averaged deviations
  int count = 0;
  Scalar t_first = 0, t_last = 0;
  bool ended = false;
};

/// Feeds one IMU sample. Returns false once the static period has ended (that sample excluded).
template <typename Scalar>
bool static_detector_step(StaticDetectorState<Scalar>& s, const StaticDetectorParams<Scalar>& p, Scalar t,
                          const Vec3<Scalar>& gyro, const Vec3<Scalar>& accel) {
  if (s.ended) return false;
  if (s.count >= 8) {  // judge against the mean once it means something
    const Vec3<Scalar> gm = s.gyro_sum / Scalar(s.count), am = s.accel_sum / Scalar(s.count);
    s.gyro_dev += p.smoothing * ((gyro - gm) - s.gyro_dev);
    s.accel_dev += p.smoothing * ((accel - am) - s.accel_dev);
    if (s.gyro_dev.norm() > p.gyro_deviation || s.accel_dev.norm() > p.accel_deviation) {
      s.ended = true;
      return false;
    }
  }
  if (s.count == 0) s.t_first = t;
  s.t_last = t;
  s.gyro_sum += gyro;
  s.accel_sum += accel;
  ++s.count;
  return true;
}

/// Duration of the static period seen so far (s).
template <typename Scalar> Scalar static_duration(const StaticDetectorState<Scalar>& s) {
  return s.count > 1 ? s.t_last - s.t_first : Scalar(0);
}

/// Initial alignment: the attitude whose "up" is the mean specific force and whose forward axis
/// has heading `heading0` (radians, clockwise). `forward_body` is the body's forward axis (unit);
/// when it is near vertical, the body axis least aligned with up stands in for it.
template <typename Scalar>
Quat<Scalar> align(const Vec3<Scalar>& mean_specific_force, Scalar heading0,
                   const Vec3<Scalar>& forward_body = Vec3<Scalar>(0, 1, 0)) {
  const Vec3<Scalar> up = mean_specific_force.normalized();
  Vec3<Scalar> fwd = forward_body - forward_body.dot(up) * up;
  if (fwd.norm() < Scalar(0.2)) {
    int axis;
    up.cwiseAbs().minCoeff(&axis);
    const Vec3<Scalar> alt = Vec3<Scalar>::Unit(axis);
    fwd = alt - alt.dot(up) * up;
  }
  const Vec3<Scalar> north = fwd.normalized();
  const Vec3<Scalar> east = north.cross(up);
  Mat3<Scalar> r_t2b;  // columns: nav axes in the body frame
  r_t2b.col(0) = east;
  r_t2b.col(1) = north;
  r_t2b.col(2) = up;
  const Mat3<Scalar> r_b2t = heading_rotation(heading0) * r_t2b.transpose();
  return Quat<Scalar>(r_b2t).normalized();
}

/// Everything the integrator carries from one IMU sample to the next.
template <typename Scalar = double> struct StrapdownState {
  Quat<Scalar> q_b2t = Quat<Scalar>::Identity();
  Vec3<Scalar> gyro_bias = Vec3<Scalar>::Zero();  ///< rad/s, subtracted from every sample
  Mat3<Scalar> bias_sensitivity = Mat3<Scalar>::Zero();  ///< G = ∫ R_b2t dt (s), see header
  Vec3<Scalar> last_rate = Vec3<Scalar>::Zero();  ///< bias-corrected rate of the previous sample
  Scalar t = 0;
  bool started = false;
};

/// Starts the integrator at time `t` with attitude `q_b2t` and the gyro bias estimate.
template <typename Scalar>
StrapdownState<Scalar> strapdown_start(Scalar t, const Quat<Scalar>& q_b2t, const Vec3<Scalar>& gyro_bias,
                                       const Vec3<Scalar>& first_gyro) {
  StrapdownState<Scalar> s;
  s.q_b2t = q_b2t;
  s.gyro_bias = gyro_bias;
  s.last_rate = first_gyro - gyro_bias;
  s.t = t;
  s.started = true;
  return s;
}

/// The attitude one interval of `dt` after s's: the mean of the previous and this sample's
/// bias-corrected rate, applied with the exact rotation exponential.
template <typename Scalar> Quat<Scalar> strapdown_turned(const StrapdownState<Scalar>& s, const Vec3<Scalar>& rate, Scalar dt) {
  const Vec3<Scalar> mean_rate = Scalar(0.5) * (rate + s.last_rate);
  return (s.q_b2t * quat_exp<Scalar>(mean_rate * dt)).normalized();
}

/// Integrates from the previous sample to this one (time `t`, rate `gyro`, rad/s): the rate over
/// the interval is the mean of the two samples, applied with the exact rotation exponential.
template <typename Scalar> void strapdown_step(StrapdownState<Scalar>& s, Scalar t, const Vec3<Scalar>& gyro) {
  const Vec3<Scalar> rate = gyro - s.gyro_bias;
  const Scalar dt = t - s.t;
  if (dt > 0) {
    const Mat3<Scalar> before = s.q_b2t.toRotationMatrix();
    s.q_b2t = strapdown_turned(s, rate, dt);
    s.bias_sensitivity += Scalar(0.5) * dt * (before + s.q_b2t.toRotationMatrix());
  }
  s.last_rate = rate;
  s.t = t;
}

/// strapdown_step without the bias sensitivity G (left as it is): the same attitude to the bit,
/// for callers that never correct the bias afterwards (a drawn page).
template <typename Scalar> void strapdown_attitude_step(StrapdownState<Scalar>& s, Scalar t, const Vec3<Scalar>& gyro) {
  const Vec3<Scalar> rate = gyro - s.gyro_bias;
  const Scalar dt = t - s.t;
  if (dt > 0) s.q_b2t = strapdown_turned(s, rate, dt);
  s.last_rate = rate;
  s.t = t;
}

/// The gyro rate correction's coefficients e: E = e₀·I + e₁·diag(1,0,0) + e₂·diag(0,1,0) +
/// e₃·(xy + yx) + e₄·(xz + zx) + e₅·(yz + zy); e₀ alone is the common scale δs.
template <typename Scalar> using GyroCorrection = Eigen::Matrix<Scalar, 6, 1>;
template <typename Scalar> using Mat3x6 = Eigen::Matrix<Scalar, 3, 6>;
template <typename Scalar> Mat3<Scalar> gyro_rate_correction(const GyroCorrection<Scalar>& e) {
  Mat3<Scalar> E;
  E << e(0) + e(1), e(3), e(4), e(3), e(0) + e(2), e(5), e(4), e(5), e(0);
  return E;
}
/// [B₀·θ … B₅·θ]: the columns ∂(E·θ)/∂e.
template <typename Scalar> Mat3x6<Scalar> gyro_correction_basis(const Vec3<Scalar>& t) {
  Mat3x6<Scalar> B;
  B << t.x(), t.x(), 0, t.y(), t.z(), 0,  //
      t.y(), 0, t.y(), t.x(), 0, t.z(),   //
      t.z(), 0, 0, 0, t.x(), t.y();
  return B;
}

/// A stored attitude stream (q⁰_i, G⁰_i, integrated with some bias b) re-expressed for the bias
/// b + Δb without the gyro samples, one sample at a time (docs/derivation.md, "bias chain").
/// Each interval's increment ΔR⁰_i = R⁰_{i−1}ᵀ·R⁰_i is corrected by its own first-order bias
/// Jacobian J_i = R⁰_iᵀ·(G⁰_i − G⁰_{i−1}), as in IMU preintegration:
///   R_i = R_{i−1}·ΔR⁰_i·Exp(−J_i·Δb),   G_i = G_{i−1} + R_i·J_i,
/// so the neglected terms are second order in one interval's J·Δb, not in the log's G·Δb. The
/// first sample takes Exp(−G⁰₀·Δb)·R⁰₀, which is exact for a static start.
/// A gyro rate correction E (the rate is (I + E)·ω, E symmetric: scale factors and axis
/// non-orthogonality, gyro_rate_correction) turns each increment's rotation vector θ_i by
/// Exp(E·θ_i); for the common scale E = Δs·I this is exact since Exp(θ) and Exp(Δs·θ) commute,
/// otherwise to first order in one interval. Its sensitivity to coefficient k (E = Σ e_k·B_k),
/// the left perturbation Exp(g_k·e_k) of the attitude, is g_k,i = Σ R_j·B_k·θ_j (zero at the first sample).
template <typename Scalar> struct BiasCorrectionChain {
  Vec3<Scalar> db;
  GyroCorrection<Scalar> ds = GyroCorrection<Scalar>::Zero();
  Mat3x6<Scalar> g = Mat3x6<Scalar>::Zero();  ///< correction sensitivity of the last sample (rad, nav frame)
  Quat<Scalar> q = Quat<Scalar>::Identity();  ///< corrected attitude of the last sample
  Mat3<Scalar> R = Mat3<Scalar>::Identity(), G = Mat3<Scalar>::Zero();  ///< its rotation and bias sensitivity
  Quat<Scalar> q0_prev = Quat<Scalar>::Identity();
  Mat3<Scalar> G0_prev = Mat3<Scalar>::Zero();
  bool started = false;

  /// `shape`: g's columns of e₁…e₅ too (else only δs's, the others stay zero).
  explicit BiasCorrectionChain(const Vec3<Scalar>& bias_change,
                               const GyroCorrection<Scalar>& correction = GyroCorrection<Scalar>::Zero(), bool shape = true)
      : db(bias_change), ds(correction), E(gyro_rate_correction(correction)), shape(shape) {}
  Mat3<Scalar> E = Mat3<Scalar>::Zero();  ///< gyro_rate_correction(ds)
  bool shape = true;

  void next(const Quat<Scalar>& q0, const Mat3<Scalar>& G0) {
    const Mat3<Scalar> R0 = q0.toRotationMatrix();
    if (!started) {
      q = (quat_exp<Scalar>(-(G0 * db)) * q0).normalized();
      R = q.toRotationMatrix();
      G = R * R0.transpose() * G0;
      started = true;
    } else {
      const Mat3<Scalar> J = R0.transpose() * (G0 - G0_prev);
      const Quat<Scalar> d0 = q0_prev.conjugate() * q0;
      const Vec3<Scalar> theta = (d0.w() < 0 ? Scalar(-2) : Scalar(2)) * d0.vec();  // one interval: small
      const Vec3<Scalar> e = E * theta - J * db;
      // One interval's correction is tiny: the series (error ~|e|⁴/384) spares the sin and cos.
      const Quat<Scalar> dq = e.squaredNorm() < Scalar(1e-6)
                                  ? Quat<Scalar>(Scalar(1) - e.squaredNorm() / Scalar(8), e.x() / 2, e.y() / 2, e.z() / 2)
                                  : quat_exp<Scalar>(e);
      // q stays unit to rounding: one Newton step toward |q| = 1 replaces normalized()'s sqrt
      // and division in this per-sample loop (docs/performance.md).
      const Quat<Scalar> inc = d0 * dq;  // independent of q: overlaps
      q = q * inc;
      q.coeffs() *= Scalar(1.5) - Scalar(0.5) * q.coeffs().squaredNorm();
      R = q.toRotationMatrix();
      G += R * J;
      if (shape) g += R * gyro_correction_basis(theta);
      else g.col(0) += R * theta;
    }
    q0_prev = q0;
    G0_prev = G0;
  }
};

}  // namespace ironcal
