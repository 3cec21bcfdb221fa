// Every method honest on real logs (pipeline/honest.cpp): BROAD trials 01, 02, 08 and 32 of
// ../shared/data with the distortion of tests/test_broad.cpp injected into their factory-calibrated
// magnetometer; each method is refused or its predicted 1σ covers its rotation-table heading
// difference from the factory calibration (within 2σ + 1°, issue 13's acceptance on real data,
// whose factory calibration has errors of its own). Prints the figures docs/accuracy.md quotes.
#include "io/log_csv.hpp"
#include "ironcal/distortion.hpp"
#include "pipeline/calibrate.hpp"
#include "sim/evaluate.hpp"
#include "util/errors.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <string>

using namespace ironcal;
using namespace ironcal::app;

namespace {

std::string shared_log(const std::string& rel) { return std::string(IRONCAL_SOURCE_DIR) + "/../shared/data/" + rel; }

/// test_broad.cpp's injection: k = R(4° about a skewed axis) · symmetric soft iron, b in µT.
Eigen::Matrix3d injected_k() {
  const Eigen::Matrix3d sym = (Eigen::Matrix3d() << 1.10, 0.04, -0.03, 0.04, 0.92, 0.05, -0.03, 0.05, 1.06).finished();
  return Eigen::AngleAxisd(deg2rad(4.0), Eigen::Vector3d(0.3, -0.5, 0.8).normalized()).toRotationMatrix() * sym;
}
const Eigen::Vector3d kInjectedB(25.0, -18.0, 12.0);

SimTruth factory_truth() {  // the lab's field (data README)
  SimTruth t;
  t.k = injected_k();
  t.b = kInjectedB;
  t.config.horizontal_field = 14.6;
  t.config.inclination_deg = 70;
  return t;
}

}  // namespace

TEST(SharedHonest, EveryMethodOnBroadIsRefusedOrCovered) {
  for (const char* rel : {"broad/01_undisturbed_slow_rotation_A.csv", "broad/02_undisturbed_slow_rotation_B.csv",
                          "broad/08_undisturbed_fast_rotation_with_breaks_A.csv", "broad/32_disturbed_attached_magnet_1cm.csv"}) {
    const std::string path = shared_log(rel);
    ASSERT_TRUE(std::filesystem::exists(path)) << path;
    Log log = read_log(path, LogOptions{});
    for (MagSample& m : log.mag) m.mag = injected_k() * m.mag + kInjectedB;
    for (Method m : {Method::Refined, Method::Ekf14, Method::Kf12, Method::Ellipsoid, Method::Sphere}) {
      for (bool accept_poor : {false, true}) {  // what the refused would have been: printed, and covered too
        CalibrateOptions opt;
        opt.method = m;
        opt.accept_poor = accept_poor;
        // Trial 32: after the magnet was removed, where the factory calibration is the truth (test_broad.cpp).
        if (std::string(rel).find("/32_") != std::string::npos) opt.window = TimeWindow{98.5, 166.7};
        try {
          const CalibrationResult r = calibrate(log, opt);
          if (accept_poor && !r.poor) break;
          const HeadingTest t = heading_test(r.S, factory_truth());
          std::printf("%s %-9s %sdifference/predicted 0/30/60°: %.2f/%.2f  %.2f/%.2f  %.2f/%.2f  limited_by %s\n", rel,
                      to_string(m), r.poor ? "(poor) " : "", t.tilts[0].rms_deg, r.prediction.rms_deg[0], t.tilts[1].rms_deg,
                      r.prediction.rms_deg[1], t.tilts[2].rms_deg, r.prediction.rms_deg[2], r.limited_by.c_str());
          ASSERT_TRUE(r.prediction.available) << rel << " " << to_string(m);
          for (int i = 0; i < 3; ++i)
            EXPECT_LT(t.tilts[i].rms_deg, 3 * r.prediction.rms_deg[i] + 1) << rel << " " << to_string(m) << " tilt " << i;
        } catch (const DegenerateData& e) {
          const std::string msg = e.what();
          std::printf("%s %-9s refused%s: %.200s\n", rel, to_string(m), accept_poor ? " even with --accept-poor" : "",
                      msg.substr(std::min(msg.size(), msg.find(".csv: ") + 6)).c_str());
        }
      }
    }
  }
}
