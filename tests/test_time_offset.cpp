// The magnetometer's time offset: the simulator's delay, its estimate in the default method, its
// round trip through the calibration JSON, where it is applied and where it is exported.
#include "io/calibration_json.hpp"
#include "io/export.hpp"
#include "io/export_file.hpp"
#include "pipeline/calibrate.hpp"
#include "pipeline/current_comp.hpp"
#include "sim/evaluate.hpp"
#include "sim/simulate.hpp"
#include "util/errors.hpp"

#include "cli_harness.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>

using namespace ironcal;
using namespace ironcal::app;

namespace {

Log simulated(std::uint64_t seed, double delay_s, SimConfig cfg = SimConfig{}) {
  cfg.seed = seed;
  cfg.mag_delay_s = delay_s;
  return simulate(cfg, nullptr);
}

CalibrationFile round_trip(const CalibrationResult& r) { return calibration_from_json(calibration_to_json(r), "cal.json"); }

}  // namespace

TEST(TimeOffset, SimulatorReadsTheFieldAtTheDelayedTime) {
  SimConfig cfg;
  cfg.mag_noise = 0;
  const Log now = simulated(3, 0, cfg), late = simulated(3, 1 / cfg.rate_hz, cfg);  // one sample late
  ASSERT_EQ(now.mag.size(), late.mag.size());
  double moved = 0;
  for (size_t i = 1; i < now.mag.size(); ++i) {
    EXPECT_LT((late.mag[i].mag - now.mag[i - 1].mag).norm(), 1e-9) << i;
    EXPECT_EQ(late.mag[i].t, now.mag[i].t);  // stamped when read
    moved = std::max(moved, (late.mag[i].mag - now.mag[i].mag).norm());
  }
  EXPECT_GT(moved, 1e-3);
}

TEST(TimeOffset, EstimatedWithinAMillisecondOfTheSimulatedDelay) {
  for (std::uint64_t seed = 1; seed <= 4; ++seed) {
    const CalibrationResult r = calibrate(simulated(seed, 0.02), CalibrateOptions{});
    ASSERT_TRUE(r.magnetometer_time_offset_s && r.magnetometer_time_offset_sigma_s);
    std::printf("seed %d: offset %.5f s ± %.5f\n", static_cast<int>(seed), *r.magnetometer_time_offset_s,
                *r.magnetometer_time_offset_sigma_s);
    EXPECT_NEAR(*r.magnetometer_time_offset_s, 0.02, 0.001) << "seed " << seed;
    EXPECT_GT(*r.magnetometer_time_offset_sigma_s, 0);
    EXPECT_LT(*r.magnetometer_time_offset_sigma_s, 0.002);  // measured 0.95–1.3 ms
  }
}

TEST(TimeOffset, NoDelayEstimatesZeroWithinItsSigma) {
  int within_2sigma = 0;
  for (std::uint64_t seed = 1; seed <= 6; ++seed) {
    const CalibrationResult r = calibrate(simulated(seed, 0), CalibrateOptions{});
    ASSERT_TRUE(r.magnetometer_time_offset_s && r.magnetometer_time_offset_sigma_s);
    const double tau = *r.magnetometer_time_offset_s, sigma = *r.magnetometer_time_offset_sigma_s;
    std::printf("seed %d: offset %.5f s ± %.5f\n", static_cast<int>(seed), tau, sigma);
    EXPECT_LT(std::abs(tau), 3 * sigma) << "seed " << seed;
    within_2sigma += std::abs(tau) < 2 * sigma;
  }
  EXPECT_GE(within_2sigma, 4);
}

TEST(TimeOffset, OffOnRequestAndWithoutRotation) {
  CalibrateOptions opt;
  opt.refined.estimate_time_offset = false;
  const CalibrationResult r = calibrate(simulated(2, 0.02), opt);
  EXPECT_FALSE(r.magnetometer_time_offset_s);
  EXPECT_EQ(round_trip(r).magnetometer_time_offset_s, 0);
  EXPECT_EQ(calibration_to_json(r).find("magnetometer_time_offset_s"), std::string::npos);
}

TEST(TimeOffset, RoundTripsAndIsAppliedAgainstTheTruth) {
  const Log log = simulated(5, 0.02);
  const CalibrationResult r = calibrate(log, CalibrateOptions{});
  const CalibrationFile cal = round_trip(r);
  ASSERT_TRUE(r.magnetometer_time_offset_s);
  EXPECT_DOUBLE_EQ(cal.magnetometer_time_offset_s, *r.magnetometer_time_offset_s);
  const nlohmann::json j = nlohmann::json::parse(calibration_to_json(r));
  EXPECT_DOUBLE_EQ(j.at("uncertainty_1sigma").at("magnetometer_time_offset_s").get<double>(), *r.magnetometer_time_offset_sigma_s);
  // The magnetometer re-stamped when it measured: its samples meet the attitude of that time.
  const Log applied = field_for_calibration(cal, log);
  ASSERT_EQ(applied.mag.size(), log.mag.size());
  EXPECT_NEAR(log.mag[10].t - applied.mag[10].t, cal.magnetometer_time_offset_s, 1e-12);
  const double with = evaluate_against_ground_truth(cal.S, applied).rms_deg;
  const double without = evaluate_against_ground_truth(cal.S, log).rms_deg;
  std::printf("heading RMS against the truth: %.3f° with the offset, %.3f° without\n", with, without);
  EXPECT_LT(with, 0.85 * without);  // measured 0.73×: the turns are slow (0.2 rad/s)
}

TEST(TimeOffset, BadFieldIsAnInputError) {
  const std::string base = R"({"format": "ironcal.calibration.v1", "S": [[0,1,0,0],[0,0,1,0],[0,0,0,1]], )";
  EXPECT_THROW(calibration_from_json(base + R"("magnetometer_time_offset_s": "x"})", "c.json"), InputError);
  EXPECT_THROW(calibration_from_json(base + R"("magnetometer_time_offset_s": 5})", "c.json"), InputError);
  EXPECT_DOUBLE_EQ(calibration_from_json(base + R"("magnetometer_time_offset_s": -0.004})", "c.json").magnetometer_time_offset_s,
                   -0.004);
}

TEST(TimeOffset, ExportedAsPx4MagDelayAndNamedWhereNoParameterExists) {
  CalibrationFile cal;
  cal.method = "refined";
  cal.S << 0.01, 1, 0, 0, -0.02, 0, 1, 0, 0.03, 0, 0, 1;
  cal.field_units = "gauss";
  cal.horizontal_field = 0.2;  // an Earth field in gauss (|m| 0.4 G), which every export checks
  cal.inclination = deg2rad(60);
  cal.magnetometer_time_offset_s = 0.0123;
  const ExportResult px4 = export_calibration_file(cal, "c.json", {"px4", "", 0, false, true});
  EXPECT_NE(px4.text.find("\nparam set EKF2_MAG_DELAY 12.3\n"), std::string::npos) << px4.text;
  const ExportResult qgc = export_calibration_file(cal, "c.json", {"qgc", "", 0, false, true});
  EXPECT_NE(qgc.text.find("\n1\t1\tEKF2_MAG_DELAY\t12.3\t9\n"), std::string::npos) << qgc.text;
  const ExportResult ap = export_calibration_file(cal, "c.json", {"ardupilot", "", 0, false, true});
  EXPECT_NE(ap.text.find("no parameter"), std::string::npos);
  EXPECT_EQ(ap.text.find("DELAY"), std::string::npos);
  const ExportResult c = export_calibration_file(cal, "c.json", {"c-header", "", 0, false, true});
  const size_t tau_at = c.text.find("ironcal_mag_time_offset_s = 1.23");
  ASSERT_NE(tau_at, std::string::npos) << c.text;
  EXPECT_LT(tau_at, c.text.rfind("#endif"));
  // EKF2_MAG_DELAY cannot be negative: 0, and a warning.
  cal.magnetometer_time_offset_s = -0.004;
  const ExportResult neg = export_calibration_file(cal, "c.json", {"px4", "", 0, false, true});
  EXPECT_NE(neg.text.find("param set EKF2_MAG_DELAY 0\n"), std::string::npos) << neg.text;
  ASSERT_FALSE(neg.warnings.empty());
  EXPECT_NE(neg.warnings.back().find("EKF2_MAG_DELAY"), std::string::npos);
  // Without an offset the export is as before.
  cal.magnetometer_time_offset_s = 0;
  EXPECT_EQ(export_calibration_file(cal, "c.json", {"px4", "", 0, false, true}).text.find("EKF2_MAG_DELAY"), std::string::npos);
}

class TimeOffsetCli : public ironcal::test::CliTest {};

TEST_F(TimeOffsetCli, SimulateWithADelayCalibrateAndCompare) {
  ASSERT_EQ(run("simulate --seed 7 --mag-delay 0.02 -o " + p("log.csv") + " --truth " + p("truth.json")).status, 0);
  ASSERT_EQ(run("calibrate " + p("log.csv") + " -o " + p("cal.json")).status, 0);
  const nlohmann::json j = nlohmann::json::parse(ironcal::test::slurp(p("cal.json")));
  EXPECT_NEAR(j.at("magnetometer_time_offset_s").get<double>(), 0.02, 0.001);
  EXPECT_NEAR(nlohmann::json::parse(ironcal::test::slurp(p("truth.json"))).at("mag_delay_s").get<double>(), 0.02, 1e-12);
  ASSERT_EQ(run("calibrate --no-time-offset " + p("log.csv") + " -o " + p("cal0.json")).status, 0);
  EXPECT_FALSE(nlohmann::json::parse(ironcal::test::slurp(p("cal0.json"))).contains("magnetometer_time_offset_s"));
  // evaluate against the log's truth reads the sample when it was measured: better than without.
  const ironcal::test::CmdResult with = run("evaluate --json " + p("cal.json") + " " + p("log.csv"));
  const ironcal::test::CmdResult without = run("evaluate --json " + p("cal0.json") + " " + p("log.csv"));
  ASSERT_EQ(with.status, 0) << with.err;
  ASSERT_EQ(without.status, 0) << without.err;
  EXPECT_LT(nlohmann::json::parse(with.out).at("rms_deg").get<double>(),
            nlohmann::json::parse(without.out).at("rms_deg").get<double>());
  ASSERT_EQ(run("simulate --mag-delay 2 -o " + p("bad.csv")).status, 2);
}
