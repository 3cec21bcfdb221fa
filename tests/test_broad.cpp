// Real data: BROAD trial 01 (Laidig et al., Data 2021, CC BY 4.0, optical ground truth) with a
// known distortion injected into its factory-calibrated magnetometer. Skips without ../shared.
#include "calibrate.hpp"
#include "evaluate.hpp"
#include "ironcal/distortion.hpp"
#include "log_csv.hpp"

#include <gtest/gtest.h>
#include <filesystem>

using namespace ironcal;
using namespace ironcal::app;

namespace {

const std::string kBroad01 = std::string(IRONCAL_SOURCE_DIR) + "/../shared/data/broad/01_undisturbed_slow_rotation_A.csv";

/// k = R(4° about a skewed axis) · symmetric soft iron, b = (25, −18, 12) µT.
void inject_distortion(Log& log) {
  const Eigen::Matrix3d sym = (Eigen::Matrix3d() << 1.10, 0.04, -0.03, 0.04, 0.92, 0.05, -0.03, 0.05, 1.06).finished();
  const Eigen::Matrix3d k = Eigen::AngleAxisd(deg2rad(4.0), Eigen::Vector3d(0.3, -0.5, 0.8).normalized()).toRotationMatrix() * sym;
  const Eigen::Vector3d b(25.0, -18.0, 12.0);
  for (MagSample& m : log.mag) m.mag = k * m.mag + b;
}

}  // namespace

TEST(Broad, InjectedDistortionWithMisalignment) {
  if (!std::filesystem::exists(kBroad01)) GTEST_SKIP() << "BROAD data not found at " << kBroad01;
  const Log clean = read_log(kBroad01, LogOptions{});
  const GroundTruthEvaluation factory = evaluate_against_ground_truth(identity_calibration<double>(), clean);
  Log distorted = clean;
  inject_distortion(distorted);
  const GroundTruthEvaluation raw = evaluate_against_ground_truth(identity_calibration<double>(), distorted);
  const CalibrationResult refined = calibrate(distorted, CalibrateOptions{});
  CalibrateOptions ell_opt;
  ell_opt.method = Method::Ellipsoid;
  const CalibrationResult ellipsoid = calibrate(distorted, ell_opt);
  const GroundTruthEvaluation ours = evaluate_against_ground_truth(refined.S, distorted);
  const GroundTruthEvaluation theirs = evaluate_against_ground_truth(ellipsoid.S, distorted);
  std::printf("heading RMS: factory %.3f°, distorted %.3f°, refined %.3f°, ellipsoid %.3f°\n", factory.rms_deg,
              raw.rms_deg, ours.rms_deg, theirs.rms_deg);
  EXPECT_GT(raw.rms_deg, 3 * factory.rms_deg);       // the injection matters
  EXPECT_LT(ours.rms_deg, 1.5 * factory.rms_deg);    // measured 1.36×: see docs/accuracy.md
  EXPECT_GT(theirs.rms_deg, 1.4 * ours.rms_deg);     // the ellipsoid fit cannot see the misalignment
}
