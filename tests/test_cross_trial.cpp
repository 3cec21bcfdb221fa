// Cross-trial validation (sim/cross_trial.hpp) on simulated logs of one magnetometer: the same
// injected distortion, different seeds and motions, the simulator's attitude as ground truth.
#include "pipeline/current_comp.hpp"
#include "sim/cross_trial.hpp"
#include "sim/evaluate.hpp"
#include "sim/simulate.hpp"
#include "util/errors.hpp"

#include <gtest/gtest.h>
#include <algorithm>
#include <cmath>

using namespace ironcal;
using namespace ironcal::app;

namespace {

InjectedDistortion gauss_distortion() {
  InjectedDistortion d = default_test_distortion();
  d.b = Eigen::Vector3d(0.12, -0.09, 0.06);  // gauss, the simulator's unit
  return d;
}

/// An undistorted simulated log (k = I, b = 0) with `d` injected.
CrossTrialLog simulated(std::uint64_t seed, TiltAxis axis, double heading0_deg, double tilt_deg, const InjectedDistortion& d) {
  SimConfig c;
  c.seed = seed;
  c.tilt_axis = axis;
  c.heading0_deg = heading0_deg;
  c.tilt_deg = tilt_deg;
  c.hard_iron_max = 0;
  c.soft_scale_max = 0;
  c.soft_cross_max = 0;
  c.misalignment_max_deg = 0;
  SimTruth truth;
  CrossTrialLog l;
  l.name = "seed" + std::to_string(seed);
  l.log = with_distortion(simulate(c, &truth), d);
  return l;
}

CrossTrialOptions options(const InjectedDistortion& d) {
  CrossTrialOptions o;
  o.distortion = d;
  o.table_horizontal_field = SimConfig{}.horizontal_field;
  o.table_inclination = deg2rad(SimConfig{}.inclination_deg);
  return o;
}

}  // namespace

TEST(CrossTrial, TableOfThreeSimulatedLogs) {
  const InjectedDistortion d = gauss_distortion();
  const std::vector<CrossTrialLog> logs = {simulated(1, TiltAxis::X, 0, 30, d), simulated(2, TiltAxis::Y, 40, 30, d),
                                           simulated(3, TiltAxis::X, -70, 45, d)};
  const CrossTrialOptions opt = options(d);
  const CrossTrialTable t = cross_trial(logs, opt);
  std::printf("%s", format_cross_trial(t).c_str());
  ASSERT_EQ(t.names.size(), 3u);
  ASSERT_EQ(t.calibrations.size(), 3u);
  ASSERT_EQ(t.pairs.size(), 9u);
  std::vector<double> cross;
  for (const CrossTrialPair& p : t.pairs) {
    EXPECT_GT(p.factory_rms_deg, 0);
    EXPECT_DOUBLE_EQ(p.ratio, p.rms_deg / p.factory_rms_deg);
    // No model mismatch: a calibration holds on the other motions as on its own.
    EXPECT_LT(p.ratio, 1.2) << p.from << " on " << p.to;
    EXPECT_NEAR(p.shifted_ratio, p.ratio, 0.05);  // no delay simulated: the offsets are ~1 ms
    if (p.from != p.to) cross.push_back(p.ratio);
  }
  EXPECT_LE(t.median, t.p90);
  EXPECT_LE(t.p90, t.worst);
  EXPECT_DOUBLE_EQ(t.worst, *std::max_element(cross.begin(), cross.end()));
  for (const CrossTrialCalibration& c : t.calibrations)
    for (int i = 0; i < 3; ++i) {
      EXPECT_GT(c.predicted_deg[i], 0);
      EXPECT_LT(c.table_rms_deg[i], 2 * c.predicted_deg[i] + 1) << "tilt " << i;
    }

  // A calibration applied to its own log reproduces the in-log score.
  CalibrationFile f;
  const CalibrationResult own = calibrate(logs[1].log, opt.calibrate);
  f.S = own.S;
  f.magnetometer_time_offset_s = own.magnetometer_time_offset_s.value_or(0.0);
  const double in_log = evaluate_against_ground_truth(own.S, field_for_calibration(f, logs[1].log)).rms_deg;
  EXPECT_NEAR(t.pairs[4].rms_deg, in_log, 1e-9);
  const double factory = evaluate_against_ground_truth(factory_calibration(d), logs[1].log).rms_deg;
  EXPECT_NEAR(t.pairs[4].factory_rms_deg, factory, 1e-12);
}

TEST(CrossTrial, FactoryCalibrationUndoesTheDistortion) {
  const InjectedDistortion d = gauss_distortion();
  const Eigen::Vector3d m(0.2, -0.1, 0.4);
  const Eigen::Matrix<double, 3, 4> S = factory_calibration(d);
  EXPECT_LT((S.col(0) + S.rightCols<3>() * (d.k * m + d.b) - m).norm(), 1e-12);
}

TEST(CrossTrial, QuantileAndTooFewLogs) {
  EXPECT_DOUBLE_EQ(quantile({3, 1, 2}, 0.5), 2);
  EXPECT_DOUBLE_EQ(quantile({1, 2, 3, 4}, 0.5), 2.5);
  EXPECT_DOUBLE_EQ(quantile({1, 2, 3, 4}, 0.9), 3.7);
  EXPECT_DOUBLE_EQ(quantile({1, 2, 3, 4}, 1.0), 4);
  EXPECT_TRUE(std::isnan(quantile({}, 0.5)));
  const InjectedDistortion d = gauss_distortion();
  EXPECT_THROW(cross_trial({simulated(1, TiltAxis::X, 0, 30, d)}, options(d)), InputError);
}
