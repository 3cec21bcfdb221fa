// Tests of the attitude-independent baselines (ellipsoid_fit.hpp): a known distortion m = k·m_b + b
// applied to fields on a sphere of radius F is recovered over 20 seeds; coverage that cannot
// determine the surface (one or two rotation axes) is refused; float agrees with double.
#include "ironcal/ellipsoid_fit.hpp"

#include <gtest/gtest.h>

#include <random>
#include <vector>

namespace {

using namespace ironcal;
using V3 = Vec3<double>;
using M3 = Mat3<double>;

constexpr double kField = 50;    // F = |m_b|, log units
constexpr double kNoise = 0.25;  // per-axis σ of the raw samples (0.5% of F)
constexpr int kSeeds = 20;

struct Distortion {
  M3 k;
  V3 b;
};

// Symmetric soft iron (±15% scale, ±8% off-diagonal) and hard iron within ±20 units.
Distortion random_distortion(std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-1, 1);
  M3 k = M3::Identity();
  for (int i = 0; i < 3; ++i) {
    k(i, i) += 0.15 * u(rng);
    for (int j = i + 1; j < 3; ++j) k(i, j) = k(j, i) = 0.08 * u(rng);
  }
  return {k, V3(20 * u(rng), 20 * u(rng), 20 * u(rng))};
}

V3 gaussian(std::mt19937& rng) {
  std::normal_distribution<double> n;
  return V3(n(rng), n(rng), n(rng));
}

// Raw samples of fields with uniform directions on the sphere of radius kField.
std::vector<V3> sphere_samples(std::mt19937& rng, const Distortion& d, int n, double noise) {
  std::vector<V3> out;
  for (int i = 0; i < n; ++i) out.push_back(distort<double>(d.k, d.b, kField * gaussian(rng).normalized()) + noise * gaussian(rng));
  return out;
}

// Raw samples of a full turn about the body's z axis, tilted by `tilt` (rad) about x: a circle.
void append_turn(std::vector<V3>& out, std::mt19937& rng, const Distortion& d, double tilt, double noise) {
  const V3 m_nav(0, kField * std::cos(1.0), -kField * std::sin(1.0));  // inclination 57°
  for (int i = 0; i < 200; ++i) {
    const M3 r_b2t = (Eigen::AngleAxisd(2 * kPi<double> * i / 200, V3::UnitZ()) * Eigen::AngleAxisd(tilt, V3::UnitX()))
                         .toRotationMatrix();
    out.push_back(distort<double>(d.k, d.b, r_b2t.transpose() * m_nav) + noise * gaussian(rng));
  }
}

template <typename Acc, typename Scalar = double> Acc accumulate(const std::vector<V3>& samples) {
  Acc acc;
  for (const V3& m : samples) acc.add(m.cast<Scalar>());
  return acc;
}

EllipsoidFitResult<double> fit(const std::vector<V3>& samples, double target = kField) {
  return solve_ellipsoid(accumulate<EllipsoidFitAccumulator<double>>(samples), target);
}

template <typename Derived> double max_abs(const Eigen::MatrixBase<Derived>& m) { return m.cwiseAbs().maxCoeff(); }

TEST(EllipsoidFit, RecoversSoftAndHardIronOver20Seeds) {
  for (int seed = 1; seed <= kSeeds; ++seed) {
    SCOPED_TRACE(seed);
    std::mt19937 rng(seed);
    const Distortion d = random_distortion(rng);
    const std::vector<V3> samples = sphere_samples(rng, d, 500, kNoise);
    const auto r = fit(samples);
    ASSERT_EQ(r.status, FitStatus::Ok) << to_string(r.status);
    EXPECT_EQ(r.method, EllipsoidMethod::LiGriffiths);
    EXPECT_EQ(r.samples, 500);
    EXPECT_LT((r.hard_iron - d.b).norm(), 0.15);  // 0.3% of F; the estimate's σ is ~0.03
    // For symmetric k, W = k⁻¹ exactly when target = F: W·k = I.
    const M3 w = r.S.rightCols<3>();
    EXPECT_LT(max_abs(w * d.k - M3::Identity()), 0.01);
    EXPECT_LT(max_abs(r.soft_iron - d.k), 0.01);
    EXPECT_LT(max_abs(r.S - s_from_soft_hard<double>(r.soft_iron, r.hard_iron)), 1e-9);
    EXPECT_DOUBLE_EQ(r.field, kField);
    // The residual is the noise's radial part (σ scaled by k⁻¹), and the first-order estimate
    // agrees with the exact second pass.
    const double exact = field_residual_rms<double>(r.S, kField, samples.begin(), samples.end());
    EXPECT_NEAR(r.rms_residual, exact, 0.05 * exact);
    EXPECT_GT(exact, 0.7 * kNoise);
    EXPECT_LT(exact, 1.4 * kNoise);
    EXPECT_GT(r.spread, 0.2);
    EXPECT_GT(r.condition, 1e-3);
    EXPECT_LT(r.ambiguity, 0.01);
    // Semi-axes: F times the eigenvalues of k, largest first.
    const V3 axes = kField * symmetric_eigen<double, 3>(d.k).values.reverse();
    EXPECT_LT((r.radii - axes).cwiseAbs().maxCoeff(), 0.3);
  }
}

TEST(EllipsoidFit, ExactOnNoiseFreeData) {
  for (int seed = 1; seed <= kSeeds; ++seed) {
    SCOPED_TRACE(seed);
    std::mt19937 rng(seed);
    const Distortion d = random_distortion(rng);
    const auto r = fit(sphere_samples(rng, d, 100, 0));
    ASSERT_EQ(r.status, FitStatus::Ok);
    EXPECT_EQ(r.method, EllipsoidMethod::LiGriffiths);  // M is singular to rounding: its floor
    EXPECT_LT((r.hard_iron - d.b).norm(), 1e-9);
    EXPECT_LT(max_abs(r.S.rightCols<3>() * d.k - M3::Identity()), 1e-10);
    EXPECT_LT(r.rms_residual, 1e-5);  // floor √ε·F: a small quadratic form from the sums
  }
}

TEST(EllipsoidFit, GeometricMeanTargetGivesUnitDeterminant) {
  for (int seed = 1; seed <= kSeeds; ++seed) {
    SCOPED_TRACE(seed);
    std::mt19937 rng(seed);
    const Distortion d = random_distortion(rng);
    const auto r = fit(sphere_samples(rng, d, 500, kNoise), 0.0);
    ASSERT_EQ(r.status, FitStatus::Ok);
    const double g = std::cbrt(d.k.determinant());  // W = (F_target/F)·k⁻¹, F_target = F·g
    EXPECT_NEAR(r.soft_iron.determinant(), 1.0, 1e-9);
    EXPECT_NEAR(r.field, kField * g, 0.1);
    EXPECT_LT(max_abs(r.S.rightCols<3>() * d.k - g * M3::Identity()), 0.01);
    EXPECT_LT((r.hard_iron - d.b).norm(), 0.15);
  }
}

TEST(EllipsoidFit, AxesUpToTwoToOneAreExact) {
  std::mt19937 rng(7);
  const Distortion d{V3(1.3, 1.0, 0.66).asDiagonal(), V3(5, -3, 2)};  // the 4J − I² > 0 limit
  const auto r = fit(sphere_samples(rng, d, 200, 0));
  ASSERT_EQ(r.status, FitStatus::Ok);
  EXPECT_LT((r.hard_iron - d.b).norm(), 1e-9);
  EXPECT_LT(max_abs(r.soft_iron - d.k), 1e-9);
}

TEST(EllipsoidFit, FloatMatchesDoubleOver20Seeds) {
  for (int seed = 1; seed <= kSeeds; ++seed) {
    SCOPED_TRACE(seed);
    std::mt19937 rng(seed);
    Distortion d = random_distortion(rng);
    if (seed % 2 == 0) d.b *= 50;  // |b| up to 1000 ≫ F: the accumulator's shift keeps float usable
    const std::vector<V3> samples = sphere_samples(rng, d, 500, kNoise);
    const auto rd = fit(samples);
    const auto rf = solve_ellipsoid(accumulate<EllipsoidFitAccumulator<float>, float>(samples), float(kField));
    ASSERT_EQ(rd.status, FitStatus::Ok);
    ASSERT_EQ(rf.status, FitStatus::Ok);
    EXPECT_LT((rf.hard_iron.cast<double>() - rd.hard_iron).norm(), 0.02);
    EXPECT_LT(max_abs(rf.soft_iron.cast<double>() - rd.soft_iron), 2e-4);
    EXPECT_LT((rf.hard_iron.cast<double>() - d.b).norm(), 0.15);
    EXPECT_NEAR(rf.rms_residual, rd.rms_residual, 0.1 * rd.rms_residual);
  }
}

TEST(EllipsoidFit, SingleAxisRotationIsDegenerate) {
  for (int seed = 1; seed <= kSeeds; ++seed) {
    SCOPED_TRACE(seed);
    std::mt19937 rng(seed);
    const Distortion d = random_distortion(rng);
    std::vector<V3> samples;
    append_turn(samples, rng, d, 0.5 * (seed % 3), seed % 2 ? kNoise : 0.0);
    const auto r = fit(samples);
    EXPECT_EQ(r.status, FitStatus::Degenerate) << to_string(r.status);
    EXPECT_LT(r.spread, 1e-3);
    EXPECT_EQ(solve_sphere(accumulate<SphereFitAccumulator<double>>(samples)).status, FitStatus::Degenerate);
    EXPECT_EQ(solve_ellipsoid(accumulate<EllipsoidFitAccumulator<float>, float>(samples), float(kField)).status,
              FitStatus::Degenerate);
  }
}

// Level turn plus a turn tilted 30° (the attitude-aided procedure): two circles, which a pair of
// planes fits as well as any ellipsoid through them. Refused, with or without noise.
TEST(EllipsoidFit, TwoAxisRotationIsDegenerate) {
  for (int seed = 1; seed <= kSeeds; ++seed) {
    SCOPED_TRACE(seed);
    std::mt19937 rng(seed);
    const Distortion d = random_distortion(rng);
    const double noise = seed % 2 ? kNoise : 0.0;
    std::vector<V3> samples;
    append_turn(samples, rng, d, 0.0, noise);
    append_turn(samples, rng, d, kPi<double> / 6, noise);
    const auto r = fit(samples);
    EXPECT_EQ(r.status, FitStatus::Degenerate) << to_string(r.status);
    EXPECT_GT(r.spread, 1e-2);  // not planar: refused by condition (exact) or ambiguity (noisy)
    if (noise > 0) {
      EXPECT_GT(r.ambiguity, 0.5);
    }
    // A third turn (tilted the other way) determines the ellipsoid, if weakly (10% of F at 0.5% noise).
    append_turn(samples, rng, d, -kPi<double> / 4, noise);
    const auto r3 = fit(samples);
    ASSERT_EQ(r3.status, FitStatus::Ok) << to_string(r3.status);
    EXPECT_LT((r3.hard_iron - d.b).norm(), noise > 0 ? 0.1 * kField : 1e-8);
  }
}

TEST(EllipsoidFit, TooFewSamples) {
  std::mt19937 rng(3);
  const Distortion d = random_distortion(rng);
  const std::vector<V3> samples = sphere_samples(rng, d, 10, 0);
  EXPECT_EQ(fit({}).status, FitStatus::TooFewSamples);
  const auto r9 = fit(std::vector<V3>(samples.begin(), samples.begin() + 9));
  EXPECT_EQ(r9.status, FitStatus::TooFewSamples);
  EXPECT_EQ(r9.samples, 9);
  EXPECT_EQ(r9.S, identity_calibration<double>());
  const auto r10 = fit(samples);  // ten generic points determine the quadric
  ASSERT_EQ(r10.status, FitStatus::Ok);
  EXPECT_LT((r10.hard_iron - d.b).norm(), 1e-6);
}

TEST(EllipsoidFit, CoincidentSamplesAreDegenerate) {
  EXPECT_EQ(fit(std::vector<V3>(50, V3(10, 20, 30))).status, FitStatus::Degenerate);
}

TEST(EllipsoidFit, IgnoresNonFiniteSamples) {
  std::mt19937 rng(5);
  const std::vector<V3> samples = sphere_samples(rng, random_distortion(rng), 200, kNoise);
  EllipsoidFitAccumulator<double> acc = accumulate<EllipsoidFitAccumulator<double>>(samples);
  const auto before = solve_ellipsoid(acc, kField);
  EXPECT_FALSE(acc.add(V3(std::nan(""), 0, 0)));
  EXPECT_FALSE(acc.add(V3(0, std::numeric_limits<double>::infinity(), 0)));
  EXPECT_EQ(acc.samples, 200);
  EXPECT_EQ(solve_ellipsoid(acc, kField).S, before.S);
}

TEST(EllipsoidFit, CopiedAccumulatorResumesBitExactly) {
  std::mt19937 rng(9);
  const std::vector<V3> samples = sphere_samples(rng, random_distortion(rng), 300, kNoise);
  EllipsoidFitAccumulator<double> a, saved;
  for (int i = 0; i < 300; ++i) {
    a.add(samples[i]);
    if (i == 149) saved = a;
  }
  EllipsoidFitAccumulator<double> b = saved;
  for (int i = 150; i < 300; ++i) b.add(samples[i]);
  EXPECT_EQ(solve_ellipsoid(a, kField).S, solve_ellipsoid(b, kField).S);
  b.reset();
  EXPECT_EQ(b.samples, 0);
  EXPECT_EQ(solve_ellipsoid(b, kField).status, FitStatus::TooFewSamples);
}

TEST(SphereFit, RecoversHardIronOver20Seeds) {
  for (int seed = 1; seed <= kSeeds; ++seed) {
    SCOPED_TRACE(seed);
    std::mt19937 rng(seed);
    Distortion d = random_distortion(rng);
    d.k.setIdentity();
    const std::vector<V3> samples = sphere_samples(rng, d, 500, kNoise);
    const auto r = solve_sphere(accumulate<SphereFitAccumulator<double>>(samples));
    ASSERT_EQ(r.status, FitStatus::Ok) << to_string(r.status);
    EXPECT_LT((r.center - d.b).norm(), 0.15);
    EXPECT_NEAR(r.radius, kField, 0.1);
    EXPECT_EQ(r.S.rightCols<3>(), M3::Identity());
    EXPECT_LT((r.S.col(0) + d.b).norm(), 0.15);
    const double exact = field_residual_rms<double>(r.S, r.radius, samples.begin(), samples.end());
    EXPECT_NEAR(r.rms_residual, exact, 0.05 * exact);
    EXPECT_NEAR(exact, kNoise, 0.3 * kNoise);
    EXPECT_GT(r.condition, 0.1);
    const auto rf = solve_sphere(accumulate<SphereFitAccumulator<float>, float>(samples));
    ASSERT_EQ(rf.status, FitStatus::Ok);
    EXPECT_LT((rf.center.cast<double>() - r.center).norm(), 0.01);
    EXPECT_NEAR(rf.radius, r.radius, 0.01);
  }
}

TEST(SphereFit, ExactOnNoiseFreeDataAndTooFewSamples) {
  std::mt19937 rng(11);
  Distortion d = random_distortion(rng);
  d.k.setIdentity();
  const std::vector<V3> samples = sphere_samples(rng, d, 4, 0);
  const auto r = solve_sphere(accumulate<SphereFitAccumulator<double>>(samples));
  ASSERT_EQ(r.status, FitStatus::Ok);
  EXPECT_LT((r.center - d.b).norm(), 1e-9);
  EXPECT_NEAR(r.radius, kField, 1e-9);
  const auto r3 = solve_sphere(accumulate<SphereFitAccumulator<double>>({samples.begin(), samples.begin() + 3}));
  EXPECT_EQ(r3.status, FitStatus::TooFewSamples);
  EXPECT_EQ(r3.samples, 3);
}

TEST(SphereFit, StatusStrings) {
  for (FitStatus s : {FitStatus::Ok, FitStatus::TooFewSamples, FitStatus::Degenerate, FitStatus::NotEllipsoid})
    EXPECT_GT(std::string(to_string(s)).size(), 1u);
  EXPECT_STRNE(to_string(FitStatus::Ok), to_string(FitStatus::Degenerate));
}

}  // namespace
