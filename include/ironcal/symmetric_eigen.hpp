// Eigenvalues and eigenvectors of a small symmetric matrix, by the cyclic Jacobi method
// (Golub & Van Loan, "Matrix Computations", 4th ed., §8.5.2–8.5.3).
//
// Each rotation J(p, q, θ) zeroes the pair a_pq = a_qp of A ← JᵀAJ; a sweep visits every pair once
// and the off-diagonal mass falls quadratically once it is small, so N ≤ 17 takes 5–10 sweeps.
// A pair is skipped once |a_pq| ≤ ε·√(|a_pp|·|a_qq|) (or below ε²·max|A|): the eigenvalues then have
// an error of order ε relative to each one, not only ε·‖A‖.
//
// Why not Eigen's SelfAdjointEigenSolver: for fixed sizes it unrolls a Householder
// tridiagonalisation and an implicit QL iteration, which costs the compiler seconds for every size
// and scalar it is instantiated with (docs/performance.md, "Build time"); this is a few plain
// loops. Fixed size, no heap, no exceptions.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <limits>

namespace ironcal {

template <typename Scalar, int N> struct SymmetricEigen {
  Eigen::Matrix<Scalar, N, 1> values;   ///< ascending
  Eigen::Matrix<Scalar, N, N> vectors;  ///< orthonormal columns; column i belongs to values(i)
  bool converged = false;               ///< false for non-finite input (NaN values) or if the sweeps ran out
};

/// The eigen-decomposition of the symmetric part (A + Aᵀ)/2 of `a_in`: a matrix formed by products
/// is symmetric only to rounding.
template <typename Scalar, int N> SymmetricEigen<Scalar, N> symmetric_eigen(const Eigen::Matrix<Scalar, N, N>& a_in) {
  constexpr int kMaxSweeps = 60;  // quadratic convergence needs ~10
  const Scalar eps = std::numeric_limits<Scalar>::epsilon();
  SymmetricEigen<Scalar, N> r;
  // Plain arrays and loops: Eigen's fixed-size expressions would be instantiated (and unrolled) anew
  // for every size and scalar.
  Scalar a[N][N], v[N][N];
  Scalar max_abs = 0;
  bool finite = true;
  for (int i = 0; i < N; ++i)
    for (int j = 0; j < N; ++j) {
      a[i][j] = (a_in(i, j) + a_in(j, i)) / 2;
      v[i][j] = i == j ? 1 : 0;
      finite = finite && std::isfinite(a_in(i, j));
      max_abs = std::max(max_abs, std::abs(a[i][j]));
    }
  if (!finite) {
    r.values.setConstant(std::numeric_limits<Scalar>::quiet_NaN());
    r.vectors.setConstant(std::numeric_limits<Scalar>::quiet_NaN());
    return r;
  }
  const Scalar floor = eps * eps * max_abs;
  for (int sweep = 0; sweep < kMaxSweeps && !r.converged; ++sweep) {
    r.converged = true;
    for (int p = 0; p < N - 1; ++p) {
      for (int q = p + 1; q < N; ++q) {
        const Scalar apq = a[p][q];
        if (!(std::abs(apq) > floor) ||
            !(std::abs(apq) > eps * std::sqrt(std::abs(a[p][p])) * std::sqrt(std::abs(a[q][q]))))
          continue;
        r.converged = false;
        // The rotation's tangent t = tan θ, the smaller root of t² + 2τt − 1 = 0 (|θ| ≤ π/4).
        const Scalar tau = (a[q][q] - a[p][p]) / (2 * apq);
        const Scalar t = std::abs(tau) > 1 / eps ? 1 / (2 * tau)
                                                  : (tau >= 0 ? 1 : -1) / (std::abs(tau) + std::sqrt(1 + tau * tau));
        const Scalar c = 1 / std::sqrt(1 + t * t), s = t * c;
        // A ← Jᵀ·A·J, J = [c s; −s c] in rows and columns p, q: the diagonal by Rutishauser's
        // updates a_pp − t·a_pq, a_qq + t·a_pq (two roundings), the rest of rows/columns p, q rotated.
        a[p][p] -= t * apq;
        a[q][q] += t * apq;
        a[p][q] = a[q][p] = 0;
        for (int k = 0; k < N; ++k) {
          if (k == p || k == q) continue;
          const Scalar akp = a[k][p], akq = a[k][q];
          a[k][p] = a[p][k] = c * akp - s * akq;
          a[k][q] = a[q][k] = s * akp + c * akq;
        }
        for (int k = 0; k < N; ++k) {  // V ← V·J
          const Scalar vkp = v[k][p], vkq = v[k][q];
          v[k][p] = c * vkp - s * vkq;
          v[k][q] = s * vkp + c * vkq;
        }
      }
    }
  }
  int order[N];  // selection sort of the eigenvalues, ascending
  for (int i = 0; i < N; ++i) order[i] = i;
  for (int i = 0; i < N - 1; ++i) {
    int m = i;
    for (int j = i + 1; j < N; ++j)
      if (a[order[j]][order[j]] < a[order[m]][order[m]]) m = j;
    std::swap(order[i], order[m]);
  }
  for (int j = 0; j < N; ++j) {
    r.values(j) = a[order[j]][order[j]];
    for (int i = 0; i < N; ++i) r.vectors(i, j) = v[i][order[j]];
  }
  return r;
}

}  // namespace ironcal
