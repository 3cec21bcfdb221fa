// A distortion that changes mid-log (segments.hpp): a simulated magnet is found and left out,
// the normal procedure gives no false change, and BROAD trial 32's real magnet (the shipped
// excerpts, tests/data/README.md).
#include "io/log_csv.hpp"
#include "ironcal/distortion.hpp"
#include "pipeline/calibrate.hpp"
#include "sim/evaluate.hpp"
#include "sim/simulate.hpp"
#include "util/errors.hpp"

#include <gtest/gtest.h>
#include <filesystem>

using namespace ironcal;
using namespace ironcal::app;

namespace {

const std::string kBroad32 = std::string(IRONCAL_SOURCE_DIR) + "/tests/data/broad32_excerpt.csv";
const std::string kBroad01 = std::string(IRONCAL_SOURCE_DIR) + "/tests/data/broad01_excerpt.csv";

/// The default procedure with a magnet on from 15 s to 30 s, during the level turn.
SimConfig magnet_config(std::uint64_t seed) {
  SimConfig c;
  c.seed = seed;
  c.magnet_from = 15;
  c.magnet_to = 30;
  c.magnet_b = Eigen::Vector3d(0.12, -0.05, 0.25);  // gauss; |field| is 0.55
  return c;
}

}  // namespace

TEST(Segments, SimulatedMagnetIsFoundAndLeftOut) {
  for (std::uint64_t seed : {1, 2, 3}) {
    SimTruth truth;
    const Log log = simulate(magnet_config(seed), &truth);
    const CalibrationResult r = calibrate(log, CalibrateOptions{});
    ASSERT_EQ(r.distortion.changes.size(), 2u) << "seed " << seed;
    EXPECT_NEAR(r.distortion.changes[0], 15, 1.0);
    EXPECT_NEAR(r.distortion.changes[1], 30, 1.0);
    ASSERT_TRUE(r.segment_used);
    EXPECT_GE(r.segment_used->from, 30);  // the segment after the magnet: the tilted turn is there
    // The segments' hard irons differ by the magnet.
    const Eigen::Vector3d step = r.distortion.segments[1].b - r.distortion.segments[2].b;
    EXPECT_LT((step - magnet_config(seed).magnet_b).norm(), 0.1 * magnet_config(seed).magnet_b.norm()) << step.transpose();
    bool warned = false;
    for (const std::string& w : r.warnings) warned |= w.find("the distortion changes at") != std::string::npos;
    EXPECT_TRUE(warned);

    // As accurate as the same simulation without the magnet, calibrated on the same samples.
    SimConfig clean_cfg = magnet_config(seed);
    clean_cfg.magnet_to = clean_cfg.magnet_from;
    const Log clean_log = simulate(clean_cfg, nullptr);
    EXPECT_TRUE(calibrate(clean_log, CalibrateOptions{}).distortion.changes.empty());
    CalibrateOptions same;
    same.window = TimeWindow{r.segment_used->from, r.segment_used->to};
    const double ours = heading_test(r.S, truth).worst_max_abs_deg();
    const double ref = heading_test(calibrate(clean_log, same).S, truth).worst_max_abs_deg();
    std::printf("seed %d: changes at %.1f, %.1f s; heading test worst %.3f° (clean log, same window %.3f°)\n",
                static_cast<int>(seed), r.distortion.changes[0], r.distortion.changes[1], ours, ref);
    EXPECT_LT(ours, 1.2 * ref + 0.05);

    // Blending both distortions is what the detection avoids: refused as a misfit, not a motion
    // problem, unless accepted as poor.
    CalibrateOptions blend;
    blend.split_on_change = false;
    try {
      calibrate(log, blend);
      ADD_FAILURE() << "a blend of two hard irons was delivered";
    } catch (const DegenerateData& e) {
      EXPECT_NE(std::string(e.what()).find("the data do not fit the model"), std::string::npos) << e.what();
    }
    blend.accept_poor = true;
    const CalibrationResult poor = calibrate(log, blend);
    EXPECT_TRUE(poor.poor);
    EXPECT_EQ(poor.limited_by, "fit");
    EXPECT_GT(heading_test(poor.S, truth).worst_max_abs_deg(), 3 * ours + 1);
  }
}

TEST(Segments, MagnetDuringTheStaticStartLeavesTheWholeProcedure) {
  // 20 s at rest, a magnet from 5 to 15 s: the segment after it holds the whole procedure.
  SimConfig c;
  c.seed = 4;
  c.static_s = 20;
  c.magnet_from = 5;
  c.magnet_to = 15;
  c.magnet_b = Eigen::Vector3d(0.2, -0.1, 0.4);  // gauss, 0.8 × |field|
  SimTruth truth;
  const CalibrationResult r = calibrate(simulate(c, &truth), CalibrateOptions{});
  ASSERT_EQ(r.distortion.changes.size(), 2u);
  EXPECT_NEAR(r.distortion.changes[0], 5, 1.0);
  EXPECT_NEAR(r.distortion.changes[1], 15, 1.0);
  ASSERT_TRUE(r.segment_used);
  SimConfig clean = c;
  clean.magnet_to = clean.magnet_from;
  const double ours = heading_test(r.S, truth).worst_max_abs_deg();
  const double ref = heading_test(calibrate(simulate(clean, nullptr), CalibrateOptions{}).S, truth).worst_max_abs_deg();
  std::printf("magnet at rest: changes at %.1f, %.1f s; heading test worst %.3f° (clean log %.3f°)\n",
              r.distortion.changes[0], r.distortion.changes[1], ours, ref);
  EXPECT_LT(ours, 1.5 * ref + 0.05);
}

TEST(Segments, NoChangeInTheNormalProcedure) {
  int runs = 0;
  for (std::uint64_t seed = 1; seed <= 20; ++seed)
    for (double gyro_scale : {1.0, 3.0}) {  // default gyro errors, and three times them
      SimConfig c;
      c.seed = seed;
      c.heading0_deg = 17.0 * seed;
      c.gyro_noise *= gyro_scale;
      c.gyro_bias_max *= gyro_scale;
      const CalibrationResult r = calibrate(simulate(c, nullptr), CalibrateOptions{});
      EXPECT_TRUE(r.change_detection_ran);
      EXPECT_TRUE(r.distortion.changes.empty()) << "seed " << seed << " gyro ×" << gyro_scale << ": change at "
                                                << r.distortion.changes.front() << " s";
      EXPECT_FALSE(r.segment_used);
      ++runs;
    }
  EXPECT_EQ(runs, 40);
}

TEST(Segments, StrapdownDriftOnALongSlowLogIsNoChange) {
  // 1000 s, 100k samples, turns of 490 s: the static period's gyro bias is off (the slow start of
  // the turn looks static) and the attitude drifts; the first pass sees changes, the
  // re-integration with the refined bias removes them.
  SimConfig c;
  c.seed = 5;
  c.turn_s = 490;
  const CalibrationResult r = calibrate(simulate(c, nullptr), CalibrateOptions{});
  EXPECT_TRUE(r.distortion.changes.empty());
  EXPECT_FALSE(r.segment_used);
}

TEST(Segments, WindowGivenIsKeptButWarned) {
  const Log log = simulate(magnet_config(1), nullptr);
  CalibrateOptions opt;
  opt.window = TimeWindow{5};
  opt.accept_poor = true;  // the blend the user's window asks for
  const CalibrationResult r = calibrate(log, opt);
  EXPECT_EQ(r.distortion.changes.size(), 2u);
  EXPECT_FALSE(r.segment_used);  // the user's window wins
  bool warned = false;
  for (const std::string& w : r.warnings) warned |= w.find("narrow it, e.g. --from 33.0") != std::string::npos;
  EXPECT_TRUE(warned);
  // A window clear of the magnet: nothing left to warn about.
  opt.window = TimeWindow{33};
  EXPECT_TRUE(calibrate(log, opt).distortion.changes.empty());
}

TEST(Segments, Broad32MagnetAttachedAndRemoved) {
  const Log log = read_log(kBroad32, LogOptions{});
  const CalibrationResult r = calibrate(log, CalibrateOptions{});
  ASSERT_EQ(r.distortion.changes.size(), 2u);
  EXPECT_GE(r.distortion.changes[0], 34);  // the README: attached about 35–38 s ...
  EXPECT_LE(r.distortion.changes[0], 39);
  EXPECT_GE(r.distortion.changes[1], 92);  // ... removed about 93–97 s
  EXPECT_LE(r.distortion.changes[1], 98);
  // The magnet's segment has the most rotation (motion 40–92 s against 100–125 s).
  ASSERT_TRUE(r.segment_used);
  EXPECT_GT(r.segment_used->from, r.distortion.changes[0]);
  EXPECT_LT(r.segment_used->to, r.distortion.changes[1]);
  // The magnet's hard iron, about (−6.6, −1.2, 57.8) µT; before and after it the same b.
  const Eigen::Vector3d step = r.distortion.segments[1].b - r.distortion.segments[2].b;
  EXPECT_NEAR(step.z(), 57.8, 5);
  EXPECT_LT(step.head<2>().norm(), 10);
  EXPECT_LT((r.distortion.segments[0].b - r.distortion.segments[2].b).norm(), 5);

  // Scored on the segment it was calibrated on, as the blend of the whole log is.
  LogOptions window;
  window.window = TimeWindow{r.segment_used->from, r.segment_used->to};
  const Log part = read_log(kBroad32, window);
  CalibrateOptions blend;
  blend.split_on_change = false;
  blend.accept_poor = true;
  const double ours = evaluate_against_ground_truth(r.S, part).rms_deg;
  const double blended = evaluate_against_ground_truth(calibrate(log, blend).S, part).rms_deg;
  std::printf("BROAD 32: changes at %.1f, %.1f s; heading RMS on %.1f–%.1f s %.3f° (blended %.3f°)\n",
              r.distortion.changes[0], r.distortion.changes[1], window.window->from, window.window->to, ours, blended);
  EXPECT_LT(ours, 10);
  EXPECT_GT(blended, 2 * ours);
}

TEST(Segments, Broad01HasNoChange) {
  const CalibrationResult r = calibrate(read_log(kBroad01, LogOptions{}), CalibrateOptions{});
  EXPECT_TRUE(r.change_detection_ran);
  EXPECT_TRUE(r.distortion.changes.empty());
  EXPECT_FALSE(r.segment_used);
}
