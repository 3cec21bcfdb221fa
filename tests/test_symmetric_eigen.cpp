// The core's Jacobi eigensolver (ironcal/symmetric_eigen.hpp) on matrices of known spectrum.
#include "ironcal/symmetric_eigen.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

namespace {

using ironcal::symmetric_eigen;
using ironcal::SymmetricEigen;

// Only the solver is instantiated per size and scalar. The matrices around it are dynamic, in
// double, and multiplied by plain loops: Eigen's products, unrolled for 14 sizes or instantiated as
// its general kernels, took most of this file's compile time.
using Matrix = Eigen::MatrixXd;

/// A random orthogonal matrix: Gram–Schmidt (twice, for orthogonality to rounding) of a Gaussian one.
Matrix random_orthogonal(int n, std::mt19937& rng) {
  std::normal_distribution<double> g(0, 1);
  Matrix q(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) q(i, j) = g(rng);
  for (int pass = 0; pass < 2; ++pass)
    for (int j = 0; j < n; ++j) {
      for (int k = 0; k < j; ++k) q.col(j) -= q.col(k).dot(q.col(j)) * q.col(k);
      q.col(j).normalize();
    }
  return q;
}

/// Q·diag(λ)·Qᵀ.
Matrix with_spectrum(const Matrix& q, const std::vector<double>& lambda) {
  const Eigen::Index n = q.rows();
  Matrix a = Matrix::Zero(n, n);
  for (Eigen::Index i = 0; i < n; ++i)
    for (Eigen::Index j = 0; j < n; ++j)
      for (Eigen::Index k = 0; k < n; ++k) a(i, j) += q(i, k) * lambda[size_t(k)] * q(j, k);
  return a;
}

/// The decomposition (values, vectors) of `a` (already rounded to the solver's scalar) against its
/// known spectrum `lambda`: the eigenvalues, their order, ‖A·V − V·Λ‖ and ‖VᵀV − I‖.
void expect_decomposition_of(const Matrix& a, std::vector<double> lambda, const Matrix& values, const Matrix& vectors,
                             double eps) {
  const Eigen::Index n = a.rows();
  std::sort(lambda.begin(), lambda.end());
  const double scale = std::max(std::abs(lambda.front()), std::abs(lambda.back()));
  const double tol = 40.0 * double(n) * eps * scale;
  for (Eigen::Index i = 0; i < n; ++i) EXPECT_NEAR(values(i), lambda[size_t(i)], tol) << "eigenvalue " << i << " of " << n;
  for (Eigen::Index i = 0; i + 1 < n; ++i) EXPECT_LE(values(i), values(i + 1));
  double residual = 0, gram = 0;
  for (Eigen::Index i = 0; i < n; ++i)
    for (Eigen::Index j = 0; j < n; ++j) {
      double av = 0, vv = 0;
      for (Eigen::Index k = 0; k < n; ++k) {
        av += a(i, k) * vectors(k, j);
        vv += vectors(k, i) * vectors(k, j);
      }
      residual = std::max(residual, std::abs(av - vectors(i, j) * values(j)));
      gram = std::max(gram, std::abs(vv - (i == j ? 1.0 : 0.0)));
    }
  EXPECT_LE(residual, tol);
  EXPECT_LE(gram, 40.0 * double(n) * eps);
}

/// A = Q·diag(λ)·Qᵀ for a random Q; λ spread over [−1, 1]·scale, the first two equal if `repeat`.
template <typename Scalar, int N> void expect_decomposes(int seed, double scale, bool repeat) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<double> lambda(N);
  for (double& l : lambda) l = double(Scalar(scale * u(rng)));
  if (repeat && N > 2) lambda[1] = lambda[0];
  const Eigen::Matrix<Scalar, N, N> a = with_spectrum(random_orthogonal(N, rng), lambda).cast<Scalar>();
  const SymmetricEigen<Scalar, N> e = symmetric_eigen<Scalar, N>(a);
  ASSERT_TRUE(e.converged);
  expect_decomposition_of(a.template cast<double>(), lambda, e.values.template cast<double>(),
                          e.vectors.template cast<double>(), double(std::numeric_limits<Scalar>::epsilon()));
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
