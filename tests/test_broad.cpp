// Real data: the shipped excerpts of BROAD trials 01 and 32 (Laidig et al., Data 2021, CC BY 4.0,
// optical ground truth; tests/data/README.md) with a known distortion injected into their
// factory-calibrated magnetometer (issue 3's acceptance (b): close to the factory calibration's
// heading RMS).
#include "io/ardupilot_compass.hpp"
#include "io/dataflash_write.hpp"
#include "io/export.hpp"
#include "io/log_csv.hpp"
#include "io/ulog_write.hpp"
#include "ironcal/distortion.hpp"
#include "pipeline/calibrate.hpp"
#include "report/report.hpp"
#include "sim/evaluate.hpp"
#include "sim/simulate.hpp"
#include "util/errors.hpp"

#include <gtest/gtest.h>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <utility>

using namespace ironcal;
using namespace ironcal::app;

namespace {

// Trial 01, 25–95 s, and trial 32, 20–135 s (the rest, the magnet, the motion after it).
const std::string kBroad01 = std::string(IRONCAL_SOURCE_DIR) + "/tests/data/broad01_excerpt.csv";
const std::string kBroad32 = std::string(IRONCAL_SOURCE_DIR) + "/tests/data/broad32_excerpt.csv";

/// k = R(4° about a skewed axis) · symmetric soft iron, b = (25, −18, 12) µT.
void inject_distortion(Log& log) {
  const Eigen::Matrix3d sym = (Eigen::Matrix3d() << 1.10, 0.04, -0.03, 0.04, 0.92, 0.05, -0.03, 0.05, 1.06).finished();
  const Eigen::Matrix3d k = Eigen::AngleAxisd(deg2rad(4.0), Eigen::Vector3d(0.3, -0.5, 0.8).normalized()).toRotationMatrix() * sym;
  const Eigen::Vector3d b(25.0, -18.0, 12.0);
  for (MagSample& m : log.mag) m.mag = k * m.mag + b;
}

}  // namespace

TEST(Broad, InjectedDistortionWithMisalignment) {
  const Log clean = read_log(kBroad01, LogOptions{});
  const GroundTruthEvaluation factory = evaluate_against_ground_truth(identity_calibration<double>(), clean);
  Log distorted = clean;
  inject_distortion(distorted);
  const GroundTruthEvaluation raw = evaluate_against_ground_truth(identity_calibration<double>(), distorted);
  const CalibrationResult refined = calibrate(distorted, CalibrateOptions{});
  CalibrateOptions ell_opt;
  ell_opt.method = Method::Ellipsoid;
  EXPECT_THROW(calibrate(distorted, ell_opt), DegenerateData);  // it cannot see the rotation, and says so
  ell_opt.accept_poor = true;
  const CalibrationResult ellipsoid = calibrate(distorted, ell_opt);
  const GroundTruthEvaluation ours = evaluate_against_ground_truth(refined.S, distorted);
  const GroundTruthEvaluation theirs = evaluate_against_ground_truth(ellipsoid.S, distorted);
  std::printf("heading RMS: factory %.3f°, distorted %.3f°, refined %.3f°, ellipsoid %.3f°\n", factory.rms_deg,
              raw.rms_deg, ours.rms_deg, theirs.rms_deg);
  EXPECT_GT(raw.rms_deg, 3 * factory.rms_deg);       // the injection matters
  EXPECT_LT(ours.rms_deg, 1.05 * factory.rms_deg);   // measured 0.90×
  EXPECT_GT(theirs.rms_deg, 2 * ours.rms_deg);       // the ellipsoid fit cannot see the misalignment
}

// Trial 32 after the magnet was removed (the window its change warning suggests), as a second trial.
TEST(Broad, Trial32WithoutTheMagnetInjectedDistortion) {
  const double from = 98.5, to = 166.7;
  LogOptions window;
  window.window = TimeWindow{from, to};
  const Log clean_window = read_log(kBroad32, window);
  Log distorted = read_log(kBroad32, LogOptions{}), distorted_window = clean_window;
  inject_distortion(distorted);
  inject_distortion(distorted_window);
  CalibrateOptions opt;
  opt.window = TimeWindow{from, to};
  const CalibrationResult refined = calibrate(distorted, opt);
  const GroundTruthEvaluation factory = evaluate_against_ground_truth(identity_calibration<double>(), clean_window);
  const GroundTruthEvaluation ours = evaluate_against_ground_truth(refined.S, distorted_window);
  std::printf("trial 32, %.1f–%.1f s: heading RMS factory %.3f°, refined %.3f°\n", from, to, factory.rms_deg, ours.rms_deg);
  EXPECT_LT(ours.rms_deg, 1.05 * factory.rms_deg);  // measured 0.89×
}

namespace {

/// An export of `r` (S in `r.field_units`) as the affine map the firmware applies to the log's
/// µT field: ArduPilot IRON·(C·raw + OFS) (ardupilot_orientation, ardupilot_correct_field);
/// PX4 scale·(raw − OFF) (px4_apply). Heading needs no output unit.
Eigen::Matrix<double, 3, 4> firmware_map_of_export(const CalibrationResult& r, ExportFormat f) {
  ExportOptions eo;
  eo.format = f;
  eo.raw_units = parse_field_units(r.field_units);
  const std::string text = export_calibration(r.S, eo).text;
  const double per_ut = f == ExportFormat::ArduPilot ? 10.0 : 0.01;  // mGauss, gauss
  auto affine = [&](auto apply) {
    Eigen::Matrix<double, 3, 4> S;
    S.col(0) = apply(Eigen::Vector3d::Zero());
    for (int k = 0; k < 3; ++k) S.col(k + 1) = apply(Eigen::Vector3d::Unit(k) * per_ut) - S.col(0);
    return S;
  };
  if (f == ExportFormat::ArduPilot) {
    const ParamMap p = parse_ardupilot_param_file(text, "export.param");
    const Eigen::Matrix3d C = ardupilot_orientation(p, 0);
    return affine([&](const Eigen::Vector3d& raw) {
      return ardupilot_correct_field(ardupilot_compass(p, 0), C * raw, Eigen::Vector3d::Zero());
    });
  }
  ParamMap p;
  std::istringstream lines(text);
  for (std::string word, name; lines >> word;)
    if (word == "set" && lines >> name) lines >> p[name];
  return affine([&](const Eigen::Vector3d& raw) { return px4_apply(p, 0, raw); });
}

/// The paper's rotation-table test of S against the factory calibration: the injected distortion
/// plays the truth, in the lab's field (horizontal ≈ 14.6 µT, inclination ≈ 70°, data README).
HeadingTest against_factory(const Eigen::Matrix<double, 3, 4>& S) {
  SimTruth t;
  t.k = Eigen::AngleAxisd(deg2rad(4.0), Eigen::Vector3d(0.3, -0.5, 0.8).normalized()).toRotationMatrix() *
        (Eigen::Matrix3d() << 1.10, 0.04, -0.03, 0.04, 0.92, 0.05, -0.03, 0.05, 1.06).finished();
  t.b = Eigen::Vector3d(25.0, -18.0, 12.0);
  t.config.horizontal_field = 14.6;
  t.config.inclination_deg = 70;
  return heading_test(S, t);
}

/// `covered`: within 2σ + 1° of the reference (issue 13's acceptance); else within 3° (issue 26's
/// median bound): on the shipped excerpts the default's predicted σ is still too small at 60° on
/// 01 and 30° on 32 (their residuals are correlated beyond the longest batch-means block; the
/// whole trials are covered, docs/accuracy.md "Cross-trial").
void expect_covered(const CalibrationResult& r, const char* name, bool covered = true) {
  const HeadingTest t = against_factory(r.S);
  const HeadingPrediction p = predict_heading_error(r);
  ASSERT_TRUE(p.available);
  for (int i = 0; i < 3; ++i) {
    std::printf("%s tilt %2.0f°: RMS difference from the factory calibration %.2f°, predicted 1σ %.2f°\n", name,
                t.tilts[i].tilt_deg, t.tilts[i].rms_deg, p.rms_deg[i]);
    EXPECT_LT(t.tilts[i].rms_deg, covered ? 2 * p.rms_deg[i] + 1 : 3.0) << name << " tilt " << t.tilts[i].tilt_deg;
  }
}

}  // namespace

TEST(Broad, PredictedErrorCoversTheDifferenceFromTheFactoryCalibration) {
  Log trial01 = read_log(kBroad01, LogOptions{});
  inject_distortion(trial01);
  Log trial32 = read_log(kBroad32, LogOptions{});
  inject_distortion(trial32);
  CalibrateOptions after_magnet;
  after_magnet.window = TimeWindow{98.5, 166.7};
  expect_covered(calibrate(trial01, CalibrateOptions{}), "BROAD 01", false);
  expect_covered(calibrate(trial32, after_magnet), "BROAD 32 after the magnet", false);
  CalibrateOptions no_offset;
  no_offset.refined.estimate_time_offset = false;
  expect_covered(calibrate(trial01, no_offset), "BROAD 01, no time offset");
  after_magnet.refined.estimate_time_offset = false;
  expect_covered(calibrate(trial32, after_magnet), "BROAD 32 after the magnet, no time offset");
}

// The rotating trials with their static start cut away, as read: no rest before the first turn.
TEST(Broad, StaticStartCutAwayStaysCloseToTheFactoryCalibration) {
  struct Cut {
    const char* name;
    const std::string& path;
    double from, to;
  };
  for (const Cut& c : {Cut{"01", kBroad01, 37, std::numeric_limits<double>::infinity()}, Cut{"32", kBroad32, 100, 166.7}}) {
    LogOptions window;
    window.window = TimeWindow{c.from, c.to};
    const Log clean = read_log(c.path, window);
    Log distorted = clean;
    inject_distortion(distorted);
    const CalibrationResult r = calibrate(distorted, CalibrateOptions{});
    const double factory = evaluate_against_ground_truth(identity_calibration<double>(), clean).rms_deg;
    const double ours = evaluate_against_ground_truth(r.S, distorted).rms_deg;
    std::printf("%s from %.0f s: heading RMS factory %.3f°, refined %.3f° (%.2f×), static start %.1f s\n",
                c.name, c.from, factory, ours, ours / factory, r.static_period_s);
    EXPECT_LT(ours, 1.15 * factory);
  }
}

// The check on real motion: the excerpt with the injected distortion written as a PX4 ULog
// (gauss) and as an ArduPilot DataFlash log (milligauss, MAG after a wrong prior calibration in
// PARM, cut to int16 as the firmware does). `calibrate` with no flags reads each and stays as
// close to the factory calibration as the CSV does; S is in each file's unit. The ArduPilot export
// through the firmware's formula (the rotation in COMPASS_ORIENT = 101) stays as close; PX4 holds
// no rotation, so its export loses the injected 4°.
TEST(BroadExcerpt, AsUlogAndAsDataflashWithAWrongPrior) {
  const Log clean = read_log(std::string(IRONCAL_SOURCE_DIR) + "/tests/data/broad01_excerpt.csv", LogOptions{});
  Log distorted = clean;
  inject_distortion(distorted);
  distorted.field_units = "uT";
  const double factory = evaluate_against_ground_truth(identity_calibration<double>(), clean).rms_deg;
  const std::string ulg = ::testing::TempDir() + "ironcal_broad_excerpt.ulg", bin = ::testing::TempDir() + "ironcal_broad_excerpt.bin";
  { std::ofstream(ulg, std::ios::binary) << format_ulog(distorted, UlogWriteOptions{}); }
  ArduPilotCompass prior;
  prior.offsets = {120, -80, 45};
  prior.iron << 1.1, 0.03, -0.02, 0.03, 0.92, 0.04, -0.02, 0.04, 1.05;
  prior.scale = 1.05;
  DataflashWriteOptions dopt;
  dopt.compass_cals = {prior};
  { std::ofstream(bin, std::ios::binary) << format_dataflash(distorted, dopt); }
  for (const auto& [path, per_ut] : {std::pair<std::string, double>{ulg, 0.01}, {bin, 10.0}}) {
    const CalibrationResult r = calibrate(read_log(path, LogOptions{}), CalibrateOptions{});
    Eigen::Matrix<double, 3, 4> S = r.S;  // maps the file's unit; the truth log is in µT
    S.rightCols<3>() *= per_ut;
    const double rms = evaluate_against_ground_truth(S, distorted).rms_deg;
    std::printf("BROAD 01 excerpt as %s (%s): heading RMS %.3f° (%.3f× factory)\n", path.c_str(), r.field_units.c_str(), rms,
                rms / factory);
    EXPECT_LT(rms, 1.10 * factory) << path;
    const double ardupilot = evaluate_against_ground_truth(firmware_map_of_export(r, ExportFormat::ArduPilot), distorted).rms_deg;
    const double px4 = evaluate_against_ground_truth(firmware_map_of_export(r, ExportFormat::Px4), distorted).rms_deg;
    std::printf("  exported: ArduPilot %.3f° (%.3f×), PX4 %.3f° (%.3f×, no rotation)\n", ardupilot, ardupilot / factory, px4,
                px4 / factory);
    EXPECT_LT(ardupilot, 1.15 * factory) << path;
    EXPECT_GT(px4, ardupilot + 1) << path;  // the left-out rotation is visible, as the export warns
    std::filesystem::remove(path);
  }
}
