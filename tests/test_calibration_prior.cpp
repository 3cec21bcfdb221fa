// The log's calibration as a prior on S (pipeline/calibration_prior.hpp, refine_solver.hpp).
#include "io/ardupilot_compass.hpp"
#include "io/dataflash.hpp"
#include "ironcal/refine_solver.hpp"
#include "pipeline/calibrate.hpp"
#include "pipeline/calibration_prior.hpp"
#include "sim/evaluate.hpp"
#include "sim/vehicle_log.hpp"

#include <gtest/gtest.h>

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

}  // namespace
}  // namespace ironcal::app
