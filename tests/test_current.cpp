// Current compensation (pipeline/current_comp.hpp, calibrate --current): a simulated procedure
// whose raw field gains c·I(t) from a varying battery current. With --current the calibration
// recovers c and the heading test of the current-free distortion; without it, S absorbs what it
// can and the heading suffers. Exports carry c in each firmware's form.
#include "io/calibration_json.hpp"
#include "io/export.hpp"
#include "pipeline/calibrate.hpp"
#include "pipeline/current_comp.hpp"
#include "sim/evaluate.hpp"
#include "sim/simulate.hpp"
#include "util/errors.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

using namespace ironcal;
using namespace ironcal::app;

namespace {

const Eigen::Vector3d kCoupling(0.004, -0.003, 0.006);  // gauss per A: 0.1 G at 25 A

double amps_at(double t) { return 15 + 10 * std::sin(0.37 * t) + 4 * std::sin(1.3 * t + 0.5); }

Log with_current(Log log, const Eigen::Vector3d& c) {
  for (double t = log.imu.front().t; t <= log.imu.back().t; t += 0.1) log.current.push_back({t, amps_at(t)});
  for (MagSample& m : log.mag) m.mag += c * current_at(log, m.t);
  return log;
}

}  // namespace

TEST(Current, InterpolatedAndHeldAtTheEnds) {
  Log log;
  log.current = {{1, 10}, {2, 20}, {4, 0}};
  EXPECT_DOUBLE_EQ(current_at(log, 0), 10);
  EXPECT_DOUBLE_EQ(current_at(log, 1.5), 15);
  EXPECT_DOUBLE_EQ(current_at(log, 3), 10);
  EXPECT_DOUBLE_EQ(current_at(log, 9), 0);
  EXPECT_THROW(current_at(Log{}, std::vector<Observation>(1)), InputError);
}

TEST(Current, CouplingRecoveredAndTheHeadingWithIt) {
  for (std::uint64_t seed : {1, 2, 3}) {
    SimConfig cfg;
    cfg.seed = seed;
    SimTruth truth;
    const Log log = with_current(simulate(cfg, &truth), kCoupling);
    CalibrateOptions opt;
    opt.refined.current_compensation = true;
    const CalibrationResult r = calibrate(log, opt);
    ASSERT_TRUE(r.current.has_value());
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(r.current->per_ampere[k], kCoupling[k], 4 * r.current->sigma[k] + 2e-5) << "seed " << seed << " axis " << k;
      EXPECT_LT(r.current->sigma[k], 2e-4);
    }
    EXPECT_LT(heading_test(r.S, truth).worst_max_abs_deg(), 0.3) << "seed " << seed;
    CalibrateOptions no_split;  // the current's field looks like changes of the distortion
    no_split.split_on_change = false;
    no_split.refined.current_auto = false;
    no_split.accept_poor = true;  // refused otherwise: the unmodelled current enters its prediction
    const CalibrationResult plain = calibrate(log, no_split);
    EXPECT_GT(heading_test(plain.S, truth).worst_max_abs_deg(), 2 * heading_test(r.S, truth).worst_max_abs_deg())
        << "seed " << seed << ": the current should matter";
  }
}

// Without --current, a log whose current varies gets the compensation by itself, and says so.
TEST(Current, OnByItselfWhenTheCurrentVaries) {
  SimConfig cfg;
  SimTruth truth;
  const Log log = with_current(simulate(cfg, &truth), kCoupling);
  const CalibrationResult r = calibrate(log, CalibrateOptions{});
  ASSERT_TRUE(r.current.has_value());
  EXPECT_LT(heading_test(r.S, truth).worst_max_abs_deg(), 0.3);
  EXPECT_TRUE(std::any_of(r.notes.begin(), r.notes.end(),
                          [](const std::string& w) { return w.find("the battery current varies") != std::string::npos; }));
  Log steady = simulate(cfg, &truth);
  for (double t = 0; t <= steady.imu.back().t; t += 0.1) steady.current.push_back({t, 12.0 + 0.1 * std::sin(t)});
  EXPECT_FALSE(calibrate(steady, CalibrateOptions{}).current.has_value());  // 0.07 A of spread: left alone
}

TEST(Current, ConstantCurrentIsADiagnosis) {
  SimConfig cfg;
  SimTruth truth;
  Log log = simulate(cfg, &truth);
  for (double t = 0; t <= log.imu.back().t; t += 0.1) log.current.push_back({t, 12.0});
  CalibrateOptions opt;
  opt.refined.current_compensation = true;
  try {
    calibrate(log, opt);
    ADD_FAILURE() << "a constant current was accepted";
  } catch (const DegenerateData& e) {
    EXPECT_NE(std::string(e.what()).find("hardly varies"), std::string::npos) << e.what();
  }
  EXPECT_THROW(calibrate(simulate(cfg, &truth), opt), InputError);  // no current stream at all
}

// JSON round trip, and the exports: the firmware's formula with its current term gives the
// calibrated field of m − c·I (ArduPilot correct_field; PX4 Magnetometer::Correct).
TEST(Current, JsonAndFirmwareExportsCarryIt) {
  SimConfig cfg;
  SimTruth truth;
  const Log log = with_current(simulate(cfg, &truth), kCoupling);
  CalibrateOptions opt;
  opt.refined.current_compensation = true;
  const CalibrationResult r = calibrate(log, opt);
  const CalibrationFile cal = calibration_from_json(calibration_to_json(r), "cal.json");
  ASSERT_TRUE(cal.current_per_ampere.has_value());
  EXPECT_TRUE(cal.current_per_ampere->isApprox(r.current->per_ampere, 1e-12));
  const Log corrected = field_for_calibration(cal, log);
  EXPECT_NEAR((corrected.mag[100].mag - log.mag[100].mag).norm(),
              (r.current->per_ampere * current_at(log, log.mag[100].t)).norm(), 1e-12);

  ExportOptions eo;
  eo.raw_units = FieldUnits::Gauss;
  eo.current_per_ampere = cal.current_per_ampere;
  eo.format = ExportFormat::ArduPilot;
  const std::string ap = export_calibration(cal.S, eo).text;
  eo.format = ExportFormat::Px4;
  const std::string px = export_calibration(cal.S, eo).text;
  auto value = [](const std::string& text, const std::string& name, char sep) {
    const size_t at = text.find("\n" + name + sep);
    EXPECT_NE(at, std::string::npos) << name;
    return std::stod(text.substr(at + name.size() + 2));
  };
  EXPECT_EQ(value(ap, "COMPASS_MOTCT", ','), 2);
  EXPECT_EQ(value(px, "param set CAL_MAG_COMP_TYP", ' '), 2);
  ParamMap p;
  for (const char* n : {"OFS_X", "OFS_Y", "OFS_Z", "DIA_X", "DIA_Y", "DIA_Z", "ODI_X", "ODI_Y", "ODI_Z", "MOT_X", "MOT_Y", "MOT_Z"})
    p[std::string("COMPASS_") + n] = value(ap, std::string("COMPASS_") + n, ',');
  for (const char* n : {"COMPASS_ORIENT", "CUST_ROT1_ROLL", "CUST_ROT1_PITCH", "CUST_ROT1_YAW"}) p[n] = value(ap, n, ',');
  EXPECT_EQ(p["COMPASS_ORIENT"], kArduPilotCustomRotation1);
  const SymmetricSplit split = split_symmetric(cal.S);
  const Eigen::Vector3d mot(p["COMPASS_MOT_X"], p["COMPASS_MOT_Y"], p["COMPASS_MOT_Z"]);
  const Eigen::Vector3d comp(value(px, "param set CAL_MAG0_XCOMP", ' '), value(px, "param set CAL_MAG0_YCOMP", ' '),
                             value(px, "param set CAL_MAG0_ZCOMP", ' '));
  const Eigen::Vector3d off(value(px, "param set CAL_MAG0_XOFF", ' '), value(px, "param set CAL_MAG0_YOFF", ' '),
                            value(px, "param set CAL_MAG0_ZOFF", ' '));
  for (size_t i : {size_t(50), size_t(3000)}) {
    const Eigen::Vector3d m = log.mag[i].mag;
    const double amps = current_at(log, log.mag[i].t);
    // ironcal normalised as exported; PX4 without the rotation it cannot hold, ArduPilot with it
    // in its custom orientation (rotate_field before correct_field).
    const Eigen::Vector3d want = split.P * (m - *cal.current_per_ampere * amps - split.hard_iron) / split.det_scale;
    const Eigen::Vector3d ardupilot =
        ardupilot_correct_field(ardupilot_compass(p, 0), ardupilot_orientation(p, 0) * (1000 * m), mot * amps);
    EXPECT_LT((ardupilot - 1000 * split.R * want).norm(), 1e-3 * (1000 * want).norm()) << i;
    const Eigen::Vector3d px4 = split.P / split.det_scale * ((m + comp * amps / 1000) - off);
    EXPECT_LT((px4 - want).norm(), 1e-3 * want.norm()) << i;
  }
}
