// The core's Jacobi eigensolver (ironcal/symmetric_eigen.hpp) on matrices of known spectrum.
#include "ironcal/symmetric_eigen.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

namespace {

using ironcal::symmetric_eigen;
using ironcal::SymmetricEigen;

/// A random orthogonal matrix: Gram–Schmidt (twice, for orthogonality to rounding) of a Gaussian one.
template <typename Scalar, int N> Eigen::Matrix<Scalar, N, N> random_orthogonal(std::mt19937& rng) {
  std::normal_distribution<double> g(0, 1);
  Eigen::Matrix<double, N, N> q;
  for (int i = 0; i < N; ++i)
    for (int j = 0; j < N; ++j) q(i, j) = g(rng);
  for (int pass = 0; pass < 2; ++pass)
    for (int j = 0; j < N; ++j) {
      for (int k = 0; k < j; ++k) q.col(j) -= q.col(k).dot(q.col(j)) * q.col(k);
      q.col(j).normalize();
    }
  return q.template cast<Scalar>();
}

/// A = Q·diag(λ)·Qᵀ for a random Q; λ spread over [−1, 1]·scale, the k-th repeated if `repeat`.
template <typename Scalar, int N> void expect_decomposes(int seed, double scale, bool repeat) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  Eigen::Matrix<Scalar, N, 1> lambda;
  for (int i = 0; i < N; ++i) lambda(i) = Scalar(scale * u(rng));
  if (repeat && N > 2) lambda(1) = lambda(0);
  const Eigen::Matrix<Scalar, N, N> q = random_orthogonal<Scalar, N>(rng);
  const Eigen::Matrix<Scalar, N, N> a = q * lambda.asDiagonal() * q.transpose();
  const SymmetricEigen<Scalar, N> e = symmetric_eigen<Scalar, N>(a);
  ASSERT_TRUE(e.converged);
  std::sort(lambda.data(), lambda.data() + N);
  const Scalar tol = Scalar(40 * N) * std::numeric_limits<Scalar>::epsilon() * lambda.cwiseAbs().maxCoeff();
  for (int i = 0; i < N; ++i) EXPECT_NEAR(e.values(i), lambda(i), tol) << "eigenvalue " << i << " of " << N;
  for (int i = 0; i + 1 < N; ++i) EXPECT_LE(e.values(i), e.values(i + 1));
  const Eigen::Matrix<Scalar, N, N> residual = a * e.vectors - e.vectors * e.values.asDiagonal();
  EXPECT_LE(residual.cwiseAbs().maxCoeff(), tol);
  const Eigen::Matrix<Scalar, N, N> gram = e.vectors.transpose() * e.vectors - Eigen::Matrix<Scalar, N, N>::Identity();
  EXPECT_LE(gram.cwiseAbs().maxCoeff(), Scalar(40 * N) * std::numeric_limits<Scalar>::epsilon());
}

template <typename Scalar> void expect_every_size(double scale, bool repeat) {
  for (int seed = 1; seed <= 5; ++seed) {
    expect_decomposes<Scalar, 2>(seed, scale, repeat);
    expect_decomposes<Scalar, 3>(seed, scale, repeat);
    expect_decomposes<Scalar, 4>(seed, scale, repeat);
    expect_decomposes<Scalar, 6>(seed, scale, repeat);
    expect_decomposes<Scalar, 9>(seed, scale, repeat);
    expect_decomposes<Scalar, 10>(seed, scale, repeat);
    expect_decomposes<Scalar, 17>(seed, scale, repeat);
  }
}

TEST(SymmetricEigen, KnownSpectraInDouble) { expect_every_size<double>(1.0, false); }
TEST(SymmetricEigen, KnownSpectraInFloat) { expect_every_size<float>(1.0, false); }
TEST(SymmetricEigen, RepeatedEigenvaluesAndLargeScale) {
  expect_every_size<double>(1e12, true);
  expect_every_size<float>(1e-6, true);
}

TEST(SymmetricEigen, DiagonalAndZeroInputsAreSortedUnrotated) {
  const SymmetricEigen<double, 3> d = symmetric_eigen<double, 3>(Eigen::Vector3d(3, -1, 2).asDiagonal().toDenseMatrix());
  EXPECT_TRUE(d.converged);
  EXPECT_EQ(d.values, Eigen::Vector3d(-1, 2, 3));
  EXPECT_EQ(d.vectors.col(0), Eigen::Vector3d::UnitY());
  EXPECT_EQ(d.vectors.col(2), Eigen::Vector3d::UnitX());
  const SymmetricEigen<float, 4> z = symmetric_eigen<float, 4>(Eigen::Matrix4f::Zero());
  EXPECT_TRUE(z.converged);
  EXPECT_EQ(z.values, Eigen::Vector4f::Zero());
  EXPECT_EQ(z.vectors, Eigen::Matrix4f::Identity());
}

// Jacobi's stopping rule is relative to the diagonal: a small eigenvalue of a graded matrix keeps
// its relative accuracy, which a solver accurate only to ε·‖A‖ would lose (here to ~1e-4).
TEST(SymmetricEigen, SmallEigenvalueOfAGradedMatrixIsRelativelyAccurate) {
  const long double a = 1, b = 1e-14L, c = 1e-12L;
  Eigen::Matrix2d m;
  m << double(a), double(b), double(b), double(c);
  const long double mean = (a + c) / 2, half = (a - c) / 2;
  const long double small = a * c / (mean + std::sqrt(half * half + b * b)) - b * b / (mean + std::sqrt(half * half + b * b));
  const SymmetricEigen<double, 2> e = symmetric_eigen<double, 2>(m);
  EXPECT_NEAR(e.values(0) / double(small), 1.0, 1e-14);
}

TEST(SymmetricEigen, NonFiniteInputGivesNonFiniteValues) {
  Eigen::Matrix3d m = Eigen::Matrix3d::Identity();
  for (double bad : {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    m(0, 1) = m(1, 0) = bad;
    const SymmetricEigen<double, 3> e = symmetric_eigen<double, 3>(m);
    EXPECT_FALSE(e.converged);
    EXPECT_FALSE(e.values.allFinite());
    EXPECT_FALSE(e.vectors.allFinite());
  }
}

}  // namespace
