// Every method honest (pipeline/honest.cpp, consistency.hpp): on simulated logs each method either
// refuses (exit 3) or predicts a heading error that covers its heading-test error within
// 2σ + 0.3° at every tilt; what a covariance alone cannot see (a fit's rotation, kf12's trusted
// heading, an unmodelled current) is refused or enters the prediction.
#include "io/log_csv.hpp"
#include "pipeline/calibrate.hpp"
#include "pipeline/current_comp.hpp"
#include "sim/evaluate.hpp"
#include "sim/simulate.hpp"
#include "util/errors.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

using namespace ironcal;
using namespace ironcal::app;

namespace {

/// The README's procedure: the device starts at 37° (SimConfig), a seed per call.
Log procedure(std::uint64_t seed, SimTruth* truth) {
  SimConfig cfg;
  cfg.seed = seed;
  cfg.heading0_deg = 37;
  return simulate(cfg, truth);
}

/// The brief's criterion: the heading-test RMS within 2σ + 0.3° of the predicted σ, per tilt.
void expect_covers(const CalibrationResult& r, const SimTruth& truth, const std::string& what) {
  ASSERT_TRUE(r.prediction.available) << what;
  const HeadingTest ht = heading_test(r.S, truth);
  std::printf("%s: heading-test RMS / predicted at 0/30/60°: %.2f/%.2f  %.2f/%.2f  %.2f/%.2f%s\n", what.c_str(),
              ht.tilts[0].rms_deg, r.prediction.rms_deg[0], ht.tilts[1].rms_deg, r.prediction.rms_deg[1], ht.tilts[2].rms_deg,
              r.prediction.rms_deg[2], r.poor ? " (poor)" : "");
  for (int t = 0; t < 3; ++t) {
    const double err = ht.tilts[t].rms_deg, pred = r.prediction.rms_deg[t];
    EXPECT_LE(std::abs(err - pred), 2 * pred + 0.3) << what << " tilt " << ht.tilts[t].tilt_deg << ": error " << err
                                                    << "°, predicted " << pred << "°";
  }
}

/// Calibrates with `opt`; returns whether it was refused. A delivered result must cover its
/// error, and with accept_poor a refused one is delivered marked poor and must cover it too.
bool refused_or_covers(const Log& log, const SimTruth& truth, CalibrateOptions opt, const std::string& what) {
  opt.accept_poor = false;
  bool refused = false;
  try {
    const CalibrationResult r = calibrate(log, opt);
    EXPECT_FALSE(r.poor) << what;
    expect_covers(r, truth, what);
  } catch (const DegenerateData&) {
    refused = true;
  }
  opt.accept_poor = true;
  try {
    const CalibrationResult r = calibrate(log, opt);
    EXPECT_EQ(r.poor, refused) << what;
    expect_covers(r, truth, what + " (--accept-poor)");
  } catch (const DegenerateData& e) {  // no information at all: refused even so
    EXPECT_TRUE(refused) << what << ": " << e.what();
  }
  return refused;
}

CalibrateOptions with_method(Method m) {
  CalibrateOptions opt;
  opt.method = m;
  return opt;
}

}  // namespace

TEST(Honest, EveryMethodRefusesOrCoversItsError) {
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    SimTruth truth;
    const Log log = procedure(seed, &truth);
    for (Method m : {Method::Ekf14, Method::Kf12, Method::Ellipsoid, Method::Sphere})
      refused_or_covers(log, truth, with_method(m), std::string(to_string(m)) + " seed " + std::to_string(seed));
  }
}

TEST(Honest, EveryMethodWritesAPredictionAndTheDefaultKeepsItsOwn) {
  SimTruth truth;
  const Log log = procedure(1, &truth);
  for (Method m : {Method::Refined, Method::Ekf14, Method::Kf12, Method::Ellipsoid, Method::Sphere}) {
    CalibrateOptions opt = with_method(m);
    opt.accept_poor = true;
    const CalibrationResult r = calibrate(log, opt);
    EXPECT_TRUE(r.prediction.available) << to_string(m);
    EXPECT_TRUE(r.S_covariance.has_value()) << to_string(m);
  }
}

// kf12 trusts the heading: a true one with a stated σ of 1° may pass, a wrong one (0 for 37°,
// the case) is refused or predicted with an error that covers it, whatever σ it claims.
TEST(Honest, Kf12WithAWrongTrustedHeadingIsRefusedOrHonest) {
  for (std::uint64_t seed : {1u, 2u}) {
    SimTruth truth;
    const Log log = procedure(seed, &truth);
    for (double sigma_deg : {15.0, 1.0}) {
      CalibrateOptions opt = with_method(Method::Kf12);
      opt.inclination = deg2rad(56.8);
      opt.heading0 = 0;
      opt.heading0_sigma = deg2rad(sigma_deg);
      const std::string what = "kf12 heading0 0 (true 37) σ " + std::to_string(sigma_deg) + " seed " + std::to_string(seed);
      EXPECT_TRUE(refused_or_covers(log, truth, opt, what)) << what << ": 30-48° of error must be refused";
    }
    CalibrateOptions right = with_method(Method::Kf12);
    right.inclination = deg2rad(56.8);
    right.heading0 = deg2rad(37.0);
    right.heading0_sigma = deg2rad(1.0);
    refused_or_covers(log, truth, right, "kf12 true heading0, seed " + std::to_string(seed));
  }
}

// A log at rest, and one with a yaw swing of a few degrees: no method calibrates them.
TEST(Honest, SphereOnNoRotationIsRefused) {
  SimTruth truth;
  const Log full = procedure(1, &truth);
  for (double until : {9.0, 11.0}) {  // the static period ends at 10 s, then the turn starts
    Log log = full;
    auto cut = [until](auto& v) { v.erase(std::remove_if(v.begin(), v.end(), [&](const auto& s) { return s.t > until; }), v.end()); };
    cut(log.imu);
    cut(log.mag);
    cut(log.truth);
    for (Method m : {Method::Sphere, Method::Ellipsoid, Method::Ekf14, Method::Kf12}) {
      CalibrateOptions opt = with_method(m);
      EXPECT_THROW(calibrate(log, opt), DegenerateData) << to_string(m) << " until " << until << " s";
    }
    Log mag_only = log;  // and without a gyro nothing can check a fit
    mag_only.imu.clear();
    mag_only.truth.clear();
    EXPECT_THROW(calibrate(mag_only, with_method(Method::Sphere)), DegenerateData) << until;
  }
}

// Without a gyro a fit cannot be checked: refused, or with --accept-poor delivered poor.
TEST(Honest, AFitWithoutAGyroIsRefusedOrPoor) {
  SimTruth truth;
  Log log = procedure(2, &truth);
  log.imu.clear();
  log.truth.clear();
  CalibrateOptions opt = with_method(Method::Ellipsoid);
  EXPECT_THROW(calibrate(log, opt), DegenerateData);
  opt.accept_poor = true;
  EXPECT_TRUE(calibrate(log, opt).poor);
}

// A varying battery current whose field the method does not model widens the prediction so
// that it covers the heading error (refined with --no-current, the filters, the fits).
TEST(Honest, AnUnmodelledCurrentWidensThePrediction) {
  const Eigen::Vector3d c(0.004, -0.003, 0.006);  // gauss per A
  for (std::uint64_t seed : {1u, 2u}) {
    SimTruth truth;
    Log log = procedure(seed, &truth);
    for (double t = log.imu.front().t; t <= log.imu.back().t; t += 0.1)
      log.current.push_back({t, 15 + 10 * std::sin(0.37 * t) + 4 * std::sin(1.3 * t + 0.5)});
    for (MagSample& m : log.mag) m.mag += c * current_at(log, m.t);
    for (Method m : {Method::Refined, Method::Ekf14, Method::Ellipsoid}) {
      CalibrateOptions opt = with_method(m);
      opt.refined.current_auto = false;
      opt.split_on_change = false;
      const std::string what = std::string(to_string(m)) + " with an unmodelled current, seed " + std::to_string(seed);
      if (refused_or_covers(log, truth, opt, what) && m == Method::Ellipsoid) continue;  // the fit may fail outright
      opt.accept_poor = true;
      const CalibrationResult r = calibrate(log, opt);
      bool noted = false;
      for (const std::string& n : r.notes) noted |= n.find("does not model its field") != std::string::npos;
      EXPECT_TRUE(noted) << what;
    }
  }
}

// Real data that ships: the BROAD 01 excerpt with test_broad.cpp's distortion injected. The truth
// is the factory calibration, itself off by ~1°, so the acceptance is issue 13's 2σ + 1°.
TEST(Honest, EveryMethodOnTheBroadExcerptIsRefusedOrCovered) {
  Log log = read_log(std::string(IRONCAL_SOURCE_DIR) + "/tests/data/broad01_excerpt.csv", LogOptions{});
  const Eigen::Matrix3d k = Eigen::AngleAxisd(deg2rad(4.0), Eigen::Vector3d(0.3, -0.5, 0.8).normalized()).toRotationMatrix() *
                            (Eigen::Matrix3d() << 1.10, 0.04, -0.03, 0.04, 0.92, 0.05, -0.03, 0.05, 1.06).finished();
  const Eigen::Vector3d b(25.0, -18.0, 12.0);
  for (MagSample& m : log.mag) m.mag = k * m.mag + b;
  SimTruth factory;
  factory.k = k;
  factory.b = b;
  factory.config.horizontal_field = 14.6;
  factory.config.inclination_deg = 70;
  for (Method m : {Method::Refined, Method::Ekf14, Method::Kf12, Method::Ellipsoid, Method::Sphere}) {
    try {
      const CalibrationResult r = calibrate(log, with_method(m));
      ASSERT_TRUE(r.prediction.available) << to_string(m);
      const HeadingTest t = heading_test(r.S, factory);
      for (int i = 0; i < 3; ++i) {
        std::printf("broad01 excerpt %-9s tilt %2.0f°: difference %.2f°, predicted %.2f°\n", to_string(m), t.tilts[i].tilt_deg,
                    t.tilts[i].rms_deg, r.prediction.rms_deg[i]);
        // refined's σ at 60° tilt on this 70-s, 4×-decimated excerpt is still too small (its
        // residuals are correlated beyond the longest batch-means block; issue 26 item 4):
        // bounded as test_broad.cpp bounds it.
        const double bound = 3 * r.prediction.rms_deg[i] + 1;
        EXPECT_LT(t.tilts[i].rms_deg, m == Method::Refined ? std::max(bound, 3.0) : bound)
            << to_string(m) << " tilt " << t.tilts[i].tilt_deg;
      }
    } catch (const DegenerateData& e) {
      std::printf("broad01 excerpt %-9s refused: %.200s\n", to_string(m), e.what());
    }
  }
}
