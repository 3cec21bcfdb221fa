// How a log is read and what it says of itself: the magnetometer's unit from the header or
// --mag-units, the firmware logs' forward axis, notes apart from warnings, the extra columns of the
// log CSV (current, GNSS, the flight controller's attitude), the calibration's "log_reading",
// several compasses (calibrate_log_instances, compass_agreement).
#include "io/calibration_json.hpp"
#include "io/dataflash.hpp"
#include "io/dataflash_write.hpp"
#include "io/files.hpp"
#include "io/log_csv.hpp"
#include "io/ulog.hpp"
#include "io/ulog_write.hpp"
#include "ironcal/conventions.hpp"
#include "pipeline/calibrate.hpp"
#include "pipeline/compass_agreement.hpp"
#include "sim/evaluate.hpp"
#include "sim/simulate.hpp"
#include "sim/vehicle_log.hpp"
#include "util/errors.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <string>

namespace ironcal::app {
namespace {

std::string message_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

// A short log CSV whose magnetometer headers are `mx_header` with x/y/z in place of '#'.
std::string csv_with_mag_headers(const std::string& mx_header) {
  std::string h = mx_header, out = "t,gx,gy,gz,ax,ay,az";
  for (const char a : {'x', 'y', 'z'}) {
    std::string c = h;
    c[c.find('#')] = a;
    out += "," + c;
  }
  out += "\n";
  for (int i = 0; i < 20; ++i)
    out += std::to_string(0.01 * i) + ",0,0,0,0,0,9.81," + std::to_string(20 + i) + ",5,-40\n";
  return out;
}

TEST(LogReading, HeaderUnitSuffixesNameTheFieldUnit) {
  EXPECT_EQ(parse_log(csv_with_mag_headers("m# (uT)"), "a.csv", {}).field_units, "uT");
  EXPECT_EQ(parse_log(csv_with_mag_headers("m# (gauss)"), "a.csv", {}).field_units, "gauss");
  EXPECT_EQ(parse_log(csv_with_mag_headers("m# (mGauss)"), "a.csv", {}).field_units, "mGauss");
  EXPECT_EQ(parse_log(csv_with_mag_headers("m# (mG)"), "a.csv", {}).field_units, "mGauss");
  EXPECT_EQ(parse_log(csv_with_mag_headers("m#"), "a.csv", {}).field_units, "log");
  const Log one = parse_log(csv_with_mag_headers("m# (uT)"), "a.csv", {});
  EXPECT_EQ(one.mag.front().mag, Eigen::Vector3d(20, 5, -40));  // read as logged: the unit is a label
}

TEST(LogReading, MagUnitsFlagSetsTheUnitAndAConflictNamesBoth) {
  LogOptions opt;
  opt.mag_units = "uT";
  EXPECT_EQ(parse_log(csv_with_mag_headers("m#"), "a.csv", opt).field_units, "uT");
  EXPECT_EQ(parse_log(csv_with_mag_headers("m# (uT)"), "a.csv", opt).field_units, "uT");
  const std::string m = message_of([&] { parse_log(csv_with_mag_headers("m# (gauss)"), "a.csv", opt); });
  EXPECT_NE(m.find("--mag-units uT"), std::string::npos) << m;
  EXPECT_NE(m.find("gauss"), std::string::npos) << m;
  EXPECT_NE(m.find("a.csv:1"), std::string::npos) << m;
  EXPECT_NE(message_of([] { parse_mag_units("tesla"); }).find("--mag-units"), std::string::npos);
  EXPECT_EQ(parse_mag_units("µT"), "uT");
  EXPECT_EQ(parse_mag_units("mG"), "mGauss");
  std::string mixed = csv_with_mag_headers("m# (uT)");
  mixed.replace(mixed.find("mz (uT)"), 7, "mz (gauss)");
  EXPECT_NE(message_of([&] { parse_log(mixed, "a.csv", {}); }).find("different units"), std::string::npos);
}

TEST(LogReading, FirmwareUnitAgainstTheFlag) {
  SimConfig cfg;
  cfg.seed = 5;
  SimTruth truth;
  const SimulatedFile bin = write_simulated(simulate(cfg, &truth), truth, SimFormat::Dataflash);
  LogOptions opt;
  opt.mag_units = "mGauss";
  EXPECT_EQ(parse_dataflash(bin.bytes, "s.bin", opt).field_units, "mGauss");
  opt.mag_units = "uT";
  const std::string m = message_of([&] { parse_dataflash(bin.bytes, "s.bin", opt); });
  EXPECT_NE(m.find("--mag-units uT conflicts"), std::string::npos) << m;
  EXPECT_NE(m.find("mGauss"), std::string::npos) << m;
}

SimConfig flight(std::uint64_t seed) {
  SimConfig cfg;
  cfg.seed = seed;
  cfg.profile = SimProfile::Flight;
  return cfg;
}

// A simulated ArduPilot or PX4 flight starts with the nose north (heading0 = 0): read with no
// flag, its forward axis is FRD's +x and calibrate reports the true initial heading.
TEST(LogReading, FirmwareLogsUseTheirOwnForwardAxis) {
  SimConfig cfg = flight(2);
  cfg.heading0_deg = 0;
  SimTruth truth;
  const Log sim = simulate(cfg, &truth);
  for (const SimFormat f : {SimFormat::Dataflash, SimFormat::Ulog}) {
    const SimulatedFile file = write_simulated(sim, truth, f);
    const Log log = f == SimFormat::Ulog ? parse_ulog(file.bytes, "f.ulg", {}) : parse_dataflash(file.bytes, "f.bin", {});
    EXPECT_EQ(log.reading.forward, "+x");
    CalibrateOptions opt;
    opt.forward_from_log = true;
    const CalibrationResult r = calibrate(log, opt);
    ASSERT_TRUE(r.has_field);
    EXPECT_LT(std::abs(rad2deg(wrap_pi(r.heading0))), 2.0) << rad2deg(r.heading0);
    EXPECT_EQ(r.reading.forward, "+x");
    EXPECT_TRUE(r.warnings.empty()) << r.warnings.front();  // a clean flight: nothing to act on
    EXPECT_FALSE(r.notes.empty());                            // what was read is a note
    const CalibrationResult paper = calibrate(log, CalibrateOptions{});  // +y: FRD's right wing
    EXPECT_GT(std::abs(rad2deg(wrap_pi(paper.heading0))), 80.0);
  }
  EXPECT_EQ(parse_log(format_log_csv(sim), "f.csv", {}).reading.forward, "+y");
}

TEST(LogReading, ExtraColumnsRoundTrip) {
  SimConfig cfg = flight(3);
  SimTruth truth;
  Log sim = simulate(cfg, &truth);
  ASSERT_FALSE(sim.current.empty());
  ASSERT_FALSE(sim.position.empty());
  sim.fc_attitude = {sim.truth[10], sim.truth[500]};
  sim.fc_attitude[0].moving = sim.fc_attitude[1].moving = true;
  const std::string csv = format_log_csv(sim);
  EXPECT_EQ(csv.rfind("t,gx,gy,gz,ax,ay,az,mx (gauss),my (gauss),mz (gauss),gt_qw", 0), 0u);
  EXPECT_NE(csv.substr(0, csv.find('\n')).find("current (A),lat (deg),lon (deg),alt (m)"), std::string::npos);
  const Log back = parse_log(csv, "f.csv", {});
  EXPECT_EQ(back.field_units, "gauss");
  ASSERT_EQ(back.current.size(), sim.current.size());
  for (size_t i = 0; i < sim.current.size(); ++i) {
    EXPECT_EQ(back.current[i].t, sim.current[i].t);
    EXPECT_EQ(back.current[i].amps, sim.current[i].amps);
  }
  ASSERT_EQ(back.position.size(), sim.position.size());
  for (size_t i = 0; i < sim.position.size(); ++i) {
    EXPECT_NEAR(back.position[i].lat_rad, sim.position[i].lat_rad, 1e-15);
    EXPECT_NEAR(back.position[i].lon_rad, sim.position[i].lon_rad, 1e-15);
    EXPECT_EQ(back.position[i].alt_m, sim.position[i].alt_m);
    if (std::isfinite(sim.position[i].unix_s)) EXPECT_EQ(back.position[i].unix_s, sim.position[i].unix_s);
  }
  ASSERT_EQ(back.fc_attitude.size(), 2u);
  EXPECT_LT(back.fc_attitude[1].q_b2t.angularDistance(sim.fc_attitude[1].q_b2t), 1e-12);
  EXPECT_EQ(format_log_csv(back), csv);
  // A GNSS fix needs all of lat, lon, alt.
  std::string cut = csv;
  cut.replace(cut.find(",alt (m)"), 8, ",height");
  EXPECT_NE(message_of([&] { parse_log(cut, "f.csv", {}); }).find("lat, lon, alt"), std::string::npos);
}

TEST(LogReading, CalibrationJsonRemembersHowTheLogWasRead) {
  SimConfig cfg;
  cfg.seed = 4;
  SimTruth truth;
  LogOptions opt;
  opt.gyro_axes = parse_axis_map("-x,-y,z", "--gyro-axes");
  opt.accel_axes = parse_axis_map("-x,-y,z", "--accel-axes");
  opt.mag_axes = parse_axis_map("-x,-y,z", "--mag-axes");
  opt.mag_units = "gauss";
  const Log log = parse_log(format_log_csv(simulate(cfg, &truth)), "s.csv", opt);
  CalibrateOptions copt;
  copt.attitude.forward_body = Eigen::Vector3d(0, -1, 0);
  const CalibrationResult r = calibrate(log, copt);
  const CalibrationFile c = calibration_from_json(calibration_to_json(r), "c.json");
  ASSERT_TRUE(c.reading.has_value());
  EXPECT_EQ(to_string(c.reading->mag_axes), "-x,-y,z");
  EXPECT_EQ(to_string(c.reading->gyro_axes), "-x,-y,z");
  EXPECT_EQ(c.reading->gyro_units, "rad/s");
  EXPECT_EQ(c.reading->accel_sign, "specific-force");
  EXPECT_EQ(c.reading->forward, "-y");
  EXPECT_EQ(c.field_units, "gauss");
  nlohmann::json j = nlohmann::json::parse(calibration_to_json(r));
  j["log_reading"]["mag_axes"] = "x,x,z";
  const std::string m = message_of([&] { calibration_from_json(j.dump(), "c.json"); });
  EXPECT_NE(m.find("log_reading"), std::string::npos) << m;
}

// Two compasses of one DataFlash flight: the second rotated 20° about the vertical and with its
// own hard iron. calibrate_log_instances calibrates both; as logged their headings differ, and
// after calibration they agree.
TEST(LogReading, EveryCompassOfALog) {
  SimConfig cfg = flight(1);
  SimTruth truth;
  const Log sim = simulate(cfg, &truth);
  const Eigen::Matrix3d turn = Eigen::AngleAxisd(deg2rad(20.0), Eigen::Vector3d::UnitZ()).toRotationMatrix();
  DataflashWriteOptions w;
  const Log frd = rotate_body_axes(sim, sim_to_frd());
  w.extra_mags = {second_compass(frd, sim_to_frd() * turn * sim_to_frd().transpose(), Eigen::Vector3d(0.05, -0.08, 0.02))};
  const SimulatedFile file{format_dataflash(frd, w), truth};
  const std::string path = (std::filesystem::temp_directory_path() / "ironcal_two_compasses.bin").string();
  write_file_atomic(path, file.bytes);
  CalibrateOptions opt;
  opt.forward_from_log = true;
  const std::vector<InstanceCalibration> all = calibrate_log_instances(path, LogOptions{}, opt);
  ASSERT_EQ(all.size(), 2u);
  for (int i = 0; i < 2; ++i) {
    ASSERT_TRUE(all[i].result) << all[i].error;
    EXPECT_EQ(all[i].instance, i);
    EXPECT_EQ(all[i].result->instance, i);
  }
  LogOptions one;
  one.mag_instance = 0;
  const Log a = read_log(path, one);
  one.mag_instance = 1;
  const Log b = read_log(path, one);
  EXPECT_EQ(a.mag_instances, (std::vector<int>{0, 1}));
  const Eigen::Vector3d fwd(1, 0, 0);
  const CompassAgreement raw = compasses_as_logged(a, {b}, fwd).at(0);
  const CompassAgreement cal = compass_agreement(a, b, all[0].result->S, all[1].result->S, fwd, true);
  std::printf("%s\n%s\n", format_compass_agreement(raw).c_str(), format_compass_agreement(cal).c_str());
  EXPECT_GT(raw.samples, 1000);
  EXPECT_GT(raw.rms_deg, 5.0);
  EXPECT_LT(cal.rms_deg, 1.0);
  EXPECT_LT(std::abs(cal.mean_deg), 0.5);
  EXPECT_NE(format_compass_agreement(cal).find("instance 0 vs 1 (calibrated)"), std::string::npos);
  // A log CSV has one magnetometer.
  const std::string csv = (std::filesystem::temp_directory_path() / "ironcal_one_compass.csv").string();
  write_file_atomic(csv, format_log_csv(sim));
  EXPECT_NE(message_of([&] { calibrate_log_instances(csv, LogOptions{}, opt); }).find("--mag all"), std::string::npos);
  std::filesystem::remove(path);
  std::filesystem::remove(csv);
}

}  // namespace
}  // namespace ironcal::app
