// The bias chain (strapdown.hpp) against a true re-integration of the gyro with the changed bias.
#include "pipeline/attitude.hpp"
#include "pipeline/calibrate.hpp"
#include "sim/simulate.hpp"

#include <gtest/gtest.h>

using namespace ironcal;
using namespace ironcal::app;

namespace {

double angle_between(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  return quat_log<double>(a.conjugate() * b).norm();
}

struct Stream {
  Log log;
  Alignment al;
  std::vector<Observation> obs;  // integrated with the static period's bias
};

Stream simulated_stream(unsigned seed) {
  SimConfig cfg;
  cfg.seed = seed;
  Stream s;
  s.log = simulate(cfg, nullptr);
  s.al = align_on_static_start(s.log, AttitudeOptions{});
  s.obs = integrate_observations(s.log, s.al, s.al.gyro_bias, AttitudeOptions{}).obs;
  return s;
}

}  // namespace

TEST(BiasChain, MatchesReintegrationWithTheChangedBias) {
  const Stream st = simulated_stream(5);
  const std::vector<Observation>& base = st.obs;
  for (const Eigen::Vector3d db : {Eigen::Vector3d(2e-3, -1e-3, 3e-3), Eigen::Vector3d(-1e-2, 5e-3, 0)}) {
    const std::vector<Observation> exact =
        integrate_observations(st.log, st.al, st.al.gyro_bias + db, AttitudeOptions{}).obs;
    ASSERT_EQ(exact.size(), base.size());
    BiasCorrectionChain<double> chain(db);
    double worst_angle = 0, worst_g = 0, first_order = 0;
    for (size_t i = 0; i < base.size(); ++i) {
      chain.next(base[i].q_b2t, base[i].bias_sensitivity);
      worst_angle = std::max(worst_angle, angle_between(chain.q, exact[i].q_b2t));
      worst_g = std::max(worst_g, (chain.G - exact[i].bias_sensitivity).norm() / exact[i].bias_sensitivity.norm());
      // The whole-log first-order model Exp(−G·Δb)·R⁰ for comparison.
      const Eigen::Quaterniond lin = quat_exp<double>(-(base[i].bias_sensitivity * db)) * base[i].q_b2t;
      first_order = std::max(first_order, angle_between(lin, exact[i].q_b2t));
    }
    // Measured: chain 2.6e-8 / 1.0e-7 rad; the whole-log first-order model 2.1e-3 / 1.8e-2 rad.
    EXPECT_LT(worst_angle, 1e-6) << "Δb = " << db.transpose();
    EXPECT_LT(worst_g, 1e-3) << "Δb = " << db.transpose();
    EXPECT_GT(first_order, 100 * worst_angle) << "the test must exercise a large G·Δb";
  }
}

TEST(BiasChain, ZeroChangeReproducesTheStream) {
  const std::vector<Observation> base = simulated_stream(6).obs;
  BiasCorrectionChain<double> chain(Eigen::Vector3d::Zero());
  double worst = 0;
  for (const Observation& o : base) {
    chain.next(o.q_b2t, o.bias_sensitivity);
    worst = std::max(worst, angle_between(chain.q, o.q_b2t));
  }
  EXPECT_LT(worst, 1e-12);
}

// An attitude only drawn (the report's page) skips G: the same observations but G, which is zero.
TEST(BiasChain, StreamWithoutBiasSensitivityHasTheSameAttitudes) {
  const Stream st = simulated_stream(7);
  AttitudeOptions drawn;
  drawn.bias_sensitivity = false;
  const std::vector<Observation> plain = integrate_observations(st.log, st.al, st.al.gyro_bias, drawn).obs;
  ASSERT_EQ(plain.size(), st.obs.size());
  double largest_g = 0;
  for (size_t i = 0; i < plain.size(); ++i) {
    ASSERT_EQ(plain[i].q_b2t.coeffs(), st.obs[i].q_b2t.coeffs()) << i;
    ASSERT_EQ(plain[i].omega, st.obs[i].omega) << i;
    ASSERT_EQ(plain[i].t, st.obs[i].t) << i;
    EXPECT_EQ(plain[i].bias_sensitivity, Eigen::Matrix3d::Zero()) << i;
    largest_g = std::max(largest_g, st.obs[i].bias_sensitivity.norm());
  }
  EXPECT_GT(largest_g, 1.0);  // the full stream's G is not zero: the comparison means something
}

// A common gyro scale change: the chain against the gyro re-integrated with its rates scaled, and
// its sensitivity g against a finite difference of the chain.
TEST(BiasChain, MatchesReintegrationWithTheGyroScaled) {
  const Stream st = simulated_stream(7);
  const double ds = 0.006;
  Log scaled = st.log;
  for (ImuSample& s : scaled.imu) s.gyro *= 1 + ds;
  const std::vector<Observation> exact =
      integrate_observations(scaled, st.al, (1 + ds) * st.al.gyro_bias, AttitudeOptions{}).obs;
  ASSERT_EQ(exact.size(), st.obs.size());
  const double h = 1e-6;
  const GyroCorrection<double> unit = GyroCorrection<double>::Unit(0);  // δs
  BiasCorrectionChain<double> chain(Eigen::Vector3d::Zero(), ds * unit), nudged(Eigen::Vector3d::Zero(), (ds + h) * unit);
  double worst_angle = 0, worst_g = 0, unscaled = 0, g_max = 0;
  for (size_t i = 0; i < st.obs.size(); ++i) {
    chain.next(st.obs[i].q_b2t, st.obs[i].bias_sensitivity);
    nudged.next(st.obs[i].q_b2t, st.obs[i].bias_sensitivity);
    worst_angle = std::max(worst_angle, angle_between(chain.q, exact[i].q_b2t));
    unscaled = std::max(unscaled, angle_between(st.obs[i].q_b2t, exact[i].q_b2t));
    const Eigen::Vector3d g_numeric = quat_log<double>(nudged.q * chain.q.conjugate()) / h;
    worst_g = std::max(worst_g, (g_numeric - chain.g.col(0)).norm());
    g_max = std::max(g_max, chain.g.col(0).norm());
  }
  EXPECT_LT(worst_angle, 1e-4 * unscaled + 1e-7);
  EXPECT_GT(unscaled, 1e-2) << "the test must exercise a visible scale change";
  EXPECT_LT(worst_g, 1e-3 * g_max);
}

// --gyro-scale recovers a gyro that reads 0.5 % high: the rate is (1 + δs)× the gyro's, δs = 1/1.005 − 1.
TEST(BiasChain, RefinedEstimatesAGyroScaleError) {
  SimConfig cfg;
  cfg.seed = 3;
  Log log = simulate(cfg, nullptr);
  for (ImuSample& s : log.imu) s.gyro *= 1.005;
  CalibrateOptions opt;
  opt.refined.estimate_gyro_scale = true;
  const CalibrationResult r = calibrate(log, opt);
  ASSERT_TRUE(r.gyro_scale_correction && r.gyro_scale_correction_sigma);
  std::printf("gyro scale correction %.5f ± %.5f (true %.5f)\n", *r.gyro_scale_correction, *r.gyro_scale_correction_sigma,
              1 / 1.005 - 1);
  EXPECT_NEAR(*r.gyro_scale_correction, 1 / 1.005 - 1, std::max(4 * *r.gyro_scale_correction_sigma, 2e-4));
  EXPECT_LT(*r.gyro_scale_correction_sigma, 1e-3);
  EXPECT_FALSE(calibrate(log, CalibrateOptions{}).gyro_scale_correction);  // off by default
}

// A general gyro rate correction E (scale factors and axis non-orthogonality): the chain against
// the gyro re-integrated with its rates times (I + E), and each coefficient's sensitivity g_k
// against a finite difference of the chain.
TEST(BiasChain, MatchesReintegrationWithTheGyroMatrix) {
  const Stream st = simulated_stream(7);
  GyroCorrection<double> e;
  e << 0.004, -0.003, 0.002, 0.005, -0.004, 0.003;
  const Eigen::Matrix3d M = Eigen::Matrix3d::Identity() + gyro_rate_correction<double>(e);
  Log corrected = st.log;
  for (ImuSample& s : corrected.imu) s.gyro = M * s.gyro;
  const std::vector<Observation> exact =
      integrate_observations(corrected, st.al, M * st.al.gyro_bias, AttitudeOptions{}).obs;
  ASSERT_EQ(exact.size(), st.obs.size());
  const double h = 1e-6;
  BiasCorrectionChain<double> chain(Eigen::Vector3d::Zero(), e);
  std::vector<BiasCorrectionChain<double>> nudged;
  for (int k = 0; k < 6; ++k) nudged.emplace_back(Eigen::Vector3d::Zero(), e + h * GyroCorrection<double>::Unit(k));
  double worst_angle = 0, uncorrected = 0, worst_g = 0, g_max = 0;
  for (size_t i = 0; i < st.obs.size(); ++i) {
    chain.next(st.obs[i].q_b2t, st.obs[i].bias_sensitivity);
    worst_angle = std::max(worst_angle, angle_between(chain.q, exact[i].q_b2t));
    uncorrected = std::max(uncorrected, angle_between(st.obs[i].q_b2t, exact[i].q_b2t));
    for (int k = 0; k < 6; ++k) {
      nudged[k].next(st.obs[i].q_b2t, st.obs[i].bias_sensitivity);
      const Eigen::Vector3d g_numeric = quat_log<double>(nudged[k].q * chain.q.conjugate()) / h;
      worst_g = std::max(worst_g, (g_numeric - chain.g.col(k)).norm());
      g_max = std::max(g_max, chain.g.col(k).norm());
    }
  }
  // First order in one interval's E·θ: the chain is a small fraction of the uncorrected error.
  EXPECT_LT(worst_angle, 1e-2 * uncorrected);
  EXPECT_GT(uncorrected, 1e-2) << "the test must exercise a visible correction";
  EXPECT_LT(worst_g, 1e-3 * g_max);
}

// --gyro-matrix on a gyro whose rates are M⁻¹ times the true ones (E = M − I), with the rest's
// bias held: E within its σ, and σ small only where the motion turns.
TEST(BiasChain, RefinedEstimatesAGyroMatrix) {
  SimConfig cfg;
  cfg.seed = 3;
  Log log = simulate(cfg, nullptr);
  GyroCorrection<double> e;
  e << 0.003, 0.004, -0.002, 0.003, -0.002, 0.0025;
  const Eigen::Matrix3d E = gyro_rate_correction<double>(e), M_inv = (Eigen::Matrix3d::Identity() + E).inverse();
  for (ImuSample& s : log.imu) s.gyro = M_inv * s.gyro;
  CalibrateOptions opt;
  opt.refined.estimate_gyro_shape = true;
  opt.refined.estimate_gyro_bias = false;
  const CalibrationResult r = calibrate(log, opt);
  ASSERT_TRUE(r.gyro_rate_correction && r.gyro_rate_correction_sigma);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      std::printf("E(%d,%d) %.5f ± %.5f (true %.5f)\n", i, j, (*r.gyro_rate_correction)(i, j),
                  (*r.gyro_rate_correction_sigma)(i, j), E(i, j));
      EXPECT_NEAR((*r.gyro_rate_correction)(i, j), E(i, j), std::max(4 * (*r.gyro_rate_correction_sigma)(i, j), 5e-4));
    }
  // The procedure turns about the body's z (level, then tilted): that axis's scale is measured,
  // the others only loosely (measured σ 2e-4 against 3e-3–1.3e-2), and the σ says so.
  EXPECT_LT((*r.gyro_rate_correction_sigma)(2, 2), 1e-3);
  EXPECT_GT((*r.gyro_rate_correction_sigma)(0, 0), 5 * (*r.gyro_rate_correction_sigma)(2, 2));
  EXPECT_FALSE(calibrate(log, CalibrateOptions{}).gyro_rate_correction);  // off by default
}
