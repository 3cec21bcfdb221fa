// --attitude auto (pipeline/attitude_choice.hpp): the gyro where it agrees with the flight
// controller's attitude, that attitude where the IMU is missing or logged as slow snapshots.
#include "io/dataflash.hpp"
#include "io/log_csv.hpp"
#include "io/ulog.hpp"
#include "ironcal/conventions.hpp"
#include "pipeline/attitude_choice.hpp"
#include "pipeline/calibrate.hpp"
#include "pipeline/log_info.hpp"
#include "sim/evaluate.hpp"
#include "sim/simulate.hpp"
#include "sim/vehicle_log.hpp"
#include "util/errors.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

using namespace ironcal;
using namespace ironcal::app;

namespace {

SimConfig flight_config() {
  SimConfig cfg;
  cfg.profile = SimProfile::Flight;
  cfg.seed = 3;
  return cfg;
}

/// The truth at 25 Hz turned by a heading offset, as a flight controller logs its estimate (its
/// north need not be magnetic north).
void add_fc_attitude(Log& log) {
  const Eigen::Quaterniond offset = heading_quat(deg2rad(7.0));
  for (size_t i = 0; i < log.truth.size(); i += 4) {
    TruthSample a = log.truth[i];
    a.q_b2t = offset * a.q_b2t;
    log.fc_attitude.push_back(a);
  }
}

/// The flight with a vibration of the gyro (SimConfig::gyro_vibration): a 100 Hz log integrates it
/// to nothing, snapshots at 25 Hz alias it to 0.5 Hz, an attitude swing of several degrees.
SimConfig vibrating_flight(double amplitude) {
  SimConfig cfg = flight_config();
  cfg.gyro_vibration = amplitude;
  return cfg;
}

/// Every `keep`-th IMU sample: the snapshots an ArduPilot log of that era holds.
void decimate_imu(Log& log, size_t keep) {
  std::vector<ImuSample> kept;
  for (size_t i = 0; i < log.imu.size(); i += keep) kept.push_back(log.imu[i]);
  log.imu = std::move(kept);
}

/// The largest RMS heading error of the heading test's tilts (evaluate --truth's figure).
double worst_rms_deg(const HeadingTest& h) {
  double worst = 0;
  for (const TiltResult& t : h.tilts) worst = std::max(worst, t.rms_deg);
  return worst;
}

bool any_of(const std::vector<std::string>& v, const std::string& text) {
  for (const std::string& s : v)
    if (s.find(text) != std::string::npos) return true;
  return false;
}

}  // namespace

// With a good IMU the gyro agrees with the log's attitude: auto takes the gyro, and the result is
// today's default's (the strapdown's) to the bit.
TEST(AttitudeChoice, NormalFlightKeepsTheGyro) {
  SimTruth truth;
  Log log = simulate(flight_config(), &truth);
  add_fc_attitude(log);
  const AttitudeChoice c = choose_attitude(log);
  EXPECT_FALSE(c.use_log);
  EXPECT_GE(c.record.windows, 3);
  EXPECT_LT(c.record.rotation_rms_deg, 2.0);
  std::printf("normal flight: %d windows, rotation %.3f° RMS, tilt %.3f° RMS, IMU %.0f Hz\n", c.record.windows,
              c.record.rotation_rms_deg, c.record.tilt_rms_deg, c.record.imu_rate_hz);
  CalibrateOptions gyro;
  gyro.attitude_source = AttitudeSource::Strapdown;
  const CalibrationResult a = calibrate(log, CalibrateOptions{}), g = calibrate(log, gyro);
  EXPECT_EQ(a.attitude_source.chosen, "gyro");
  EXPECT_EQ(g.attitude_source.chosen, "gyro");
  EXPECT_EQ(a.S, g.S);
  EXPECT_TRUE(a.gyro_bias.has_value());
  EXPECT_TRUE(any_of(a.notes, "attitude source: the gyro"));
}

// IMU snapshots at 25 Hz on a vehicle that turns: the gyro's integral disagrees, auto takes the
// log's attitude, warns with the reason and the heading caveat, and calibrates.
TEST(AttitudeChoice, SnapshotImuTakesTheLogsAttitude) {
  SimTruth truth;
  Log log = simulate(vibrating_flight(0.3), &truth);
  add_fc_attitude(log);
  decimate_imu(log, 4);
  const AttitudeChoice c = choose_attitude(log);
  std::printf("25 Hz snapshots: %d windows, rotation %.3f° RMS, tilt %.3f° RMS, IMU %.0f Hz\n", c.record.windows,
              c.record.rotation_rms_deg, c.record.tilt_rms_deg, c.record.imu_rate_hz);
  ASSERT_TRUE(c.use_log);
  EXPECT_GT(c.record.rotation_rms_deg, 2.0);
  const CalibrationResult r = calibrate(log, CalibrateOptions{});
  EXPECT_EQ(r.attitude_source.chosen, "log");
  EXPECT_FALSE(r.gyro_bias.has_value());
  EXPECT_TRUE(any_of(r.warnings, "cannot be integrated"));
  EXPECT_TRUE(any_of(r.warnings, "its heading came from this magnetometer"));
  const double rms = worst_rms_deg(heading_test(r.S, truth));
  std::printf("25 Hz snapshots, auto: heading test RMS %.3f°\n", rms);
  EXPECT_LT(rms, 1.0);
}

// An IMU logged with a 1 s gap every 3 s: the gyro's integral cannot cross them, the log's
// attitude is taken and the calibration is as good as with it forced.
TEST(AttitudeChoice, GappyImuTakesTheLogsAttitude) {
  SimTruth truth;
  Log log = simulate(flight_config(), &truth);
  add_fc_attitude(log);
  std::vector<ImuSample> kept;
  for (const ImuSample& s : log.imu)
    if (std::fmod(s.t, 3.0) < 2.0) kept.push_back(s);
  log.imu = std::move(kept);
  const AttitudeChoice c = choose_attitude(log);
  std::printf("1 s gaps every 3 s: %d windows, rotation %.3f° RMS, tilt %.3f° RMS\n", c.record.windows,
              c.record.rotation_rms_deg, c.record.tilt_rms_deg);
  EXPECT_TRUE(c.use_log);
  CalibrateOptions forced;
  forced.attitude_source = AttitudeSource::FlightController;
  EXPECT_EQ(calibrate(log, CalibrateOptions{}).S, calibrate(log, forced).S);
}

// No IMU at all: the log's attitude, the reason named.
TEST(AttitudeChoice, NoImuTakesTheLogsAttitude) {
  SimTruth truth;
  Log log = simulate(flight_config(), &truth);
  add_fc_attitude(log);
  log.imu.clear();
  const CalibrationResult r = calibrate(log, CalibrateOptions{});
  EXPECT_EQ(r.attitude_source.chosen, "log");
  EXPECT_NE(r.attitude_source.reason.find("no IMU"), std::string::npos);
  const double rms = worst_rms_deg(heading_test(r.S, truth));
  std::printf("no IMU, auto: heading test RMS %.3f°\n", rms);
  EXPECT_LT(rms, 1.0);
}

// A log CSV without the flight controller's attitude: the gyro, as before auto existed.
TEST(AttitudeChoice, CsvWithoutFcAttitudeIsUnchanged) {
  SimTruth truth;
  const Log sim = simulate(flight_config(), &truth);
  const Log log = parse_log(format_log_csv(sim), "f.csv", {});
  ASSERT_TRUE(log.fc_attitude.empty());
  CalibrateOptions gyro;
  gyro.attitude_source = AttitudeSource::Strapdown;
  const CalibrationResult a = calibrate(log, CalibrateOptions{}), g = calibrate(log, gyro);
  EXPECT_EQ(a.attitude_source.chosen, "gyro");
  EXPECT_NE(a.attitude_source.reason.find("no flight-controller attitude"), std::string::npos);
  EXPECT_EQ(a.S, g.S);
}

// The flight as an ArduPilot log with XKQ and as a ULog with vehicle_attitude: with IMU snapshots at 25 Hz, and with no IMU messages
// at all (an ArduPlane log of MAG and the attitude): read, and calibrated on the log's attitude.
TEST(AttitudeChoice, DataflashWithoutUsableImu) {
  for (const size_t keep : {size_t(4), size_t(0)}) {
    SimTruth truth;
    Log log = simulate(vibrating_flight(0.3), &truth);
    add_fc_attitude(log);
    if (keep) decimate_imu(log, keep);
    else log.imu.clear();
    for (const SimFormat format : {SimFormat::Dataflash, SimFormat::Ulog}) {
      const bool df = format == SimFormat::Dataflash;
      const SimulatedFile file = write_simulated(log, truth, format);
      const Log back = df ? parse_dataflash(file.bytes, "f.bin", {}) : parse_ulog(file.bytes, "f.ulg", {});
      ASSERT_EQ(back.fc_attitude.size(), log.fc_attitude.size());
      EXPECT_EQ(back.imu.empty(), keep == 0);
      if (!keep) EXPECT_TRUE(any_of(back.notes, df ? "no IMU messages" : "no sensor_combined data"));
      const CalibrationResult r = calibrate(back, CalibrateOptions{});
      EXPECT_EQ(r.attitude_source.chosen, "log");
      const LogInfo info = describe_log(back, AttitudeOptions{});  // `info` says what calibrate takes
      EXPECT_EQ(info.attitude_source, "log");
      EXPECT_EQ(info.refusal, "");
      const double rms = worst_rms_deg(heading_test(r.S, file.truth));
      std::printf("%s, IMU %s, auto: heading test RMS %.3f°\n", df ? "DataFlash" : "ULog", keep ? "at 25 Hz" : "removed", rms);
      EXPECT_LT(rms, 1.0);
    }
  }
  // Neither an IMU nor an attitude: a diagnosis of a valid log (exit 3), naming both.
  SimTruth truth;
  Log log = simulate(flight_config(), &truth);
  log.imu.clear();
  const SimulatedFile file = write_simulated(log, truth, SimFormat::Dataflash);
  try {
    parse_dataflash(file.bytes, "f.bin", {});
    ADD_FAILURE() << "a log with neither IMU nor attitude was read";
  } catch (const DegenerateData& e) {
    EXPECT_NE(std::string(e.what()).find("nor an attitude estimate"), std::string::npos);
  }
  try {
    parse_ulog(write_simulated(log, truth, SimFormat::Ulog).bytes, "f.ulg", {});
    ADD_FAILURE() << "a ULog with neither IMU nor attitude was read";
  } catch (const DegenerateData& e) {
    EXPECT_NE(std::string(e.what()).find("nor vehicle_attitude"), std::string::npos);
  }
}


