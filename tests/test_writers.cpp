// The ULog and DataFlash writers: a round trip through the project's readers (units, scaling,
// the int16 milligauss quantum, timestamps, several instances), ArduPilot's correct_field on a
// hand-computed case, a prior calibration as the firmware applies it, the simulator's flight and
// current, and calibrations of the written files measured against the simulation's truth.
#include "cli_harness.hpp"
#include "io/ardupilot_compass.hpp"
#include "io/dataflash.hpp"
#include "io/dataflash_reader.hpp"
#include "io/dataflash_write.hpp"
#include "io/files.hpp"
#include "io/log_csv.hpp"
#include "io/log_write.hpp"
#include "io/ulog.hpp"
#include "io/ulog_reader.hpp"
#include "io/ulog_write.hpp"
#include "util/parallel.hpp"
#include "ironcal/conventions.hpp"
#include "pipeline/calibrate.hpp"
#include "sim/evaluate.hpp"
#include "sim/simulate.hpp"
#include "sim/vehicle_log.hpp"
#include "util/errors.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>

using namespace ironcal;
using namespace ironcal::app;

namespace {

// 20 s of the procedure at 50 Hz, with the battery current and GNSS fixes the procedure leaves
// out by default; in FRD as a vehicle logs it.
SimConfig short_procedure(std::uint64_t seed = 4) {
  SimConfig c;
  c.seed = seed;
  c.rate_hz = 50;
  c.static_s = 2;
  c.turn_s = 6;
  c.battery.rate_hz = 10;
  c.site.rate_hz = 5;
  return c;
}

Log frd_log(const SimConfig& c) { return rotate_body_axes(simulate(c, nullptr), sim_to_frd()); }

// A second magnetometer: every other sample of the first, 3 ms later, scaled and shifted.
std::vector<MagSample> second_magnetometer(const Log& log) {
  std::vector<MagSample> out;
  for (size_t i = 0; i < log.mag.size(); i += 2)
    out.push_back({log.mag[i].t + 0.003, 0.9 * log.mag[i].mag + Eigen::Vector3d(0.05, -0.02, 0.01), 0});
  return out;
}

// The largest |a − b| over the samples, relative to max(1, |a|), and of the times (s).
struct RoundTripError {
  double value = 0, time = 0;
};
template <class A, class B, class F> RoundTripError compare(const A& a, const B& b, F value) {
  RoundTripError e;
  for (size_t i = 0; i < a.size() && i < b.size(); ++i) {
    e.time = std::max(e.time, std::abs(a[i].t - b[i].t));
    const Eigen::Vector3d va = value(a[i]), vb = value(b[i]);
    e.value = std::max(e.value, ((va - vb).array().abs() / va.array().abs().max(1.0)).maxCoeff());
  }
  return e;
}

struct ImuRoundTrip {
  RoundTripError gyro, accel;
};
ImuRoundTrip compare_imu(const Log& written, const Log& read) {
  EXPECT_EQ(read.imu.size(), written.imu.size());
  return {compare(written.imu, read.imu, [](const ImuSample& s) { return s.gyro; }),
          compare(written.imu, read.imu, [](const ImuSample& s) { return s.accel; })};
}

double worst_heading_error(const Log& log, const SimTruth& truth) {
  const CalibrationResult r = calibrate(log, CalibrateOptions{});
  return heading_test(r.S, truth).worst_max_abs_deg();
}

const dataflash::Format& df_format(const dataflash::File& f, const std::string& name) {
  const dataflash::Format* fmt = dataflash::find(f, name);
  if (!fmt) throw std::runtime_error("no FMT of " + name);
  return *fmt;
}

}  // namespace

// The symmetric matrix in full and the motor offset after it (DataFlash.CorrectFieldByHand checks
// a simpler case without the motor).
TEST(Writers, CorrectFieldWithMotorOffsetByHand) {
  const ParamMap p = {{"COMPASS_OFS_X", 10},   {"COMPASS_OFS_Y", 20},    {"COMPASS_OFS_Z", -30},  {"COMPASS_SCALE", 1.1},
                      {"COMPASS_DIA_X", 1.1},  {"COMPASS_DIA_Y", 0.9},   {"COMPASS_DIA_Z", 1.0},  {"COMPASS_ODI_X", 0.05},
                      {"COMPASS_ODI_Y", -0.02}, {"COMPASS_ODI_Z", 0.01}, {"COMPASS_MOT_X", 2},    {"COMPASS_MOT_Y", -1},
                      {"COMPASS_MOT_Z", 0.5},  {"COMPASS_MOTCT", 2}};
  ArduPilotCompass c = ardupilot_compass(p, 0);
  // (100, -200, 300) + ofs = (110, -180, 270); × 1.1 = (121, -198, 297);
  // matrix: x = 1.1·121 + 0.05·(−198) − 0.02·297 = 117.26, y = 0.05·121 + 0.9·(−198) + 0.01·297 = −169.18,
  // z = −0.02·121 + 0.01·(−198) + 297 = 292.6; motor 10 A × (2, −1, 0.5) = (20, −10, 5), added after.
  const Eigen::Vector3d motor = ardupilot_motor_offset(c, 10, 0);
  EXPECT_NEAR((motor - Eigen::Vector3d(20, -10, 5)).norm(), 0, 1e-12);
  const Eigen::Vector3d field = ardupilot_correct_field(c, {100, -200, 300}, motor);
  EXPECT_NEAR((field - Eigen::Vector3d(137.26, -179.18, 297.6)).norm(), 0, 1e-9) << field.transpose();

  c.motor_type = MotorCompensation::Throttle;  // the same parameters per unit throttle
  EXPECT_NEAR((ardupilot_motor_offset(c, 10, 0.5) - Eigen::Vector3d(1, -0.5, 0.25)).norm(), 0, 1e-12);
  c.motor_type = MotorCompensation::Disabled;
  EXPECT_EQ(ardupilot_motor_offset(c, 10, 0.5), Eigen::Vector3d::Zero());
  // SCALE outside have_scale_factor's 1/1.5..1.5 and DIA all zero: offsets alone.
  const ArduPilotCompass plain = ardupilot_compass(
      {{"COMPASS_OFS_X", 10}, {"COMPASS_OFS_Y", 20}, {"COMPASS_OFS_Z", -30}, {"COMPASS_SCALE", 1.6},
       {"COMPASS_DIA_X", 0}, {"COMPASS_DIA_Y", 0}, {"COMPASS_DIA_Z", 0}}, 0);
  EXPECT_EQ(ardupilot_correct_field(plain, {100, -200, 300}, Eigen::Vector3d::Zero()), Eigen::Vector3d(110, -180, 270));
}

TEST(Writers, CompassParametersBothWaysAndParamFiles) {
  ArduPilotCompass cal;
  cal.offsets = {12.5, -34, 56};
  cal.iron << 1.02, 0.01, 0, 0.01, 0.98, -0.03, 0, -0.03, 1.01;
  cal.motor = {1.5, -2, 0.5};
  cal.motor_type = MotorCompensation::Current;
  std::string text = "# a comment\n";
  for (const auto& [k, v] : ardupilot_compass_params(cal, 1)) text += k + "," + std::to_string(v) + "\n";
  text += "COMPASS_USE2\t1\n";  // MAVProxy's "NAME VALUE"
  const ParamMap p = parse_ardupilot_param_file(text, "prior.param");
  EXPECT_EQ(p.at("COMPASS_OFS2_X"), 12.5);
  EXPECT_EQ(p.at("COMPASS_ODI2_Z"), -0.03);
  EXPECT_EQ(p.at("COMPASS_USE2"), 1);
  const ArduPilotCompass back = ardupilot_compass(p, 1);
  EXPECT_NEAR((back.iron - cal.iron).norm(), 0, 1e-6);
  EXPECT_NEAR((back.motor - cal.motor).norm(), 0, 1e-6);
  EXPECT_EQ(back.motor_type, MotorCompensation::Current);
  EXPECT_EQ(ardupilot_compass(p, 0).iron, Eigen::Matrix3d::Identity());  // compass 1 only: 0 has the defaults
  try {
    parse_ardupilot_param_file("COMPASS_OFS_X,12\nCOMPASS_OFS_Y twelve\n", "bad.param");
    ADD_FAILURE() << "no InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()).rfind("bad.param:2: ", 0), 0u) << e.what();
  }
}

TEST(Writers, UlogRoundTripThroughTheReader) {
  const SimConfig cfg = short_procedure();
  const Log log = frd_log(cfg);
  UlogWriteOptions opt;
  opt.extra_magnetometers = {{0x000D2209, second_magnetometer(log)}};
  const std::string bytes = format_ulog(log, opt);

  const Log back = parse_ulog(bytes, "rt.ulg", LogOptions{});
  ASSERT_EQ(back.mag.size(), log.mag.size());
  EXPECT_EQ(back.field_units, "gauss");
  const auto [gyro, accel] = compare_imu(log, back);
  const RoundTripError mag = compare(log.mag, back.mag, [](const MagSample& s) { return s.mag; });
  LogOptions second;
  second.mag_instance = 1;
  const Log back1 = parse_ulog(bytes, "rt.ulg", second);
  const RoundTripError mag1 = compare(opt.extra_magnetometers[0].samples, back1.mag, [](const MagSample& s) { return s.mag; });
  ASSERT_EQ(back1.mag.size(), opt.extra_magnetometers[0].samples.size());
  std::printf("ULog round trip: gyro %.2e, accel %.2e, mag %.2e, mag instance 1 %.2e (relative, float32); times %.2e s\n",
              gyro.value, accel.value, mag.value, mag1.value, std::max({gyro.time, mag.time, mag1.time}));
  for (const RoundTripError& e : {gyro, accel, mag, mag1}) {
    EXPECT_LT(e.value, 1e-7);  // float32: half an ulp is 6e-8 of the value
    EXPECT_LE(e.time, 0.5e-6);
  }
  EXPECT_LT(back.imu.front().accel.z(), -9.5);  // FRD at rest: specific force, z ≈ −g
  // battery_status and sensor_gps, as the reader takes them into the Log.
  ASSERT_EQ(back.current.size(), log.current.size());
  for (size_t i = 0; i < log.current.size(); ++i) {
    ASSERT_FLOAT_EQ(back.current[i].amps, log.current[i].amps);
    ASSERT_LE(std::abs(back.current[i].t - log.current[i].t), 0.5e-6);
  }
  ASSERT_EQ(back.position.size(), log.position.size());
  for (size_t i = 0; i < log.position.size(); ++i) {
    ASSERT_NEAR(back.position[i].lat_rad, log.position[i].lat_rad, 1e-15);
    ASSERT_NEAR(back.position[i].lon_rad, log.position[i].lon_rad, 1e-15);
    ASSERT_EQ(back.position[i].alt_m, log.position[i].alt_m);
    ASSERT_NEAR(back.position[i].unix_s, log.position[i].unix_s, 1e-6);  // time_utc_usec
  }

  // The message level: what the readers do not turn into a Log yet.
  const ulog::File f = ulog::read(bytes, "rt.ulg");
  EXPECT_EQ(f.info.at("sys_name"), "PX4");
  EXPECT_EQ(f.parameters.at("CAL_MAG1_ID"), 0x000D2209);
  std::map<std::string, const ulog::Subscription*> subs;
  for (const auto& s : f.subscriptions) subs[s.name + "/" + std::to_string(s.multi_id)] = &s;
  ASSERT_TRUE(subs.count("battery_status/0") && subs.count("sensor_gps/0") && subs.count("sensor_mag/1"));
  EXPECT_EQ(subs["sensor_gps/0"]->size, 144u);      // with its trailing uint8_t[2] _padding0
  EXPECT_EQ(subs["sensor_gps/0"]->min_size, 142u);  // as logged, without it
  EXPECT_EQ(subs["battery_status/0"]->size, 168u);
  const ulog::Subscription& bat = *subs["battery_status/0"];
  ASSERT_EQ(bat.data.size(), log.current.size());
  for (size_t i = 0; i < bat.data.size(); ++i)
    ASSERT_FLOAT_EQ(ulog::value_at(bat.data[i].payload(), bat.fields.at("current_a"), 0), log.current[i].amps);
  const ulog::Subscription& gps = *subs["sensor_gps/0"];
  ASSERT_EQ(gps.data.size(), log.position.size());
  EXPECT_EQ(ulog::value_at(gps.data[0].payload(), gps.fields.at("latitude_deg"), 0), cfg.site.lat_deg);
  EXPECT_EQ(ulog::value_at(gps.data[0].payload(), gps.fields.at("altitude_ellipsoid_m"), 0), cfg.site.alt_m);
}

TEST(Writers, DataflashRoundTripThroughTheReader) {
  const SimConfig cfg = short_procedure();
  const Log log = frd_log(cfg);
  DataflashWriteOptions opt;
  std::vector<ImuSample> imu1;
  for (size_t i = 0; i < log.imu.size(); i += 2) imu1.push_back(log.imu[i]);
  opt.extra_imus = {imu1};
  opt.extra_mags = {second_magnetometer(log)};
  const std::string bytes = format_dataflash(log, opt);

  const Log back = parse_dataflash(bytes, "rt.bin", LogOptions{});
  ASSERT_EQ(back.mag.size(), log.mag.size());
  EXPECT_EQ(back.field_units, "mGauss");
  const auto [gyro, accel] = compare_imu(log, back);
  double mag_err = 0, mag_exact = 0, time_err = std::max(gyro.time, accel.time);
  for (size_t i = 0; i < log.mag.size(); ++i) {
    const Eigen::Vector3d mg = 1000 * log.mag[i].mag;
    mag_err = std::max(mag_err, (back.mag[i].mag - mg).cwiseAbs().maxCoeff());
    mag_exact = std::max(mag_exact, (back.mag[i].mag - mg.unaryExpr([](double v) { return std::trunc(v); })).cwiseAbs().maxCoeff());
    time_err = std::max(time_err, std::abs(back.mag[i].t - log.mag[i].t));
  }
  LogOptions second;
  second.mag_instance = 1;
  const Log back1 = parse_dataflash(bytes, "rt.bin", second);
  ASSERT_EQ(back1.mag.size(), opt.extra_mags[0].size());
  double mag1_err = 0;
  for (size_t i = 0; i < back1.mag.size(); ++i)
    mag1_err = std::max(mag1_err, (back1.mag[i].mag - 1000 * opt.extra_mags[0][i].mag).cwiseAbs().maxCoeff());
  std::printf("DataFlash round trip: gyro %.2e, accel %.2e (relative, float32); MAG %.3f mG, instance 1 %.3f mG "
              "(int16 cut toward zero: %.0f mG from the cut value); times %.2e s\n",
              gyro.value, accel.value, mag_err, mag1_err, mag_exact, time_err);
  EXPECT_LT(gyro.value, 1e-7);
  EXPECT_LT(accel.value, 1e-7);
  EXPECT_LT(mag_err, 1.0);  // the int16 milligauss quantum
  EXPECT_LT(mag1_err, 1.0);
  EXPECT_EQ(mag_exact, 0);  // exactly the firmware's (int16_t) cast
  EXPECT_LE(time_err, 0.5e-6);
  // BAT and GPS, as the reader takes them into the Log.
  ASSERT_EQ(back.current.size(), log.current.size());
  for (size_t i = 0; i < log.current.size(); ++i) ASSERT_FLOAT_EQ(back.current[i].amps, log.current[i].amps);
  ASSERT_EQ(back.position.size(), log.position.size());
  for (size_t i = 0; i < log.position.size(); ++i) {
    ASSERT_NEAR(back.position[i].lat_rad, log.position[i].lat_rad, 0.6e-7 * M_PI / 180);  // 'L': 1e-7°
    ASSERT_NEAR(back.position[i].lon_rad, log.position[i].lon_rad, 0.6e-7 * M_PI / 180);
    ASSERT_NEAR(back.position[i].alt_m, log.position[i].alt_m, 0.006);                    // 'e': cm
    ASSERT_NEAR(back.position[i].unix_s, log.position[i].unix_s, 0.6e-3);                 // GWk, GMS in ms
  }

  const dataflash::File f = dataflash::read(bytes, "rt.bin");
  const dataflash::Format& imu_fmt = df_format(f, "IMU");
  std::map<int, size_t> per_instance;
  for (const auto& m : f.messages.at(imu_fmt.type)) ++per_instance[int(dataflash::value(m, *dataflash::column(imu_fmt, "I")))];
  EXPECT_EQ(per_instance[0], log.imu.size());
  EXPECT_EQ(per_instance[1], imu1.size());
  const dataflash::Format& bat = df_format(f, "BAT");
  const auto& bats = f.messages.at(bat.type);
  ASSERT_EQ(bats.size(), log.current.size());
  for (size_t i = 0; i < bats.size(); ++i)
    ASSERT_FLOAT_EQ(dataflash::value(bats[i], *dataflash::column(bat, "Curr")), log.current[i].amps);
  const dataflash::Format& gps = df_format(f, "GPS");
  const auto& fixes = f.messages.at(gps.type);
  ASSERT_EQ(fixes.size(), log.position.size());
  EXPECT_NEAR(dataflash::value(fixes[0], *dataflash::column(gps, "Lat")), cfg.site.lat_deg, 0.6e-7);  // 'L': 1e-7 deg
  EXPECT_NEAR(dataflash::value(fixes[0], *dataflash::column(gps, "Alt")), cfg.site.alt_m, 0.006);    // 'e': cm
  const dataflash::Format& fmtu = df_format(f, "FMTU");
  bool mag_units = false;
  for (const auto& m : f.messages.at(fmtu.type))
    mag_units |= dataflash::value(m, *dataflash::column(fmtu, "FmtType")) == df_format(f, "MAG").type &&
                 dataflash::text(m, *dataflash::column(fmtu, "UnitIds")) == "s#GGGGGGGGG-s" &&
                 dataflash::text(m, *dataflash::column(fmtu, "MultIds")) == "F-CCCCCCCCC-F";
  EXPECT_TRUE(mag_units);  // Gauss × 1e-3: milligauss
  EXPECT_EQ(f.parameters.at("COMPASS_DIA_X"), 1);
  EXPECT_EQ(f.parameters.at("COMPASS_USE2"), 1);
}

TEST(Writers, DataflashPriorCalibrationAppliedAsTheFirmwareDoes) {
  SimConfig cfg = short_procedure(5);
  cfg.current_coupling = {0.001, -0.0005, 0.002};
  SimTruth truth;
  const Log sim = simulate(cfg, &truth);
  ArduPilotCompass prior;
  prior.offsets = {12.5, -34, 56};
  prior.motor = {1.5, -2, 0.5};
  prior.motor_type = MotorCompensation::Current;
  DataflashWriteOptions opt;
  opt.compass_cals = {prior};
  const SimulatedFile file = write_simulated(sim, truth, SimFormat::Dataflash, opt);
  EXPECT_EQ(file.truth.log_units_per_gauss, 1000);
  const Log frd = rotate_body_axes(sim, sim_to_frd());

  // MAG logs (int16_t) of correct_field's output and of the offsets it used (LogFile.cpp).
  const dataflash::File f = dataflash::read(file.bytes, "prior.bin");
  const dataflash::Format& mag = df_format(f, "MAG");
  const auto& msgs = f.messages.at(mag.type);
  ASSERT_EQ(msgs.size(), frd.mag.size());
  EXPECT_EQ(f.parameters.at("COMPASS_OFS_X"), 12.5);
  EXPECT_EQ(f.parameters.at("COMPASS_MOTCT"), 2);
  for (size_t i = 0; i < msgs.size(); i += 97) {
    const Eigen::Vector3d motor = ardupilot_motor_offset(prior, latest_current(frd.current, frd.mag[i].t), 0);
    const Eigen::Vector3d field = ardupilot_correct_field(prior, 1000 * frd.mag[i].mag, motor);
    for (int a = 0; a < 3; ++a) {
      const std::string axis(1, "XYZ"[a]);
      ASSERT_EQ(dataflash::value(msgs[i], *dataflash::column(mag, "Mag" + axis)), std::trunc(field(a))) << i;
      ASSERT_EQ(dataflash::value(msgs[i], *dataflash::column(mag, "Ofs" + axis)), std::trunc(prior.offsets(a)));
      ASSERT_EQ(dataflash::value(msgs[i], *dataflash::column(mag, "MO" + axis)), std::trunc(motor(a))) << i;
    }
  }
  // The reader takes offsets and motor offsets off again: the raw field within the two cuts.
  const Log back = parse_dataflash(file.bytes, "prior.bin", LogOptions{});
  double err = 0;
  for (size_t i = 0; i < back.mag.size(); ++i) err = std::max(err, (back.mag[i].mag - 1000 * frd.mag[i].mag).cwiseAbs().maxCoeff());
  std::printf("prior offsets + current motor compensation, un-applied by the reader: raw within %.3f mG\n", err);
  EXPECT_LT(err, 2.0);
}

TEST(Writers, FlightProfileTurnsBanksAndDrawsCurrent) {
  SimConfig cfg;
  cfg.profile = SimProfile::Flight;
  cfg.heading0_deg = 37;
  const Log log = simulate(cfg, nullptr);
  double turned = 0, max_bank = 0, prev = NAN;
  for (const TruthSample& s : log.truth) {
    const double h = heading_of<double>(s.q_b2t);
    if (!std::isnan(prev)) turned += std::abs(wrap_pi(h - prev));
    prev = h;
    const Eigen::Vector3d right = s.q_b2t * Eigen::Vector3d::UnitX();  // body x: the right wing
    max_bank = std::max(max_bank, std::asin(std::abs(right.z())) * 180 / M_PI);
  }
  const auto [lo, hi] = std::minmax_element(log.current.begin(), log.current.end(),
                                            [](const CurrentSample& a, const CurrentSample& b) { return a.amps < b.amps; });
  std::printf("flight: %.0f s, %.0f° of heading turned, largest bank %.1f°, current %.1f–%.1f A\n", log.imu.back().t,
              turned * 180 / M_PI, max_bank, lo->amps, hi->amps);
  EXPECT_GT(turned * 180 / M_PI, 3 * 360);
  EXPECT_GT(max_bank, 20);
  EXPECT_LT(max_bank, 27);  // 25° of bank, plus the pitch against the drag in the turn
  EXPECT_LT(lo->amps, 1);   // motors stopped on the ground
  EXPECT_GT(hi->amps, 20);
  EXPECT_LT(hi->amps, 32);
  ASSERT_FALSE(log.position.empty());
  EXPECT_EQ(log.position.front().lat_rad, log.position.back().lat_rad);  // a fixed place
  const Log procedure = simulate(SimConfig{}, nullptr);  // by hand: no battery, no GNSS by default
  EXPECT_TRUE(procedure.current.empty() && procedure.position.empty());
  EXPECT_NEAR(log.imu.front().accel.z(), 9.80665, 0.1);  // at rest on the ground (simulator axes: z up)
}

TEST(Writers, CurrentCouplingAddsCTimesTheCurrent) {
  SimConfig cfg = short_procedure(6);
  cfg.profile = SimProfile::Flight;
  cfg.battery.noise_a = 0;  // the logged current is then the one the field follows
  const Log plain = simulate(cfg, nullptr);
  cfg.current_coupling = {0.002, -0.001, 0.003};
  const Log coupled = simulate(cfg, nullptr);
  ASSERT_EQ(plain.mag.size(), coupled.mag.size());
  double worst = 0;
  for (const CurrentSample& c : coupled.current) {
    const size_t i = static_cast<size_t>(std::llround(c.t * cfg.rate_hz));
    if (i >= coupled.mag.size()) continue;
    worst = std::max(worst, (coupled.mag[i].mag - plain.mag[i].mag - cfg.current_coupling * c.amps).norm());
  }
  EXPECT_LT(worst, 1e-12);
  EXPECT_EQ(plain.imu.back().gyro, coupled.imu.back().gyro);  // the coupling touches the magnetometer only
}

TEST(Writers, CalibrationOfTheFrdAxesMapsBackToTheTruth) {
  SimTruth truth;
  simulate(short_procedure(), &truth);
  const Eigen::Matrix3d R = sim_to_frd();
  EXPECT_NEAR(R.determinant(), 1, 1e-15);
  truth.log_axes = R;
  truth.log_units_per_gauss = 1000;
  // The perfect calibration of the FRD milligauss log: [u·R·S₀ | R·S₁·Rᵀ].
  Eigen::Matrix<double, 3, 4> S_log;
  S_log.col(0) = 1000 * R * truth.S.col(0);
  S_log.rightCols<3>() = R * truth.S.rightCols<3>() * R.transpose();
  EXPECT_LT(heading_test(S_log, truth).worst_max_abs_deg(), 1e-9);
  const SimTruth again = truth_from_json(truth_to_json(truth), "truth.json");
  EXPECT_EQ(again.log_axes, R);
  EXPECT_EQ(again.log_units_per_gauss, 1000);
}

TEST(Writers, WrittenFilesCalibrateLikeTheCsv) {
  double worst_gap_bin = 0, worst_gap_ulg = 0, worst_gap_cut = 0;
  for (std::uint64_t seed : {1, 2, 3}) {
    SimConfig cfg;
    cfg.seed = seed;
    cfg.heading0_deg = 37.0 * seed;
    SimTruth truth;
    const Log sim = simulate(cfg, &truth);
    const double csv = worst_heading_error(parse_log(format_log_csv(sim), "sim.csv", LogOptions{}), truth);
    const SimulatedFile ulg = write_simulated(sim, truth, SimFormat::Ulog);
    const double u = worst_heading_error(parse_ulog(ulg.bytes, "sim.ulg", LogOptions{}), ulg.truth);
    const SimulatedFile bin = write_simulated(sim, truth, SimFormat::Dataflash);  // no prior calibration
    const double b = worst_heading_error(parse_dataflash(bin.bytes, "sim.bin", LogOptions{}), bin.truth);
    // The CSV of the same field as the firmware logs it: FRD milligauss cut to int16 toward zero.
    Log cut = rotate_body_axes(sim, sim_to_frd());
    for (MagSample& m : cut.mag) m.mag = (1000 * m.mag).unaryExpr([](double v) { return std::trunc(v); });
    const double c = worst_heading_error(parse_log(format_log_csv(cut), "cut.csv", LogOptions{}), bin.truth);
    std::printf("seed %d: heading-test worst error csv %.3f°, ulg %.3f°, bin %.3f° (csv of the int16 mG field %.3f°)\n",
                int(seed), csv, u, b, c);
    worst_gap_ulg = std::max(worst_gap_ulg, std::abs(u - csv));
    worst_gap_bin = std::max(worst_gap_bin, b - csv);
    worst_gap_cut = std::max(worst_gap_cut, std::abs(b - c));
    EXPECT_LT(b, 0.3);
  }
  EXPECT_LT(worst_gap_ulg, 0.01);  // float32 against the CSV's shortest round-trip doubles
  EXPECT_LT(worst_gap_bin, 0.15);  // the firmware's int16 milligauss cut toward zero (0.5 mG on average)
  EXPECT_LT(worst_gap_cut, 0.01);  // and nothing else: the same field in a CSV calibrates alike
}

class WritersCli : public test::CliTest {};

TEST_F(WritersCli, SimulateBinCalibrateEvaluate) {
  ASSERT_EQ(run("simulate --seed 2 --format bin -o " + p("s.bin") + " --truth " + p("t.json")).status, 0);
  const test::CmdResult cal = run("calibrate " + p("s.bin") + " -o " + p("cal.json"));
  ASSERT_EQ(cal.status, 0) << cal.err;
  const test::CmdResult ev = run("evaluate " + p("cal.json") + " --truth " + p("t.json") + " --json");
  ASSERT_EQ(ev.status, 0) << ev.err;
  const nlohmann::json j = nlohmann::json::parse(ev.out);
  const double worst = j.at("worst_max_deg").get<double>();
  std::printf("ironcal simulate --seed 2 --format bin | calibrate | evaluate --truth: worst %.3f°\n", worst);
  EXPECT_LT(worst, 0.3);
}

TEST_F(WritersCli, SimulateFlagsAndPriorCalibration) {
  std::ofstream(p("prior.param")) << "COMPASS_OFS_X,20\nCOMPASS_OFS_Y,-15\nCOMPASS_OFS_Z,30\nCOMPASS_DIA_X,1.05\n";
  ASSERT_EQ(run("simulate --profile flight --current-coupling 0.002,0,-0.001 --format bin --prior-cal " + p("prior.param") +
                " -o " + p("f.bin") + " --truth " + p("f.json")).status, 0);
  const dataflash::File f = dataflash::read(read_file(p("f.bin")), "f.bin");
  EXPECT_EQ(f.parameters.at("COMPASS_OFS_X"), 20);
  EXPECT_FLOAT_EQ(f.parameters.at("COMPASS_DIA_X"), 1.05f);
  const nlohmann::json truth = nlohmann::json::parse(read_file(p("f.json")));
  EXPECT_EQ(truth.at("profile"), "flight");
  EXPECT_EQ(truth.at("current_coupling_per_a").at(0), 0.002);
  EXPECT_EQ(truth.at("log_frame").at("units_per_gauss"), 1000);
  ASSERT_EQ(run("simulate --format ulg -o " + p("s.ulg")).status, 0);
  EXPECT_TRUE(is_ulog(read_file(p("s.ulg"))));
  const test::CmdResult bad = run("simulate --prior-cal " + p("prior.param") + " -o " + p("s.csv"));
  EXPECT_EQ(bad.status, 2);
  EXPECT_NE(bad.err.find("--prior-cal: only for --format bin"), std::string::npos) << bad.err;
  EXPECT_FALSE(std::filesystem::exists(p("s.csv")));
}

// A long ULog reads its IMU and magnetometer side by side (ulog.cpp): the samples, the order of
// the notes, and which stream's error is reported are those of reading them in turn.
TEST(Writers, LongUlogReadsImuAndMagnetometerAsInTurn) {
  SimConfig cfg = short_procedure(6);
  cfg.rate_hz = 1500;  // 30 000 IMU samples: above kSideBySideSamples
  Log log = frd_log(cfg);
  ASSERT_GE(log.imu.size(), kSideBySideSamples);
  const Log back = parse_ulog(format_ulog(log, {}), "long.ulg", LogOptions{});
  ASSERT_EQ(back.mag.size(), log.mag.size());
  const auto [gyro, accel] = compare_imu(log, back);
  EXPECT_LT(gyro.value, 1e-7);
  EXPECT_LT(compare(log.mag, back.mag, [](const MagSample& s) { return s.mag; }).value, 1e-7);
  const auto note_at = [&](const std::string& part) {
    for (size_t i = 0; i < back.notes.size(); ++i)
      if (back.notes[i].find(part) != std::string::npos) return static_cast<long>(i);
    return -1L;
  };
  ASSERT_GE(note_at("IMU: sensor_combined"), 0);
  EXPECT_LT(note_at("IMU: sensor_combined"), note_at("magnetometer: sensor_mag"));

  const auto error_of = [](const Log& l) {
    try {
      parse_ulog(format_ulog(l, {}), "long.ulg", LogOptions{});
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  Log mag_back = log;
  std::swap(mag_back.mag[20000].t, mag_back.mag[20001].t);
  EXPECT_NE(error_of(mag_back).find("sensor_mag time goes backwards"), std::string::npos) << error_of(mag_back);
  Log both = mag_back;
  std::swap(both.imu[25000].t, both.imu[25001].t);  // later in the file than the magnetometer's
  EXPECT_NE(error_of(both).find("sensor_combined timestamp goes backwards"), std::string::npos) << error_of(both);
}
