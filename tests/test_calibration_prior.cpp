// The log's calibration as a prior on S (pipeline/calibration_prior.hpp, refine_solver.hpp).
#include "io/ardupilot_compass.hpp"
#include "io/calibration_json.hpp"
#include "io/dataflash.hpp"
#include "ironcal/refine_solver.hpp"
#include "pipeline/calibrate.hpp"
#include "pipeline/calibration_prior.hpp"
#include "report/html_report.hpp"
#include "report/report.hpp"
#include "sim/evaluate.hpp"
#include "sim/vehicle_log.hpp"
#include "util/errors.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <utility>

namespace ironcal::app {
namespace {

// The prior's information leaves its own direction free (the scale) and penalises any other.
TEST(CalibrationPrior, InformationIsFreeAlongTheScaleOnly) {
  RefinePriors<double> pr;
  pr.has_s = true;
  pr.s << 10, 1, 0.02, 0, -5, 0.02, 0.9, 0.01, 3, 0, 0.01, 1.1;
  pr.s_sigma << 20, 0.03, 0.05, 0.05, 20, 0.05, 0.03, 0.05, 20, 0.05, 0.05, 0.03;
  const Eigen::Matrix<double, 12, 12> info = refine_s_prior_information(pr);
  EXPECT_LT((info * pr.s).norm(), 1e-9 * (info.norm() * pr.s.norm()));
  Eigen::Matrix<double, 12, 1> rotated = pr.s;
  rotated(1) += 0.05;  // one σ off the diagonal entry's prior
  EXPECT_GT(rotated.dot(info * rotated), 0.5);
  EXPECT_NEAR(refine_s_prior_scale(pr, Eigen::Matrix<double, 12, 1>(2.5 * pr.s)), 2.5, 1e-12);
}

// The truth's calibration of a simulated DataFlash log, as the ArduPilot correction (FRD mG).
ArduPilotCompass truth_correction(const SimTruth& t, double offset_factor) {
  const Eigen::Matrix<double, 3, 4> S = t.log_axes * t.S;  // sim → FRD rows
  Eigen::Matrix<double, 3, 4> s;
  s.col(0) = S.col(0) * t.log_units_per_gauss;
  s.rightCols<3>() = S.rightCols<3>() * t.log_axes.transpose();
  ArduPilotCompass c;
  const Eigen::Matrix3d A = s.rightCols<3>();
  c.iron = (A + A.transpose()) / 2;  // ArduPilot's matrix is symmetric: the rotation part is left out
  c.offsets = offset_factor * A.inverse() * s.col(0);
  return c;
}

struct PriorRun {
  CalibrationResult r;
  double rms30 = 0;
};

PriorRun calibrate_with(const Log& log, const SimTruth& truth, bool prior) {
  CalibrateOptions opt;
  opt.refined.log_prior = prior;
  PriorRun out{calibrate(log, opt)};
  out.rms30 = heading_test(out.r.S, truth).tilts[1].rms_deg;
  return out;
}

// Rich motion: with a good prior the result equals the one without; with offsets 20 % off the
// flight recovers the truth, and says it changed the offsets.
TEST(CalibrationPrior, RichMotionDeterminesWhatThePriorSays) {
  SimTruth truth;
  const Log sim = simulate(SimConfig{}, &truth);
  for (double factor : {1.0, 1.2}) {
    DataflashWriteOptions dopt;
    const SimulatedFile plain = write_simulated(sim, truth, SimFormat::Dataflash);
    dopt.compass_cals = {truth_correction(plain.truth, factor)};
    const SimulatedFile file = write_simulated(sim, truth, SimFormat::Dataflash, dopt);
    const Log log = parse_dataflash(file.bytes, "prior.bin", LogOptions{});
    ASSERT_TRUE(calibration_prior(log).has_value());
    const PriorRun with = calibrate_with(log, file.truth, true), without = calibrate_with(log, file.truth, false);
    ASSERT_TRUE(with.r.prior.has_value());
    EXPECT_FALSE(without.r.prior.has_value());
    EXPECT_LT(with.rms30, 0.3) << factor;
    EXPECT_NEAR(with.rms30, without.rms30, 0.02) << factor;
    const std::vector<std::string>& changed = with.r.prior->changed;
    if (factor != 1.0) EXPECT_NE(std::find(changed.begin(), changed.end(), "offset_x"), changed.end());
  }
}

/// A simulated DataFlash log of `cfg` whose firmware holds the truth's correction with its
/// offsets moved by `offset_error` (mG, FRD) and its matrix scaled per axis by `scale_error`.
struct PriorLog {
  Log log;
  SimTruth truth;
};
PriorLog prior_log(const SimConfig& cfg, const Eigen::Vector3d& offset_error = Eigen::Vector3d::Zero(),
                   const Eigen::Vector3d& scale_error = Eigen::Vector3d::Ones()) {
  SimTruth truth;
  const Log sim = simulate(cfg, &truth);
  const SimulatedFile plain = write_simulated(sim, truth, SimFormat::Dataflash);
  ArduPilotCompass c = truth_correction(plain.truth, 1.0);
  c.offsets += offset_error;
  c.iron = scale_error.asDiagonal() * c.iron;
  c.iron = ((c.iron + c.iron.transpose()) / 2).eval();
  DataflashWriteOptions dopt;
  dopt.compass_cals = {c};
  const SimulatedFile file = write_simulated(sim, truth, SimFormat::Dataflash, dopt);
  return {parse_dataflash(file.bytes, "prior.bin", LogOptions{}), file.truth};
}

// A level-only procedure (no tilt: the vertical is not observable) with the firmware's calibration,
// good, with its vertical offset 200 mG off (level flight trades it against the inclination), or
// all offsets off:
// without the field's inclination refused, saying what would check the prior; with the World
// Magnetic Model's (the simulated field is the model's at this place and date, docs/logs.md)
// answered by default (the heading test stands on the vehicle's level, the regressor noise is taken
// out with its coupling to the heading), no worse than the wrong prior at any tilt (within 0.1° of
// the good one, the truth's), and within its predicted error (2σ + 0.2°).
TEST(CalibrationPrior, LevelOnlyMotionIsCheckedByTheModelsInclination) {
  for (const Eigen::Vector3d& offset : {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0, 0, -200), Eigen::Vector3d(150, -120, 100)}) {
    for (std::uint64_t seed : {1u, 2u, 3u}) {
      SimConfig cfg;
      cfg.seed = seed;
      cfg.tilt_deg = 0;
      const PriorLog pl = prior_log(cfg, offset);
      CalibrateOptions opt;
      opt.refined.log_prior = true;
      try {
        calibrate(pl.log, opt);
        ADD_FAILURE() << seed << ": answered without the inclination";
      } catch (const DegenerateData& e) {
        EXPECT_NE(std::string(e.what()).find("--location"), std::string::npos) << e.what();
      }
      opt.field_model.location = GeodeticPosition{deg2rad(37.0), deg2rad(109.0), 1000};
      opt.field_model.decimal_year = 2026.0;
      const CalibrationResult r = calibrate(pl.log, opt);  // throws if refused
      EXPECT_FALSE(r.poor) << seed;
      const HeadingTest mine = heading_test(r.S, pl.truth), prior = heading_test(calibration_prior(pl.log)->S, pl.truth);
      for (int t = 0; t < 3; ++t) {
        std::printf("offsets %+.0f,%+.0f,%+.0f mG seed %d tilt %.0f: error %.3f° (prior %.3f°), predicted %.3f°\n", offset.x(),
                    offset.y(), offset.z(), int(seed),
                    mine.tilts[t].tilt_deg, mine.tilts[t].rms_deg, prior.tilts[t].rms_deg, r.prediction.rms_deg[t]);
        // The good prior is the truth's (its misalignment aside): the answer stays within noise of it.
        EXPECT_LE(mine.tilts[t].rms_deg, prior.tilts[t].rms_deg + (offset.isZero() ? 0.1 : 0.0)) << seed << " tilt " << t;
        EXPECT_LT(mine.tilts[t].rms_deg, 2 * r.prediction.rms_deg[t] + 0.2) << seed << " tilt " << t;
      }
    }
  }
}

// Beyond --max-predicted-error, an answer with the log's calibration as the prior is delivered
// marked "marginal" (it keeps the prior where the flight is silent, so it is never worse than it),
// with a warning naming the predicted error at 0/30/60°, and the JSON says so; the same log
// without the prior is refused, or delivered "poor" with accept_poor.
TEST(CalibrationPrior, BeyondTheLimitAPriorsAnswerIsMarginal) {
  SimConfig cfg;  // hardly tilted, noisy: the motion leaves the calibration loose (predicted > 2°)
  cfg.seed = 4;
  cfg.tilt_deg = 12;
  cfg.mag_noise = 0.02;
  const PriorLog pl = prior_log(cfg, Eigen::Vector3d(150, -120, 100));
  CalibrateOptions opt;
  opt.max_predicted_error = 1e-9;  // every answer past the warning's 2° is beyond it
  opt.refined.log_prior = true;
  const CalibrationResult r = calibrate(pl.log, opt);
  ASSERT_TRUE(r.prior.has_value());
  ASSERT_GT(r.prediction.rms_deg[1], 2);
  EXPECT_TRUE(r.marginal);
  EXPECT_FALSE(r.poor);
  const auto warned = std::count_if(r.warnings.begin(), r.warnings.end(), [](const std::string& w) {
    return w.find("quality marginal") != std::string::npos && w.find("at tilt 0/30/60°") != std::string::npos &&
           w.find("--max-predicted-error") != std::string::npos;
  });
  EXPECT_EQ(warned, 1);
  const CalibrationFile file = calibration_from_json(calibration_to_json(r, prediction_json(r)), "cal.json");
  EXPECT_EQ(file.quality, "marginal");
  ASSERT_TRUE(file.predicted_heading_error_deg.has_value());
  for (int t = 0; t < 3; ++t) EXPECT_NEAR((*file.predicted_heading_error_deg)[t], r.prediction.rms_deg[t], 1e-9) << t;
  EXPECT_TRUE(result_from_calibration_json(calibration_to_json(r, prediction_json(r)), "cal.json").marginal);

  opt.refined.log_prior = false;
  EXPECT_THROW(calibrate(pl.log, opt), DegenerateData);
  opt.accept_poor = true;
  const CalibrationResult poor = calibrate(pl.log, opt);
  EXPECT_TRUE(poor.poor);
  EXPECT_FALSE(poor.marginal);
  EXPECT_EQ(calibration_from_json(calibration_to_json(poor), "cal.json").quality, "poor");
}

// Wrong priors (offsets 150–250 mG off, one axis's scale 10 % off) on the full procedure: the
// data override them, and the answer is as good as without the prior.
TEST(CalibrationPrior, RichMotionOverridesAWrongPrior) {
  const Eigen::Vector3d offsets(150, -120, 100), none = Eigen::Vector3d::Zero(), ones = Eigen::Vector3d::Ones();
  for (const auto& [offset, scale] : {std::pair{offsets, ones}, std::pair{none, Eigen::Vector3d(1, 1, 1.1)}}) {
    const PriorLog pl = prior_log(SimConfig{}, offset, scale);
    const PriorRun with = calibrate_with(pl.log, pl.truth, true), without = calibrate_with(pl.log, pl.truth, false);
    const HeadingTest prior = heading_test(calibration_prior(pl.log)->S, pl.truth);
    std::printf("wrong prior: error at 30° %.3f° (without the prior %.3f°, the prior %.3f°)\n", with.rms30, without.rms30,
                prior.tilts[1].rms_deg);
    EXPECT_LT(with.rms30, without.rms30 + 0.05);
    EXPECT_LT(with.rms30, prior.tilts[1].rms_deg);
  }
}

}  // namespace
}  // namespace ironcal::app
