// Cross-trial validation (sim/cross_trial.hpp, docs/accuracy.md "Cross-trial") on BROAD trials
// 01, 02, 08 and 32 (from 100 s, after the magnet) of ../shared/data, each with
// tests/test_broad.cpp's distortion injected: the calibration of each applied to the others.
#include "sim/cross_trial.hpp"

#include "io/log_csv.hpp"
#include "pipeline/current_comp.hpp"
#include "sim/evaluate.hpp"

#include <gtest/gtest.h>
#include <filesystem>
#include <limits>

using namespace ironcal::app;

namespace {

std::vector<CrossTrialLog> broad_rotation_trials() {
  std::vector<CrossTrialLog> logs;
  for (const char* name : {"01_undisturbed_slow_rotation_A.csv", "02_undisturbed_slow_rotation_B.csv",
                           "08_undisturbed_fast_rotation_with_breaks_A.csv", "32_disturbed_attached_magnet_1cm.csv"}) {
    const std::string path = std::string(IRONCAL_SOURCE_DIR) + "/../shared/data/broad/" + name;
    if (!std::filesystem::exists(path)) return {};
    CrossTrialLog l;
    l.name = std::string(name).substr(0, 2);
    l.log = with_distortion(read_log(path, LogOptions{}), default_test_distortion());
    if (l.name == "32") l.window = TimeWindow{100.0, std::numeric_limits<double>::infinity()};
    logs.push_back(std::move(l));
  }
  return logs;
}

void print(const char* label, const CrossTrialTable& t) { std::printf("%s\n%s", label, format_cross_trial(t).c_str()); }

}  // namespace

TEST(SharedCrossTrial, BroadRotationTrials) {
  const std::vector<CrossTrialLog> logs = broad_rotation_trials();
  if (logs.empty()) GTEST_SKIP() << "../shared/data/broad not found";
  CrossTrialOptions opt;
  opt.distortion = default_test_distortion();
  const CrossTrialTable with = cross_trial(logs, opt);
  print("with the time offset", with);
  opt.calibrate.refined.estimate_time_offset = false;
  const CrossTrialTable without = cross_trial(logs, opt);
  print("without the time offset", without);
  ASSERT_EQ(with.pairs.size(), 16u);
  // Measured (docs/accuracy.md): with the offset median 0.95×, worst 1.15×; without 1.17×, 1.75×.
  EXPECT_LT(with.median, 1.0);
  EXPECT_LT(with.worst, 1.25);
  // What a calibration adds on another trial, within 2× its predicted worst-tilt σ + 1° (issue 26).
  EXPECT_EQ(with.added_covered, with.added_pairs);
  EXPECT_EQ(with.added_pairs, 12);
  EXPECT_LT(with.in_log_median, 1.0);
  EXPECT_LT(with.median, without.median);  // the time offset is what generalises
  EXPECT_LT(without.worst, 2.2);
  EXPECT_LT(with.shifted_worst, 1.7);  // measured 1.38× of the factory read with the same offset
  EXPECT_GT(with.shifted_median, with.median);  // the gain over the factory as logged is the offset's
  for (const CrossTrialTable* t : {&with, &without})
    for (std::size_t i = 0; i < t->calibrations.size(); ++i)
      for (int k = 0; k < 3; ++k)  // the rotation-table difference from the factory, within 2σ + 1°
        EXPECT_LT(t->calibrations[i].table_rms_deg[k], 2 * t->calibrations[i].predicted_deg[k] + 1) << t->names[i] << " tilt " << k;
  for (const CrossTrialCalibration& c : with.calibrations) {  // the magnetometer lags the gyro by about 10 ms
    EXPECT_GT(c.time_offset_s, 0.005);
    EXPECT_LT(c.time_offset_s, 0.02);
  }
}

// Issue 26 item 5: the fast trial 08 read from 29 s, its static start cut away (rests follow at
// 65–76 s and later), against the factory calibration on the same samples.
TEST(SharedCrossTrial, FastTrialWithoutTheStaticStart) {
  const std::string path = std::string(IRONCAL_SOURCE_DIR) + "/../shared/data/broad/08_undisturbed_fast_rotation_with_breaks_A.csv";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << path << " not found";
  LogOptions window;
  window.window = TimeWindow{29.0, std::numeric_limits<double>::infinity()};
  const Log clean = read_log(path, window);
  const Log distorted = with_distortion(clean, default_test_distortion());
  const CalibrationResult r = calibrate(distorted, CalibrateOptions{});
  const double factory = evaluate_against_ground_truth(factory_calibration(default_test_distortion()), distorted).rms_deg;
  const CalibrationFile f = [&] {
    CalibrationFile c;
    c.S = r.S;
    c.magnetometer_time_offset_s = r.magnetometer_time_offset_s.value_or(0.0);
    return c;
  }();
  const double ours = evaluate_against_ground_truth(r.S, field_for_calibration(f, distorted)).rms_deg;
  std::printf("08 from 29 s: heading RMS factory %.3f°, refined %.3f° (%.2f×), static start %.1f s, offset %.1f ms\n", factory,
              ours, ours / factory, r.static_period_s, 1000 * f.magnetometer_time_offset_s);
  EXPECT_LT(ours, 1.15 * factory);
}

// Issue 26 item 2, opt-in (--gyro-datasheet): the gyro's axes with a datasheet prior, the rest's bias
// and that prior weighed as the covariance counts the data. The inclination is then the lab
// field's (≈ 70.2°, from the optical reference) within 3° on every trial, where the default's
// is 59.5–69.0°; the cross-trial median improves and its worst stays within issue 26's 1.20×
// (docs/accuracy.md "A datasheet prior").
TEST(SharedCrossTrial, GyroDatasheetPutsTheInclinationAtTheField) {
  const std::vector<CrossTrialLog> logs = broad_rotation_trials();
  if (logs.empty()) GTEST_SKIP() << "../shared/data/broad not found";
  CrossTrialOptions opt;
  opt.distortion = default_test_distortion();
  const CrossTrialTable def = cross_trial(logs, opt);
  opt.calibrate.refined = with_gyro_datasheet(opt.calibrate.refined);
  const CrossTrialTable axes = cross_trial(logs, opt);
  print("--gyro-datasheet", axes);
  constexpr double kLabInclination = 70.2;
  for (std::size_t i = 0; i < axes.calibrations.size(); ++i)
    EXPECT_NEAR(axes.calibrations[i].inclination_deg, kLabInclination, 3.0) << axes.names[i];
  EXPECT_LT(axes.median, def.median);
  EXPECT_LE(axes.worst, 1.20);
  EXPECT_EQ(axes.added_covered, axes.added_pairs);
}
