// Recovery tests: simulate a known distortion, calibrate, and bound the heading error of the
// paper's test (tilts 0/30/60) and the estimated heading and inclination, over 20 seeds.
#include "pipeline/calibrate.hpp"
#include "sim/evaluate.hpp"
#include "sim/experiments.hpp"
#include "sim/simulate.hpp"

#include <gtest/gtest.h>
#include <cstdio>
#include <limits>

using namespace ironcal;
using namespace ironcal::app;

namespace {

struct Worst {
  double heading_test = 0, heading0 = 0, inclination = 0;
};

Worst worst_over_seeds(Method method, const PaperCase& c, int seeds, SimConfig base = SimConfig{}) {
  Worst w;
  for (int seed = 1; seed <= seeds; ++seed) {
    SimConfig cfg = base;
    cfg.seed = static_cast<std::uint64_t>(seed);
    SimTruth truth;
    const Log log = simulate(cfg, &truth);
    const CaseRun run = run_case(log, truth, method, c);
    w.heading_test = std::max(w.heading_test, run.heading.worst_max_abs_deg());
    w.heading0 = std::max(w.heading0, std::abs(run.heading0_error_deg));
    w.inclination = std::max(w.inclination, std::abs(run.inclination_error_deg));
  }
  std::printf("worst over %d seeds: heading test %.3f°, initial heading %.3f°, inclination %.3f°\n", seeds,
              w.heading_test, w.heading0, w.inclination);
  return w;
}

}  // namespace

TEST(Recovery, Kf12GivenTheTrueHeadingAndInclination) {
  const Worst w = worst_over_seeds(Method::Kf12, kPaperCases[0], 20);
  EXPECT_LT(w.heading_test, 1.2);
}

TEST(Recovery, Ekf14FromPaperCase3) {
  const Worst w = worst_over_seeds(Method::Ekf14, kPaperCases[2], 20);
  EXPECT_LT(w.heading_test, 1.5);
  EXPECT_LT(w.heading0, 0.5);
  EXPECT_LT(w.inclination, 0.3);
}

TEST(Recovery, RefinedFromPaperCase3) {
  const Worst w = worst_over_seeds(Method::Refined, kPaperCases[2], 20);
  EXPECT_LT(w.heading_test, 0.3);
  EXPECT_LT(w.heading0, 0.15);
  EXPECT_LT(w.inclination, 0.15);
}

TEST(Recovery, Kf12IsHurtByWrongGuessesWhereEkf14IsNot) {
  const Worst kf = worst_over_seeds(Method::Kf12, kPaperCases[1], 5);
  const Worst ekf = worst_over_seeds(Method::Ekf14, kPaperCases[1], 5);
  EXPECT_GT(kf.heading_test, 3 * ekf.heading_test);
}

TEST(Recovery, RefinedWithNoGuessFromAnyHeadingAndInclination) {
  double worst = 0;
  for (int seed = 1; seed <= 20; ++seed) {
    SimConfig cfg;
    cfg.seed = static_cast<std::uint64_t>(100 + seed);
    cfg.heading0_deg = 18.0 * seed - 7;         // 11° … 353°
    cfg.inclination_deg = 4.0 * (seed - 1);     // 0° … 76°
    cfg.tilt_axis = seed % 2 ? TiltAxis::X : TiltAxis::Y;
    SimTruth truth;
    const Log log = simulate(cfg, &truth);
    const CalibrationResult r = calibrate(log, CalibrateOptions{});
    const HeadingTest t = heading_test(r.S, truth);
    worst = std::max(worst, t.worst_max_abs_deg());
    // ψ0 is seen through the horizontal field, |B|·cos θ: its error grows as 1/cos θ (0.37° at
    // 76°, 3.9 of its σ; the heading test of the same seed 0.15°).
    EXPECT_NEAR(rad2deg(wrap_pi(r.heading0 - deg2rad(cfg.heading0_deg))), 0.0,
                0.12 / std::cos(deg2rad(cfg.inclination_deg))) << "seed " << seed;
    EXPECT_NEAR(rad2deg(r.inclination), cfg.inclination_deg, 0.3) << "seed " << seed;
  }
  std::printf("worst heading-test error over 20 seeds, no guesses: %.3f°\n", worst);
  EXPECT_LT(worst, 0.75);  // issue 3's acceptance bound; measured 0.21° (0.56° with --weight-by-time)
}

TEST(Recovery, RefinedEstimatesTheGyroBias) {
  SimConfig cfg;
  cfg.seed = 5;
  cfg.static_s = 1.5;  // a short static period: the alignment's bias is poor
  SimTruth truth;
  const Log log = simulate(cfg, &truth);
  const CalibrationResult r = calibrate(log, CalibrateOptions{});
  ASSERT_TRUE(r.gyro_bias.has_value());
  EXPECT_LT((*r.gyro_bias - truth.gyro_bias).norm(), 2e-4);
  EXPECT_LT(heading_test(r.S, truth).worst_max_abs_deg(), 0.3);
}

// A long log's coarse phases (refined.cpp, solve_schedule) only save time: the plain schedule,
// every stage on every sample, reaches the same calibration.
TEST(Recovery, LongLogCoarsePhasesAgreeWithThePlainSchedule) {
  SimConfig cfg;
  cfg.seed = 2;
  cfg.rate_hz = 1500;
  const Log log = simulate(cfg, nullptr);
  ASSERT_GT(log.mag.size(), CalibrateOptions{}.refined.coarse_phase_above);
  const CalibrationResult coarse = calibrate(log, CalibrateOptions{});
  CalibrateOptions plain_opt;
  plain_opt.refined.coarse_phase_above = std::numeric_limits<std::size_t>::max();
  const CalibrationResult plain = calibrate(log, plain_opt);
  ASSERT_TRUE(plain.S_sigma && plain.heading0_sigma && plain.inclination_sigma);
  EXPECT_FALSE(coarse.S == plain.S);  // two different paths
  const double worst_s = ((coarse.S - plain.S).cwiseAbs().array() / plain.S_sigma->array()).maxCoeff();
  const double heading0 = std::abs(wrap_pi(coarse.heading0 - plain.heading0)) / *plain.heading0_sigma;
  const double inclination = std::abs(coarse.inclination - plain.inclination) / *plain.inclination_sigma;
  std::printf("coarse against plain, in the plain σ: S %.2e, ψ0 %.2e, θ %.2e; rejected %ld / %ld\n", worst_s, heading0,
              inclination, coarse.samples_rejected, plain.samples_rejected);
  EXPECT_LT(worst_s, 0.05);
  EXPECT_LT(heading0, 0.05);
  EXPECT_LT(inclination, 0.05);
}

// A very long log calibrates every k-th magnetometer sample (calibrate.cpp, observation_stride):
// on the 114 000-sample log thinned 1 in 6, the calibration stays within its own σ of the one on
// every sample, and as close to the truth.
TEST(Recovery, ThinnedLongLogAgreesWithEverySample) {
  SimConfig cfg;
  cfg.seed = 2;
  cfg.rate_hz = 1500;
  SimTruth truth;
  const Log log = simulate(cfg, &truth);
  const CalibrationResult all = calibrate(log, CalibrateOptions{});
  CalibrateOptions thin_opt;
  thin_opt.refined.thin_above = log.mag.size() / 6 + 1;
  const CalibrationResult thin = calibrate(log, thin_opt);
  ASSERT_TRUE(all.S_sigma && thin.S_sigma);
  EXPECT_NEAR(double(thin.samples_used + thin.samples_rejected), double(all.samples_used + all.samples_rejected) / 6, 3.0);
  const double worst_s = ((thin.S - all.S).cwiseAbs().array() / all.S_sigma->array()).maxCoeff();
  const double e_all = heading_test(all.S, truth).worst_max_abs_deg(), e_thin = heading_test(thin.S, truth).worst_max_abs_deg();
  std::printf("thinned 1 in 6 against every sample: S within %.2f σ; worst heading error %.3f° against %.3f°\n", worst_s,
              e_thin, e_all);
  EXPECT_LT(worst_s, 1.0);
  EXPECT_LT(e_thin, 2 * e_all + 0.05);
}

TEST(Uncertainty, NeesIsConsistentWithAPerfectGyro) {
  SimConfig base;
  base.gyro_noise = 0;
  base.gyro_bias_max = 0;
  const UncertaintyStudy u = uncertainty_study(20, base);
  std::printf("perfect gyro: NEES ψ0 %.2f θ %.2f, RMS error %.4f° %.4f°, CRB %.4f° %.4f°\n", u.nees_heading0,
              u.nees_inclination, u.rms_error_heading0_deg, u.rms_error_inclination_deg, u.crb_heading0_deg, u.crb_inclination_deg);
  EXPECT_GT(u.nees_heading0, 0.3);
  EXPECT_LT(u.nees_heading0, 3.0);
  // Close to the bound: measured 2.07× since the time offset is estimated (1.86× before); in a turn
  // at constant rate a lag is a heading offset, and the rests that tell them apart weigh little.
  EXPECT_LT(u.rms_error_heading0_deg, 2.3 * u.crb_heading0_deg);
  // θ is 4.5× its bound and its NEES 2.5: an error source outside the covariance (open, docs/accuracy.md).
  EXPECT_LT(u.nees_inclination, 4.0);
  EXPECT_LT(u.rms_error_inclination_deg, 5.0 * u.crb_inclination_deg);
}

TEST(Uncertainty, NeesStaysConsistentWithGyroNoise) {
  const UncertaintyStudy u = uncertainty_study(20);
  std::printf("default gyro: NEES ψ0 %.2f θ %.2f, RMS error %.4f° %.4f°, reported σ %.4f° %.4f°\n", u.nees_heading0,
              u.nees_inclination, u.rms_error_heading0_deg, u.rms_error_inclination_deg, u.reported_sigma_heading0_deg,
              u.reported_sigma_inclination_deg);
  // The gyro's angle random walk in the covariance (refine_attitude_noise) took the NEES from
  // 3.8/3.9 to 0.7/0.5 (docs/accuracy.md §3): consistent, a little conservative (batch means see
  // part of the same correlation). 20 seeds: the NEES itself scatters by ~0.3.
  EXPECT_GT(u.nees_heading0, 0.25);
  EXPECT_LT(u.nees_heading0, 2.0);
  EXPECT_GT(u.nees_inclination, 0.25);
  EXPECT_LT(u.nees_inclination, 2.0);
}

// --gyro-datasheet (the gyro's axes with a datasheet prior, the rest's bias and that prior weighed as
// the covariance counts the data) on the simulated procedure, whose gyro has no scale error and
// which turns about z: E's combinations the motion does not determine are held at 0; left to
// the prior they cost θ precision (docs/accuracy.md §2, "A datasheet prior"), and those it
// determines still do. Its covariance must cover that error.
TEST(Uncertainty, GyroDatasheetCovarianceCoversTheSimulation) {
  CalibrateOptions axes;
  axes.refined = with_gyro_datasheet(axes.refined);
  const UncertaintyStudy d = uncertainty_study(20), a = uncertainty_study(20, SimConfig{}, axes);
  CalibrateOptions prior_only = axes;
  prior_only.refined.gyro_axes_determined_only = false;
  const UncertaintyStudy p = uncertainty_study(20, SimConfig{}, prior_only);
  std::printf("E left to its prior where undetermined: RMS error ψ0 %.4f°, θ %.4f°\n", p.rms_error_heading0_deg,
              p.rms_error_inclination_deg);
  EXPECT_LT(a.rms_error_inclination_deg, p.rms_error_inclination_deg);
  std::printf("default / --gyro-datasheet: RMS error ψ0 %.4f° / %.4f°, θ %.4f° / %.4f°; reported σ ψ0 %.4f° / %.4f°, θ %.4f° / "
              "%.4f°; NEES ψ0 %.2f / %.2f, θ %.2f / %.2f\n",
              d.rms_error_heading0_deg, a.rms_error_heading0_deg, d.rms_error_inclination_deg, a.rms_error_inclination_deg,
              d.reported_sigma_heading0_deg, a.reported_sigma_heading0_deg, d.reported_sigma_inclination_deg,
              a.reported_sigma_inclination_deg, d.nees_heading0, a.nees_heading0, d.nees_inclination, a.nees_inclination);
  EXPECT_LT(a.nees_heading0, 2.0);
  EXPECT_LT(a.nees_inclination, 2.0);
  // The bias held as counted does not itself cost precision: E does (the same without E).
  CalibrateOptions bias_only;
  bias_only.refined.bias_prior_counted = true;
  const UncertaintyStudy b = uncertainty_study(20, SimConfig{}, bias_only);
  std::printf("the rest's bias as counted, without E: RMS error ψ0 %.4f°, θ %.4f°, NEES %.2f / %.2f\n",
              b.rms_error_heading0_deg, b.rms_error_inclination_deg, b.nees_heading0, b.nees_inclination);
  EXPECT_LT(b.rms_error_heading0_deg, 1.1 * d.rms_error_heading0_deg);
  EXPECT_LT(b.rms_error_inclination_deg, 1.1 * d.rms_error_inclination_deg);
  EXPECT_LT(b.nees_heading0, 2.0);
  EXPECT_LT(b.nees_inclination, 2.0);
}
