// Logs as people record them: no static start, a saturated gyro, a gyro axis of the wrong sign,
// magnetometer axes in any order; and the gyro–gravity fit that stands in for the rest.
#include "io/log_csv.hpp"
#include "ironcal/conventions.hpp"
#include "pipeline/calibrate.hpp"
#include "pipeline/gyro_gravity.hpp"
#include "sim/evaluate.hpp"
#include "sim/simulate.hpp"
#include "util/errors.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <string>

using namespace ironcal;
using namespace ironcal::app;
using ::testing::HasSubstr;

namespace {

/// The procedure without its first `cut_s` seconds: the static start and the first bit of the turn.
Log without_start(Log log, double cut_s) {
  auto before = [cut_s](const auto& s) { return s.t < cut_s; };
  log.imu.erase(std::remove_if(log.imu.begin(), log.imu.end(), before), log.imu.end());
  log.mag.erase(std::remove_if(log.mag.begin(), log.mag.end(), before), log.mag.end());
  log.truth.erase(std::remove_if(log.truth.begin(), log.truth.end(), before), log.truth.end());
  return log;
}

bool any_warning(const CalibrationResult& r, const std::string& text) {
  return std::any_of(r.warnings.begin(), r.warnings.end(), [&](const std::string& w) { return w.find(text) != std::string::npos; });
}

/// Through the CSV reader, so that its checks (saturation) run as on a file.
Log reread(const Log& log) { return parse_log(format_log_csv(log), "sim.csv", LogOptions{}); }

}  // namespace

TEST(AnyMotion, StaticStartCutAwayStillCalibrates) {
  double worst = 0, worst_bias = 0;
  for (int seed = 1; seed <= 5; ++seed) {
    SimConfig cfg;
    cfg.seed = static_cast<std::uint64_t>(seed);
    cfg.heading0_deg = 40.0 * seed;
    cfg.end_static_s = 0;  // the rest after the tilt stays: bias and anchor from it
    SimTruth truth;
    const Log log = without_start(simulate(cfg, &truth), cfg.static_s + 3);  // into the level turn
    const CalibrationResult r = calibrate(log, CalibrateOptions{});
    EXPECT_TRUE(any_warning(r, "no rest at the start")) << "seed " << seed << ": " << (r.warnings.empty() ? "" : r.warnings[0]);
    worst = std::max(worst, heading_test(r.S, truth).worst_max_abs_deg());
    ASSERT_TRUE(r.gyro_bias);
    worst_bias = std::max(worst_bias, (*r.gyro_bias - truth.gyro_bias).cwiseAbs().maxCoeff());
  }
  std::printf("no static start, 5 seeds: worst heading-test error %.3f°, worst bias error %.2e rad/s\n", worst, worst_bias);
  EXPECT_LT(worst, 0.5);
  EXPECT_LT(worst_bias, 1e-3);
}

TEST(AnyMotion, GyroBiasFromGravityWithoutARest) {
  SimConfig cfg;
  cfg.gyro_bias_max = 0.05;  // 3°/s, a cheap MEMS gyro
  SimTruth truth;
  const Log log = without_start(simulate(cfg, &truth), cfg.static_s + 0.5);
  const BiasFit fit = fit_gyro_bias_to_gravity(log, AttitudeOptions{});
  ASSERT_TRUE(fit.ok);
  EXPECT_GT(fit.windows, 50);
  // The vertical-axis bias is observable only through the tilted turn: the looser bound.
  EXPECT_LT((fit.bias - truth.gyro_bias).head<2>().cwiseAbs().maxCoeff(), 0.003) << fit.bias.transpose();
  EXPECT_LT(std::abs(fit.bias.z() - truth.gyro_bias.z()), 0.01) << fit.bias.transpose();
}

TEST(AnyMotion, WindowBiasJacobianMatchesNumericDifferentiation) {
  SimConfig cfg;
  SimTruth truth;
  const Log log = simulate(cfg, &truth);
  const size_t begin = 1500, end = 1560;  // in the first turn
  const Eigen::Vector3d b(0.01, -0.02, 0.005);
  const WindowRotation w = integrate_window(log, begin, end, GyroAxes{}, b);
  const double h = 1e-6;
  for (int i = 0; i < 3; ++i) {
    const Eigen::Vector3d d = Eigen::Vector3d::Unit(i) * h;
    const Eigen::Matrix3d moved = integrate_window(log, begin, end, GyroAxes{}, b + d).dR;
    // ΔR(b + δ) = ΔR(b)·Exp(−J·δ)  ⇒  log(ΔR(b)ᵀ·ΔR(b + δ)) / h = −J·e_i, to first order in
    // each step's angle too (|ω·dt| ≈ 2e-3 rad here: the SO(3) right Jacobian is dropped).
    const Eigen::AngleAxisd aa(w.dR.transpose() * moved);
    const Eigen::Vector3d numeric = aa.angle() * aa.axis() / h;
    EXPECT_LT((numeric + w.J.col(i)).norm(), 2e-3 * w.J.col(i).norm()) << "column " << i;
    EXPECT_GT(w.J.col(i).norm(), 0.5) << "a 0.6 s window: J ≈ 0.6·I";
  }
}

TEST(AnyMotion, SaturatedGyroCutsTheAttitudeInTwoChains) {
  SimConfig cfg;
  SimTruth truth;
  Log log = simulate(cfg, &truth);
  // Ten samples in the level turn pinned at a range the turn exceeds: their rotation is lost.
  for (ImuSample& s : log.imu)
    if (s.t > 20 && s.t < 20.1) s.gyro.z() = 1.5;
  log = reread(log);
  ASSERT_EQ(log.gyro_saturated.size(), 1u);
  const CalibrationResult r = calibrate(log, CalibrateOptions{});
  EXPECT_TRUE(any_warning(r, "integrated in 2 pieces")) << (r.warnings.empty() ? "" : r.warnings.back());
  const double err = heading_test(r.S, truth).worst_max_abs_deg();
  std::printf("saturated gyro, two chains: worst heading-test error %.3f°\n", err);
  EXPECT_LT(err, 0.3);
}

TEST(AnyMotion, GyroAxisOfTheWrongSignIsNamed) {
  SimConfig cfg;
  SimTruth truth;
  Log log = simulate(cfg, &truth);
  for (ImuSample& s : log.imu) s.gyro.x() = -s.gyro.x();
  try {
    calibrate(log, CalibrateOptions{});
    FAIL() << "a gyro x of the wrong sign was not found";
  } catch (const DegenerateData& e) {
    EXPECT_THAT(e.what(), HasSubstr("the gyro's axes disagree with the accelerometer's"));
    EXPECT_THAT(e.what(), HasSubstr("--gyro-axes=-x,y,z"));
  }
}

// Above 2·kAxisCheckSamples IMU samples the check runs on every k-th sample: it still names a
// wrong sign, and agrees with every sample's verdict to a fraction of a degree.
TEST(AnyMotion, LongLogChecksAxesOnEveryKthSample) {
  SimConfig cfg;
  cfg.rate_hz = 3000;
  cfg.mag_rate_hz = 100;
  const Log log = simulate(cfg, nullptr);
  ASSERT_GT(log.imu.size(), 2 * kAxisCheckSamples);
  const AxisCheck right = check_gyro_axes(log, AttitudeOptions{});
  EXPECT_FALSE(right.disagrees());
  EXPECT_GE(right.windows, 3);
  EXPECT_LT(right.given_deg, 2.0);
  Log flipped = log;
  for (ImuSample& s : flipped.imu) s.gyro.x() = -s.gyro.x();
  const AxisCheck wrong = check_gyro_axes(flipped, AttitudeOptions{});
  EXPECT_TRUE(wrong.disagrees());
  EXPECT_EQ(to_string(gyro_axes_flag(flipped, wrong.best)), "-x,y,z");
  // Every sample (the windows and the integration at stride 1) gives the same degrees, nearly.
  const auto windows = gravity_windows(flipped, AttitudeOptions{});
  int informative = 0;
  const double every = rad2deg(gravity_disagreement(flipped, windows, GyroAxes{}, Eigen::Vector3d::Zero(), &informative));
  EXPECT_EQ(wrong.windows, informative);
  EXPECT_NEAR(wrong.given_deg, every, 0.05 * every);
}

TEST(AnyMotion, AxisFlagComposesWithTheMapGiven) {
  SimConfig cfg;
  SimTruth truth;
  const Log log = simulate(cfg, &truth);
  // Written with gyro x and y swapped, read with --gyro-axes=-y,x,z: the right flag is y,x,z.
  LogOptions opt;
  Log swapped = log;
  for (ImuSample& s : swapped.imu) std::swap(s.gyro.x(), s.gyro.y());
  opt.gyro_axes = parse_axis_map("-y,x,z", "--gyro-axes");
  const Log read = parse_log(format_log_csv(swapped), "swapped.csv", opt);
  try {
    calibrate(read, CalibrateOptions{});
    FAIL() << "the wrong map was not found";
  } catch (const DegenerateData& e) {
    EXPECT_THAT(e.what(), HasSubstr("--gyro-axes=y,x,z"));
  }
  opt.gyro_axes = parse_axis_map("y,x,z", "--gyro-axes");
  EXPECT_NO_THROW(calibrate(parse_log(format_log_csv(swapped), "swapped.csv", opt), CalibrateOptions{}));
}

TEST(AnyMotion, MagnetometerAxesNeedNoFlag) {
  SimConfig cfg;
  SimTruth truth;
  Log log = simulate(cfg, &truth);
  // Any linear map of the magnetometer axes, a reflection included, is part of the distortion.
  Eigen::Matrix3d P;
  P << 0, -1, 0, 1, 0, 0, 0, 0, -1;  // -y, x, -z: det = -1
  for (MagSample& m : log.mag) m.mag = P * m.mag;
  SimTruth mapped = truth;
  mapped.k = P * truth.k;
  mapped.b = P * truth.b;
  // ±S fit equally: the sign of an inclination guess picks the right one for a mirrored map.
  CalibrateOptions opt;
  opt.inclination = deg2rad(50.0);  // 6.8° off: only its sign matters
  const CalibrationResult r = calibrate(log, opt);
  const double err = heading_test(r.S, mapped).worst_max_abs_deg();
  std::printf("magnetometer axes -y,x,-z: worst heading-test error %.3f°\n", err);
  EXPECT_LT(err, 0.3);
  EXPECT_NEAR(rad2deg(r.inclination), cfg.inclination_deg, 0.3);
  // Without a guess the closed form keeps the axes' handedness: the mirrored map shows as a
  // negative inclination (docs/logs.md), never as a quietly wrong heading with a right one.
  const CalibrationResult blind = calibrate(log, CalibrateOptions{});
  EXPECT_LT(blind.inclination, 0);
  // A proper rotation of the axes needs no guess at all.
  Log rotated = simulate(cfg, &truth);
  P << 0, -1, 0, 1, 0, 0, 0, 0, 1;  // -y, x, z
  for (MagSample& m : rotated.mag) m.mag = P * m.mag;
  mapped.k = P * truth.k;
  mapped.b = P * truth.b;
  EXPECT_LT(heading_test(calibrate(rotated, CalibrateOptions{}).S, mapped).worst_max_abs_deg(), 0.3);
}


// --attitude log: the flight controller's attitude, here the truth every 50 ms turned by a
// heading offset (its north need not be magnetic north: ψ0 takes it), gives the calibration
// with no gyro in the loop; a log without one is an input error naming the streams it needs.
TEST(AnyMotion, FlightControllerAttitude) {
  SimConfig cfg;
  SimTruth truth;
  Log log = simulate(cfg, &truth);
  const Eigen::Quaterniond offset = heading_quat(deg2rad(7.0));
  for (size_t i = 0; i < log.truth.size(); i += 5) {
    TruthSample a = log.truth[i];
    a.q_b2t = offset * a.q_b2t;
    log.fc_attitude.push_back(a);
  }
  CalibrateOptions opt;
  opt.attitude_source = AttitudeSource::FlightController;
  const CalibrationResult r = calibrate(log, opt);
  EXPECT_LT(heading_test(r.S, truth).worst_max_abs_deg(), 0.3);
  EXPECT_FALSE(r.gyro_bias.has_value());
  EXPECT_TRUE(any_warning(r, "its heading came from this magnetometer"));
  log.fc_attitude.clear();
  try {
    calibrate(log, opt);
    ADD_FAILURE() << "no attitude estimate, yet calibrated";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("vehicle_attitude"));
  }
}
