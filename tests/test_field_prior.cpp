// The World Magnetic Model as a prior of the calibration (pipeline/field_prior.hpp): from
// --location or the log's GNSS, the inclination guess and m0 in the log's units, and the warning
// when the data disagree with the model.
#include "ironcal/conventions.hpp"
#include "pipeline/calibrate.hpp"
#include "pipeline/field_prior.hpp"
#include "sim/simulate.hpp"

#include <gtest/gtest.h>

#include <algorithm>

using namespace ironcal;
using namespace ironcal::app;

namespace {

const GeodeticPosition kMunich{deg2rad(48.1), deg2rad(11.6), 500};

bool any_has(const std::vector<std::string>& ws, const std::string& part) {
  return std::any_of(ws.begin(), ws.end(), [&](const std::string& w) { return w.find(part) != std::string::npos; });
}

}  // namespace

TEST(FieldPrior, NoneWithoutALocation) {
  EXPECT_FALSE(field_prior(Log{}, FieldModelOptions{}).has_value());
}

TEST(FieldPrior, FromTheOptionInTheLogsUnits) {
  Log log;
  log.field_units = "mGauss";
  FieldModelOptions opt;
  opt.location = kMunich;
  opt.decimal_year = 2026.5;
  const auto p = field_prior(log, opt);
  ASSERT_TRUE(p.has_value());
  const MagneticField f = magnetic_field(wmm2025(), kMunich, 2026.5);
  EXPECT_DOUBLE_EQ(p->field.inclination_rad, f.inclination_rad);
  ASSERT_TRUE(p->horizontal_in_log_units.has_value());
  EXPECT_NEAR(*p->horizontal_in_log_units, f.horizontal_tesla * 1e7, 1e-9);
  EXPECT_TRUE(p->warnings.empty());
  log.field_units = "log";  // a unit the log does not say: no m0
  EXPECT_FALSE(field_prior(log, opt)->horizontal_in_log_units.has_value());
}

TEST(FieldPrior, FromTheLogsFixesAndTheirTime) {
  Log log;
  log.field_units = "gauss";
  const double unix_2027_07_02 = 1814400000;  // 2027-07-01T12:00:00Z + ~12 h
  for (int k = 0; k < 5; ++k)
    log.position.push_back({double(k), kMunich.latitude_rad + 1e-5 * k, kMunich.longitude_rad, 500, unix_2027_07_02 + k});
  log.position.push_back({9, 0.5, 0.5, 9000, 0});  // an outlier the median ignores
  const auto p = field_prior(log, FieldModelOptions{});
  ASSERT_TRUE(p.has_value());
  EXPECT_NE(p->source.find("6 fixes"), std::string::npos);
  EXPECT_NEAR(p->where.latitude_rad, kMunich.latitude_rad + 2e-5, 1e-5);
  EXPECT_NEAR(p->decimal_year, decimal_year_from_unix_seconds(unix_2027_07_02 + 2), 1e-6);
}

TEST(FieldPrior, OutsideTheValidityOrWithoutADateWarns) {
  FieldModelOptions opt;
  opt.location = kMunich;
  opt.decimal_year = 2031.5;
  EXPECT_TRUE(any_has(field_prior(Log{}, opt)->warnings, "outside WMM2025's validity"));
  opt.decimal_year.reset();
  const FieldPrior undated = *field_prior(Log{}, opt);
  EXPECT_DOUBLE_EQ(undated.decimal_year, 2025.0);
  EXPECT_TRUE(any_has(undated.warnings, "no date"));
}

TEST(FieldPrior, DisagreementNeedsMoreThanBothSigmasAndTwoDegrees) {
  FieldModelOptions opt;
  opt.location = kMunich;
  opt.decimal_year = 2026;
  const FieldPrior p = *field_prior(Log{}, opt);
  const double I = p.field.inclination_rad;
  EXPECT_FALSE(inclination_disagreement(p, I + deg2rad(1.9), deg2rad(0.01)));
  EXPECT_TRUE(inclination_disagreement(p, I + deg2rad(2.1), deg2rad(0.01)));
  EXPECT_FALSE(inclination_disagreement(p, I + deg2rad(2.1), deg2rad(1.0)));  // 3σ of a poor estimate
}

// The simulated procedure at Munich's inclination: with --location the calibration agrees with
// the model and maps to its horizontal field; at a wrong place it says so.
TEST(FieldPrior, CalibrationTakesTheModelsFieldAndFlagsTheWrongPlace) {
  const MagneticField f = magnetic_field(wmm2025(), kMunich, 2026);
  SimConfig cfg;
  cfg.inclination_deg = rad2deg(f.inclination_rad);
  cfg.horizontal_field = f.horizontal_tesla * 1e4;  // gauss
  SimTruth truth;
  Log log = simulate(cfg, &truth);
  log.field_units = "gauss";
  CalibrateOptions opt;
  opt.field_model.location = kMunich;
  opt.field_model.decimal_year = 2026;
  const CalibrationResult r = calibrate(log, opt);
  EXPECT_NEAR(r.horizontal_field, cfg.horizontal_field, 1e-12);
  EXPECT_NEAR(rad2deg(r.inclination), cfg.inclination_deg, 0.2);
  EXPECT_TRUE(any_has(r.notes, "World Magnetic Model at --location"));
  EXPECT_FALSE(any_has(r.warnings, "differs from the World Magnetic Model"));
  opt.field_model.location = GeodeticPosition{deg2rad(-10.0), deg2rad(11.6), 0};  // near the dip equator
  const CalibrationResult wrong = calibrate(log, opt);
  EXPECT_TRUE(any_has(wrong.warnings, "differs from the World Magnetic Model")) << wrong.warnings.back();
}
