// Attitude-independent baselines: sphere and ellipsoid fits to raw magnetometer samples.
//
// Neither fit uses the attitude: the raw samples m lie on the surface |S·[1; m]| = F (eq. 2).
//
// Sphere fit (hard iron only, k = I, b = c): linear least squares of
//   |m|² = 2 m·c + e,   e = r² − |c|²,   unknowns c (3) and e (1).
//
// Ellipsoid fit (Li & Griffiths 2004, "Least squares ellipsoid specific fitting"): the quadric
//   vᵀd(m) = 0,  d = [x², y², z², 2yz, 2xz, 2xy, 2x, 2y, 2z, 1],  v = [a b c f g h p q r d],
// minimising Σ(vᵀd)² = vᵀ(DᵀD)v subject to 4J − I² = 1, I = a+b+c, J = ab+bc+ca−f²−g²−h².
// The constraint implies an ellipsoid (sufficient, not necessary: it holds when the semi-axes are
// within about 2:1). With v = [v1 (6); v2 (4)], DᵀD = [S11 S12; S21 S22] and v1ᵀC1v1 = 4J − I²:
//   (S11 − S12·S22⁻¹·S21)·v1 = λ·C1·v1,   v2 = −S22⁻¹·S21·v1.
// C1 has one positive eigenvalue, so exactly one eigenvector has v1ᵀC1v1 > 0: the solution.
// If that fails, the fallback is the unconstrained fit (eigenvector of DᵀD with the smallest
// eigenvalue), accepted only if its quadratic part is definite and the surface real.
// With A the symmetric 3×3 of (a…h), l = [p q r]: centre c = −A⁻¹l, surface (m−c)ᵀE(m−c) = 1,
// E = A/(cᵀAc − d). Compensation m_b = W(m − c) with W = F·E^½ (symmetric square root), so
//   S = [−W·c | W],  k = W⁻¹,  b = c,  semi-axes = eig(E)^−½.
//
// Limitation: |R·W(m − c)| = |W(m − c)| for any rotation R, so an attitude-independent fit finds
// W only up to a rotation: it cannot see a misalignment between the magnetometer and IMU axes.
// The symmetric root is the choice with no rotation; kf12/ekf14 (with the attitude) find the rest.
//
// Coverage: samples from rotations about one axis lie on a plane (no fit). Rotations about two
// axes (e.g. level, then tilted) give two circles, which a pair of planes fits as well as the
// ellipsoid: the ellipsoid is then undetermined whatever the noise. `ambiguity` detects that.
//
// Conditioning: raw samples may sit far from the origin (|b| ≫ F), in any unit. The accumulators
// sum y = (m − m₀)/s, m₀ the first sample, s = |m₀| (1 if zero), so the quartic sums stay of
// order one and do not cancel when |b| ≫ F. The solve maps the sums exactly to the sample mean and
// unit RMS radius, so the eigenproblems see well-scaled data; both fits are invariant to that
// similarity. Sums are kept in Scalar (float: relative error about √N·2⁻²⁴).
#pragma once

#include "ironcal/distortion.hpp"
#include "ironcal/symmetric_eigen.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>

namespace ironcal {

/// Outcome of a fit.
enum class FitStatus {
  Ok,             ///< S is valid
  TooFewSamples,  ///< fewer samples than unknowns (sphere 4, ellipsoid 10)
  Degenerate,     ///< the samples do not determine the surface (planar, or two circles)
  NotEllipsoid,   ///< the best quadric is not a real ellipsoid (outliers, wrong data)
};

inline const char* to_string(FitStatus s) {
  switch (s) {
    case FitStatus::Ok: return "ok";
    case FitStatus::TooFewSamples: return "too few samples";
    case FitStatus::Degenerate: return "degenerate: the samples do not cover enough directions";
    case FitStatus::NotEllipsoid: return "not an ellipsoid";
  }
  return "unknown";
}

/// Which ellipsoid solution was taken.
enum class EllipsoidMethod { None, LiGriffiths, Unconstrained };

/// Acceptance thresholds of both fits (dimensionless).
template <typename Scalar = double> struct FitOptions {
  /// Smallest accepted `spread`. Default 1e-3: a cloud thinner than ~3% of its extent is planar.
  Scalar min_spread = Scalar(1e-3);
  /// Smallest accepted `condition` (numerical rank). Default 100·ε (2e-14 double, 1e-5 float).
  Scalar min_condition = Scalar(100) * std::numeric_limits<Scalar>::epsilon();
  /// Largest accepted ellipsoid `ambiguity`. Default 0.25: rejects a second quadric that fits
  /// within twice the best one's distance. Two circles give 0.6–1; full cover with 1% noise 0.005.
  Scalar max_ambiguity = Scalar(0.25);
};

namespace detail {

/// Design vectors: N = 5 → sphere [x, y, z, 1, |y|²]; N = 10 → quadric d of the overview.
template <typename Scalar, int N> Eigen::Matrix<Scalar, N, 1> design(const Vec3<Scalar>& y) {
  Eigen::Matrix<Scalar, N, 1> d;
  if constexpr (N == 5) {
    d << y.x(), y.y(), y.z(), Scalar(1), y.squaredNorm();
  } else {
    static_assert(N == 10, "design: 5 (sphere) or 10 (quadric)");
    d << y.x() * y.x(), y.y() * y.y(), y.z() * y.z(), 2 * y.y() * y.z(), 2 * y.x() * y.z(),
        2 * y.x() * y.y(), 2 * y.x(), 2 * y.y(), 2 * y.z(), Scalar(1);
  }
  return d;
}

/// Streaming Σ d·dᵀ of y = (m − shift)/scale. A plain value: copy it to save or restore it.
template <typename Scalar, int N> struct ScatterAccumulator {
  Vec3<Scalar> shift = Vec3<Scalar>::Zero();  ///< m₀, the first accepted sample (raw units)
  Scalar scale = Scalar(1);                   ///< |m₀|, or 1 if zero (raw units)
  Eigen::Matrix<Scalar, N, N> scatter = Eigen::Matrix<Scalar, N, N>::Zero();
  int samples = 0;  ///< accepted samples

  /// Adds one raw sample. Returns false (and ignores it) if it is not finite.
  bool add(const Vec3<Scalar>& m_raw) {
    if (!m_raw.allFinite()) return false;
    if (samples == 0) {
      shift = m_raw;
      const Scalar n = m_raw.norm();
      scale = (n > 0 && std::isfinite(n)) ? n : Scalar(1);
    }
    const Eigen::Matrix<Scalar, N, 1> d = design<Scalar, N>((m_raw - shift) / scale);
    scatter.noalias() += d * d.transpose();
    ++samples;
    return true;
  }
  void reset() { *this = ScatterAccumulator(); }
};

/// Σ y (first) and Σ y·yᵀ (second) read from a scatter matrix (its row of the constant 1).
template <typename Scalar, int N>
void raw_moments(const Eigen::Matrix<Scalar, N, N>& s, Vec3<Scalar>& sum, Mat3<Scalar>& sum2) {
  if constexpr (N == 5) {
    sum = s.template block<3, 1>(0, 3);
    sum2 = s.template topLeftCorner<3, 3>();
  } else {
    sum = s.template block<3, 1>(6, 9) / 2;
    sum2 << s(0, 9), s(5, 9) / 2, s(4, 9) / 2, s(5, 9) / 2, s(1, 9), s(3, 9) / 2, s(4, 9) / 2, s(3, 9) / 2,
        s(2, 9);
  }
}

/// The sums re-expressed for z = (y − μ)/σ (μ mean, σ RMS distance from it), with the map back
/// to raw units z = (m − origin)/length. ok false if all samples coincide.
template <typename Scalar, int N> struct Normalised {
  Eigen::Matrix<Scalar, N, N> scatter;
  Vec3<Scalar> origin;
  Scalar length;
  Scalar spread;  ///< smallest/largest eigenvalue of the samples' covariance
  bool ok;
};

template <typename Scalar, int N> Normalised<Scalar, N> normalise(const ScatterAccumulator<Scalar, N>& acc) {
  constexpr int one = N == 5 ? 3 : 9;  // index of the constant 1 in d
  const Scalar n = acc.scatter(one, one);
  Vec3<Scalar> mu;
  Mat3<Scalar> syy;
  raw_moments<Scalar, N>(acc.scatter, mu, syy);
  mu /= n;
  const Mat3<Scalar> cov = syy / n - mu * mu.transpose();
  Normalised<Scalar, N> out;
  out.ok = cov.trace() > 0 && std::isfinite(cov.trace());
  const Scalar sig = out.ok ? std::sqrt(cov.trace()) : Scalar(1);
  out.origin = acc.shift + acc.scale * mu;
  out.length = acc.scale * sig;
  const SymmetricEigen<Scalar, 3> ce = symmetric_eigen<Scalar, 3>(cov);
  out.spread = out.ok ? ce.values(0) / ce.values(2) : Scalar(0);
  // T with d(z) = T·d(y): expand the monomials of z = (y − μ)/σ.
  Eigen::Matrix<Scalar, N, N> t = Eigen::Matrix<Scalar, N, N>::Zero();
  const Scalar i1 = 1 / sig, i2 = i1 * i1;
  if constexpr (N == 5) {
    for (int i = 0; i < 3; ++i) t(i, i) = i1, t(i, 3) = -mu(i) * i1, t(4, i) = -2 * mu(i) * i2;
    t(3, 3) = 1, t(4, 4) = i2, t(4, 3) = mu.squaredNorm() * i2;
  } else {
    const int pj[3] = {1, 0, 0}, pk[3] = {2, 2, 1};  // d[3+i] = 2·y_pj·y_pk
    for (int i = 0; i < 3; ++i) {
      const int j = pj[i], k = pk[i];
      t(i, i) = i2, t(i, 6 + i) = -mu(i) * i2, t(i, 9) = mu(i) * mu(i) * i2;
      t(3 + i, 3 + i) = i2, t(3 + i, 6 + j) = -mu(k) * i2, t(3 + i, 6 + k) = -mu(j) * i2;
      t(3 + i, 9) = 2 * mu(j) * mu(k) * i2;
      t(6 + i, 6 + i) = i1, t(6 + i, 9) = -2 * mu(i) * i1;
    }
    t(9, 9) = 1;
  }
  out.scatter = t * acc.scatter * t.transpose();
  return out;
}

/// Taubin's μ1/μ2 for S9·v = μ·G·v: S9 the scatter with the constant term eliminated, G = Σ∇dᵀ∇d,
/// so μ is a quadric's mean squared Sampson (first-order geometric) distance. The ratio does not
/// scale with the noise when a second quadric fits the data. 1 when G is singular (planar data).
template <typename Scalar> Scalar quadric_ambiguity(const Eigen::Matrix<Scalar, 10, 10>& sz) {
  using Mat9 = Eigen::Matrix<Scalar, 9, 9>;
  const Scalar n = sz(9, 9);
  Vec3<Scalar> mz;
  Mat3<Scalar> mzz;
  raw_moments<Scalar, 10>(sz, mz, mzz);
  Mat3<Scalar> jm[9];  // ∇d_i(z) = jm[i]·z + cv[i]
  Vec3<Scalar> cv[9];
  const int pj[3] = {1, 0, 0}, pk[3] = {2, 2, 1};
  for (int i = 0; i < 9; ++i) jm[i].setZero(), cv[i].setZero();
  for (int a = 0; a < 3; ++a) {
    jm[a](a, a) = 2, cv[6 + a](a) = 2;
    jm[3 + a](pj[a], pk[a]) = 2, jm[3 + a](pk[a], pj[a]) = 2;
  }
  Mat9 g;
  for (int i = 0; i < 9; ++i)
    for (int j = 0; j < 9; ++j)
      g(i, j) = (jm[i].transpose() * jm[j] * mzz).trace() +
                mz.dot(jm[i].transpose() * cv[j] + jm[j].transpose() * cv[i]) + n * cv[i].dot(cv[j]);
  const Eigen::Matrix<Scalar, 9, 1> s0 = sz.template block<9, 1>(0, 9);
  const Mat9 s9 = sz.template topLeftCorner<9, 9>() - s0 * s0.transpose() / n;
  const Eigen::LLT<Mat9> lg(g);
  if (lg.info() != Eigen::Success) return 1;
  Mat9 c = lg.matrixL().solve(s9);  // L⁻¹·S9·L⁻ᵀ: same eigenvalues μ
  c = lg.matrixL().solve(c.transpose()).eval();
  const SymmetricEigen<Scalar, 9> ce = symmetric_eigen<Scalar, 9>(c);
  const Scalar mu1 = std::max(Scalar(0), ce.values(0)), mu2 = ce.values(1);
  return mu2 > 0 ? std::min(Scalar(1), mu1 / mu2) : Scalar(1);
}

}  // namespace detail

/// Streaming input of the sphere fit: 5×5 sums, O(1) memory. Call add() per raw sample.
template <typename Scalar = double> struct SphereFitAccumulator : detail::ScatterAccumulator<Scalar, 5> {};

/// Streaming input of the ellipsoid fit: the 10×10 scatter DᵀD, O(1) memory.
template <typename Scalar = double> struct EllipsoidFitAccumulator : detail::ScatterAccumulator<Scalar, 10> {};

/// Result of solve_sphere. Raw (log) units unless stated.
template <typename Scalar = double> struct SphereFitResult {
  FitStatus status = FitStatus::TooFewSamples;
  Mat34<Scalar> S = identity_calibration<Scalar>();  ///< eq. (2): [−c | I]
  Vec3<Scalar> center = Vec3<Scalar>::Zero();        ///< c = hard iron b
  Scalar radius = 0;                                 ///< r, the field magnitude
  Scalar rms_residual = 0;  ///< RMS of |m − c| − r, first order in the noise
  Scalar spread = 0;        ///< smallest/largest variance of the samples (1 = isotropic cover)
  Scalar condition = 0;     ///< smallest/largest eigenvalue of the normalised normal matrix
  int samples = 0;
};

/// Result of solve_ellipsoid. Raw (log) units unless stated.
template <typename Scalar = double> struct EllipsoidFitResult {
  FitStatus status = FitStatus::TooFewSamples;
  EllipsoidMethod method = EllipsoidMethod::None;
  Mat34<Scalar> S = identity_calibration<Scalar>();   ///< eq. (2): [−W·c | W], W symmetric
  Mat3<Scalar> soft_iron = Mat3<Scalar>::Identity();  ///< k = W⁻¹ (symmetric)
  Vec3<Scalar> hard_iron = Vec3<Scalar>::Zero();      ///< b = c, the ellipsoid's centre
  Vec3<Scalar> radii = Vec3<Scalar>::Zero();          ///< semi-axes, largest first
  Scalar field = 0;         ///< F, the magnitude |m_b| on the fitted surface
  Scalar rms_residual = 0;  ///< RMS of |S·φ| − F, first order in the noise; rounding floor ≈ √ε·F
  Scalar spread = 0;        ///< smallest/largest variance of the samples (1 = isotropic cover)
  /// Second-smallest/largest eigenvalue of the normalised DᵀD: how well the 9 quadric directions
  /// other than the fitted one are excited (the smallest eigenvalue is the fit's residual).
  Scalar condition = 0;
  Scalar ambiguity = 1;  ///< [0, 1]: best/second-best quadric (detail::quadric_ambiguity)
  int samples = 0;
};

/// Sphere fit (hard iron only). Needs ≥ 4 samples not on one plane.
template <typename Scalar>
SphereFitResult<Scalar> solve_sphere(const SphereFitAccumulator<Scalar>& acc, const FitOptions<Scalar>& opt = {}) {
  using Mat4 = Eigen::Matrix<Scalar, 4, 4>;
  using V4 = Eigen::Matrix<Scalar, 4, 1>;
  SphereFitResult<Scalar> r;
  r.samples = acc.samples;
  if (acc.samples < 4) return r;
  r.status = FitStatus::Degenerate;
  const auto nz = detail::normalise<Scalar, 5>(acc);
  if (!nz.ok) return r;
  r.spread = nz.spread;
  // Regressor a = [2z; 1], target |z|²: normal matrix G·Σ[z;1][z;1]ᵀ·G, G = diag(2, 2, 2, 1).
  const V4 g(2, 2, 2, 1);
  const Mat4 nm = g.asDiagonal() * nz.scatter.template topLeftCorner<4, 4>() * g.asDiagonal();
  const V4 rhs = g.asDiagonal() * nz.scatter.template block<4, 1>(0, 4);
  const SymmetricEigen<Scalar, 4> ne = symmetric_eigen<Scalar, 4>(nm);
  r.condition = ne.values(0) / ne.values(3);
  if (!(r.spread >= opt.min_spread) || !(r.condition >= opt.min_condition)) return r;
  const V4 th = nm.ldlt().solve(rhs);
  const Vec3<Scalar> cz = th.template head<3>();
  const Scalar rz2 = th(3) + cz.squaredNorm();
  if (!(rz2 > 0)) return r;
  const Scalar rz = std::sqrt(rz2), n = nz.scatter(3, 3);
  const Scalar sse = std::max(Scalar(0), nz.scatter(4, 4) - th.dot(rhs));  // Σ(|z−c|² − r²)²
  r.center = nz.origin + nz.length * cz;
  r.radius = nz.length * rz;
  r.rms_residual = nz.length * std::sqrt(sse / n) / (2 * rz);  // |m−c| − r ≈ (|m−c|² − r²)/2r
  r.S.template leftCols<1>() = -r.center;
  r.status = FitStatus::Ok;
  return r;
}

/// Ellipsoid fit. `target_field` F > 0 sets |m_b| on the fitted surface (raw units); F ≤ 0 uses
/// the geometric mean of the semi-axes, so that det k = 1. Needs ≥ 10 samples covering 3-D.
template <typename Scalar>
EllipsoidFitResult<Scalar> solve_ellipsoid(const EllipsoidFitAccumulator<Scalar>& acc, Scalar target_field,
                                           const FitOptions<Scalar>& opt = {}) {
  using Mat6 = Eigen::Matrix<Scalar, 6, 6>;
  using V6 = Eigen::Matrix<Scalar, 6, 1>;
  using V10 = Eigen::Matrix<Scalar, 10, 1>;
  EllipsoidFitResult<Scalar> r;
  r.samples = acc.samples;
  if (acc.samples < 10) return r;
  r.status = FitStatus::Degenerate;
  const auto nz = detail::normalise<Scalar, 10>(acc);
  if (!nz.ok) return r;
  r.spread = nz.spread;
  const auto& sz = nz.scatter;
  const SymmetricEigen<Scalar, 10> se = symmetric_eigen<Scalar, 10>(sz);
  r.condition = se.values(1) / se.values(9);
  if (!(r.spread >= opt.min_spread) || !(r.condition >= opt.min_condition)) return r;
  r.ambiguity = detail::quadric_ambiguity<Scalar>(sz);
  if (!(r.ambiguity <= opt.max_ambiguity)) return r;

  // Accepts v if it is a real ellipsoid; sets A (positive definite), its eigensystem, centre, ρ.
  Mat3<Scalar> a;
  Vec3<Scalar> cz;
  Scalar rho = 0;
  SymmetricEigen<Scalar, 3> ae;
  auto accept = [&](V10 v) {
    if (!v.allFinite()) return false;
    a << v(0), v(5), v(4), v(5), v(1), v(3), v(4), v(3), v(2);
    if (a.trace() < 0) v = -v, a = -a;
    ae = symmetric_eigen<Scalar, 3>(a);
    const Vec3<Scalar> ev = ae.values;
    if (!(ev(0) > opt.min_condition * ev(2))) return false;
    const Mat3<Scalar>& u = ae.vectors;
    cz = -u * (u.transpose() * v.template segment<3>(6)).cwiseQuotient(ev);
    rho = cz.dot(a * cz) - v(9);
    if (!(rho > 0)) return false;
    const Scalar e2 = v.dot(sz * v) / (rho * rho);  // Σe², e = (m−c)ᵀE(m−c) − 1 ≈ 2(|m_b|/F − 1)
    r.rms_residual = std::sqrt(std::max(Scalar(0), e2) / sz(9, 9)) / 2;  // × F below
    return true;
  };

  // Li–Griffiths, M·v1 = λ·C1·v1, as a symmetric problem: with M = QΛQᵀ and w = Λ^½·Qᵀ·v1,
  // K·w = μ·w, K = Λ^-½·Qᵀ·C1·Q·Λ^-½, μ = 1/λ. K has the inertia of C1, one positive eigenvalue:
  // its eigenvector is the ellipsoid. Λ is floored at ε·max Λ: an exact fit makes M singular.
  const Eigen::LLT<Eigen::Matrix<Scalar, 4, 4>> s22(sz.template bottomRightCorner<4, 4>());
  bool ok = false;
  if (s22.info() == Eigen::Success) {
    const Eigen::Matrix<Scalar, 4, 6> s22i_s21 = s22.solve(sz.template bottomLeftCorner<4, 6>());
    const Mat6 m = sz.template topLeftCorner<6, 6>() - sz.template topRightCorner<6, 4>() * s22i_s21;
    const Mat3<Scalar> ones = Mat3<Scalar>::Ones(), eye = Mat3<Scalar>::Identity();
    Mat6 c1 = Mat6::Zero();
    c1 << ones - 2 * eye, Mat3<Scalar>::Zero(), Mat3<Scalar>::Zero(), -4 * eye;
    const SymmetricEigen<Scalar, 6> me = symmetric_eigen<Scalar, 6>(m);
    const Scalar lmax = me.values(5);
    if (lmax > 0 && std::isfinite(lmax)) {
      const V6 inv_root = me.values.cwiseMax(std::numeric_limits<Scalar>::epsilon() * lmax).cwiseSqrt().cwiseInverse();
      const Mat6 q_inv_root = me.vectors * inv_root.asDiagonal();
      const SymmetricEigen<Scalar, 6> ke = symmetric_eigen<Scalar, 6>(q_inv_root.transpose() * c1 * q_inv_root);
      const Scalar mu = ke.values(5);
      if (mu > 0) {
        const V6 v1 = q_inv_root * ke.vectors.col(5) / std::sqrt(mu);  // v1ᵀ·C1·v1 = 1
        V10 v;
        v << v1, -s22i_s21 * v1;
        ok = accept(v);
        if (ok) r.method = EllipsoidMethod::LiGriffiths;
      }
    }
  }
  if (!ok && (ok = accept(se.vectors.col(0)))) r.method = EllipsoidMethod::Unconstrained;
  if (!ok) {
    r.status = FitStatus::NotEllipsoid;
    return r;
  }

  // Surface in z: (z−cz)ᵀ(A/ρ)(z−cz) = 1, z = (m − origin)/length. eig(A) ascending → radii descending.
  const Vec3<Scalar> ez = ae.values / rho;
  r.radii = nz.length * ez.cwiseSqrt().cwiseInverse();
  const Scalar f = target_field > 0 ? target_field : std::cbrt(r.radii.prod());
  const Vec3<Scalar> w_ev = (f / nz.length) * ez.cwiseSqrt();  // eigenvalues of W
  const Mat3<Scalar>& u = ae.vectors;
  const Mat3<Scalar> w = u * w_ev.asDiagonal() * u.transpose();
  r.soft_iron = u * w_ev.cwiseInverse().asDiagonal() * u.transpose();
  r.hard_iron = nz.origin + nz.length * cz;
  r.field = f;
  r.rms_residual *= f;
  r.S.template leftCols<1>() = -w * r.hard_iron;
  r.S.template rightCols<3>() = w;
  r.status = FitStatus::Ok;
  return r;
}

/// Exact RMS of |S·[1; m]| − field over raw samples [first, last): a second pass, for checks.
template <typename Scalar, typename It> Scalar field_residual_rms(const Mat34<Scalar>& S, Scalar field, It first, It last) {
  Scalar sum = 0, n = 0;
  for (; first != last; ++first, ++n) sum += std::pow(compensate<Scalar>(S, *first).norm() - field, 2);
  return n > 0 ? std::sqrt(sum / n) : Scalar(0);
}

// The two solvers are among the costlier code to compile (fixed-size products and factorisations
// of up to 10×10, unrolled). Builds that link the application library define IRONCAL_CORE_INSTANCES
// and take them compiled once there (src/pipeline/fit_instances_*.cpp); header-only users instantiate them.
#define IRONCAL_FIT_INSTANCES(EXTERN, Scalar)                                                                   \
  EXTERN template SphereFitResult<Scalar> solve_sphere<Scalar>(const SphereFitAccumulator<Scalar>&,            \
                                                               const FitOptions<Scalar>&);                      \
  EXTERN template EllipsoidFitResult<Scalar> solve_ellipsoid<Scalar>(const EllipsoidFitAccumulator<Scalar>&, Scalar, \
                                                                     const FitOptions<Scalar>&);
#ifdef IRONCAL_CORE_INSTANCES
IRONCAL_FIT_INSTANCES(extern, double)
IRONCAL_FIT_INSTANCES(extern, float)
#endif

}  // namespace ironcal
