// Pieces shared by the paper's two filters: the status of an update and the square-root
// covariance update that keeps P symmetric and positive definite (STYLE.md, item 5).
#pragma once

#include "ironcal/conventions.hpp"

#include <Eigen/Cholesky>
#include <cmath>

namespace ironcal {

/// What one measurement update did.
enum class UpdateStatus {
  Updated,            ///< the state and covariance took the sample
  Gated,              ///< the innovation failed the χ² gate: sample refused, state unchanged
  RefusedInnovation,  ///< innovation covariance not positive definite: refused, state unchanged
  NonFiniteInput,     ///< the sample or the attitude held NaN/Inf: refused, state unchanged
};

inline const char* to_string(UpdateStatus s) {
  switch (s) {
    case UpdateStatus::Updated: return "updated";
    case UpdateStatus::Gated: return "gated";
    case UpdateStatus::RefusedInnovation: return "refused (innovation covariance not positive definite)";
    case UpdateStatus::NonFiniteInput: return "refused (non-finite input)";
  }
  return "unknown";
}

/// Counters every filter state carries.
struct UpdateCounters {
  long updated = 0, gated = 0, refused = 0;
  void count(UpdateStatus s) {
    if (s == UpdateStatus::Updated) ++updated;
    else if (s == UpdateStatus::Gated) ++gated;
    else ++refused;
  }
};

/// One Kalman measurement update with isotropic noise σ² (eqs. 7–10: kf12's general 12-state
/// path; ekf14 has its own structured update) in Potter's square-root form: the filter carries
/// L with P = L·Lᵀ, so P stays symmetric and positive
/// semi-definite by construction, and float keeps the precision a covariance form loses when
/// P shrinks by the σ²/prior ratio (≈1e-6 here). The three components of the innovation are
/// processed one after the other with the same linearisation (H at the prior state), which is
/// algebraically the vector update of eq. (8) for diagonal noise.
/// `gate_chi2` > 0 refuses innovations with νᵀ(HPHᵀ+R)⁻¹ν above it (3 degrees of freedom).
template <typename Scalar, int N>
UpdateStatus kalman_update(Eigen::Matrix<Scalar, N, 1>& x, Eigen::Matrix<Scalar, N, N>& L,
                           const Eigen::Matrix<Scalar, 3, N>& H, const Vec3<Scalar>& innovation,
                           Scalar sigma, Scalar gate_chi2, Scalar* nis_out = nullptr) {
  if (!innovation.allFinite() || !H.allFinite()) return UpdateStatus::NonFiniteInput;
  const Scalar r = sigma * sigma;
  if (gate_chi2 > 0 || nis_out) {
    const Eigen::Matrix<Scalar, 3, N> HL = H * L;
    Mat3<Scalar> Sinn = HL * HL.transpose();
    Sinn.diagonal().array() += r;
    const Eigen::LLT<Mat3<Scalar>> llt(Sinn);
    if (llt.info() != Eigen::Success) return UpdateStatus::RefusedInnovation;
    const Scalar nis = innovation.dot(llt.solve(innovation));
    if (nis_out) *nis_out = nis;
    if (!std::isfinite(nis)) return UpdateStatus::RefusedInnovation;
    if (gate_chi2 > 0 && nis > gate_chi2) return UpdateStatus::Gated;
  }
  if (!(r > 0)) return UpdateStatus::RefusedInnovation;
  const Eigen::Matrix<Scalar, N, 1> x_prior = x;
  for (int i = 0; i < 3; ++i) {
    const Scalar nu = innovation(i) - H.row(i).dot(x - x_prior);
    const Eigen::Matrix<Scalar, N, 1> phi = L.transpose() * H.row(i).transpose();
    const Scalar alpha = phi.squaredNorm() + r;
    const Eigen::Matrix<Scalar, N, 1> K = (L * phi) / alpha;
    x += K * nu;
    const Scalar gamma = Scalar(1) / (Scalar(1) + std::sqrt(r / alpha));
    L.noalias() -= (gamma * K) * phi.transpose();
  }
  return UpdateStatus::Updated;
}

/// P = L·Lᵀ of a square-root covariance.
template <typename Scalar, int N>
Eigen::Matrix<Scalar, N, N> covariance_of(const Eigen::Matrix<Scalar, N, N>& L) {
  return L * L.transpose();
}

}  // namespace ironcal
