// Tests that are meaningful only on logs of ../shared/data that the project may not ship (their
// licences, ../shared/data/README.md): the HMC5883L logs (EUPL-1.2, "do not copy into the project")
// and the ArduCopter DataFlash logs (no licence). Own binary, ctest label `shared`, registered only
// where ../shared/data exists at configure time; `make check-shared` runs it, `make test` does not
// (tests/data/README.md). A missing file here is a failure, not a skip.
#include "io/log_csv.hpp"
#include "util/errors.hpp"

#include "../cli_harness.hpp"
#include "../fc_attitude_check.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sys/wait.h>

using namespace ironcal::app;
using ::testing::HasSubstr;

namespace {

std::string shared_log(const std::string& rel) { return std::string(IRONCAL_SOURCE_DIR) + "/../shared/data/" + rel; }

#define SHARED_LOG(var, rel)             \
  const std::string var = shared_log(rel); \
  ASSERT_TRUE(std::filesystem::exists(var)) << "not found: " << var << " (make check-shared needs ../shared/data)"

// A warning or a note (what the reader read and how).
bool any_warning(const Log& log, const std::string& part) {
  const auto has = [&](const std::vector<std::string>& v) {
    return std::any_of(v.begin(), v.end(), [&](const std::string& w) { return w.find(part) != std::string::npos; });
  };
  return has(log.warnings) || has(log.notes);
}

}  // namespace

// ---- HMC5883L + MPU6050 (sunsided/sensor-fusion, EUPL-1.2) ----------------------------------

TEST(SharedHmc5883l, NeedsUnitsAndGravitySign) {
  SHARED_LOG(path, "messy/hmc5883l_roll_and_tilt.csv");
  LogOptions opt;
  EXPECT_THROW(read_log(path, opt), InputError);  // deg/s read as rad/s
  opt.gyro_units = GyroUnits::DegPerSec;
  opt.accel_units = AccelUnits::G;
  opt.accel_sign = AccelSign::Gravity;
  const Log log = read_log(path, opt);
  EXPECT_EQ(log.data_rows, 6481);
  EXPECT_EQ(log.imu.size(), 3645u);
  EXPECT_EQ(log.mag.size(), 2752u);
  EXPECT_EQ(log.held_mag_rows, 84);
  EXPECT_NEAR(log.imu[0].accel.z(), 1.031982 * 9.80665, 1e-9);  // +g up at rest
  EXPECT_NEAR(log.imu[0].gyro.x(), 4.549618 * M_PI / 180, 1e-12);
  EXPECT_EQ(log.mag[0].line, 3);  // mag rows sit between IMU rows
}

TEST(SharedHmc5883l, FullSphereGyroSaturates) {
  SHARED_LOG(path, "messy/hmc5883l_full_sphere.csv");
  LogOptions opt;
  opt.gyro_units = GyroUnits::DegPerSec;
  opt.accel_units = AccelUnits::G;
  opt.accel_sign = AccelSign::Gravity;
  // The MPU6050 gyro x pinned at 250.137 deg/s: a warning and one span to cut the attitude at.
  const Log log = read_log(path, opt);
  EXPECT_EQ(log.imu.size(), 10528u);
  EXPECT_EQ(log.mag.size(), 7951u);
  EXPECT_EQ(log.held_mag_rows, 239);
  ASSERT_EQ(log.warnings.size(), 1u);  // the held rows are a note
  EXPECT_THAT(log.warnings[0], HasSubstr("hmc5883l_full_sphere.csv:11540:gx: saturated: 9 consecutive"));
  ASSERT_EQ(log.gyro_saturated.size(), 1u);
  EXPECT_NEAR(log.gyro_saturated[0].from, 65.4, 0.2);
}

class SharedCompareCli : public ironcal::test::CliTest {};

TEST_F(SharedCompareCli, RealHmc5883lLogRanksTheFits) {
  SHARED_LOG(log, "messy/hmc5883l_full_sphere.csv");
  const std::string flags = " --gyro-units deg/s --accel-units g --accel-sign gravity --allow-saturation --json";
  const ironcal::test::CmdResult r = run("compare " + log + flags + " --gyro-axes -x,-y,z");
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  const double none = j["none"]["quality"]["field_spread_pct"], fit = j["ellipsoid"]["quality"]["field_spread_pct"];
  EXPECT_LT(fit, none / 5) << r.out;
  EXPECT_LT(j["ellipsoid"]["quality"]["heading_gyro_rms_deg"].get<double>(),
            j["none"]["quality"]["heading_gyro_rms_deg"].get<double>() / 1.5) << r.out;
  EXPECT_EQ(j["favoured"]["method"], "ellipsoid") << r.out;
}

// ---- ArduCopter 3.x DataFlash logs (erlerobot/logs, no licence) -------------------------------

TEST(SharedArduCopter, Log2015) {
  SHARED_LOG(path, "dataflash/arducopter_2015_7.bin");
  const Log log = read_log(path, LogOptions{});
  // 2121 IMU and 426 MAG messages over about 62 s (TimeMS).
  EXPECT_EQ(log.imu.size(), 2121u);
  EXPECT_EQ(log.mag.size(), 426u);
  const double imu_hz = (log.imu.size() - 1) / (log.imu.back().t - log.imu.front().t);
  const double mag_hz = (log.mag.size() - 1) / (log.mag.back().t - log.mag.front().t);
  EXPECT_GT(imu_hz, 25);
  EXPECT_LT(imu_hz, 60);
  EXPECT_GT(mag_hz, 5);
  EXPECT_LT(mag_hz, 12);
  std::vector<double> az;
  for (const auto& s : log.imu) az.push_back(s.accel.z());
  std::nth_element(az.begin(), az.begin() + az.size() / 2, az.end());
  EXPECT_LT(az[az.size() / 2], -9.0);  // on the ground: (0, 0, -g) in FRD
  EXPECT_GT(az[az.size() / 2], -10.5);
  EXPECT_NEAR(log.mag.front().mag.norm(), 790, 60);  // mG; the logged offsets are all 0
  EXPECT_TRUE(any_warning(log, "APM:Copter V3.3-dev"));
}

// ATT (Roll, Pitch, Yaw in centidegrees in this old layout) read as --attitude log's attitude,
// and the battery current (CURR.Curr, int16 centiamps) and the GNSS fixes.
TEST(SharedArduCopter, Log2015AttitudeCurrentAndFixes) {
  SHARED_LOG(path, "dataflash/arducopter_2015_7.bin");
  const Log log = read_log(path, LogOptions{});
  ASSERT_GT(log.fc_attitude.size(), 400u);
  const Eigen::Vector3d mean = ironcal::test::mean_specific_force_in_navigation(log);
  EXPECT_NEAR(mean.z(), 9.7, 0.2);
  EXPECT_LT(mean.head<2>().norm(), 0.1);
  EXPECT_EQ(log.current.size(), 426u);
  EXPECT_EQ(log.position.size(), 213u);
  EXPECT_LT(std::abs(log.position.front().lat_rad), 1.6);
  EXPECT_GT(log.position.front().unix_s, 1.4e9);  // 2014-15: GPS week and ms of week to UTC
  EXPECT_LT(log.position.front().unix_s, 1.46e9);
}

TEST(SharedArduCopter, Log2014HasNoCompassData) {
  SHARED_LOG(path, "dataflash/arducopter_2014_2.bin");
  try {
    read_log(path, LogOptions{});
    ADD_FAILURE() << "expected DegenerateData";
  } catch (const DegenerateData& e) {
    EXPECT_NE(std::string(e.what()).find("every one of the 704 MAG messages reads (0, 0, 0)"), std::string::npos) << e.what();
  }
}

// The CLI on both ArduCopter logs: a diagnosis (exit 3) and no output file, never a crash.
TEST(SharedArduCopter, CalibrateIsADiagnosis) {
  const std::pair<const char*, const char*> cases[] = {
      {"dataflash/arducopter_2015_7.bin", ": no rotation (0\xC2\xB0 of turn"},
      {"dataflash/arducopter_2014_2.bin", ": every one of the 704 MAG messages reads (0, 0, 0) mG"}};
  for (const auto& [file, want] : cases) {
    SHARED_LOG(path, file);
    const std::string out = ::testing::TempDir() + "ironcal_df_cal.json", err = ::testing::TempDir() + "ironcal_df.err";
    const int raw = std::system((std::string(IRONCAL_CLI) + " calibrate " + path + " -o " + out + " 2>" + err + " >/dev/null").c_str());
    ASSERT_TRUE(WIFEXITED(raw));
    EXPECT_EQ(WEXITSTATUS(raw), 3) << file;
    std::ifstream in(err);
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    EXPECT_NE(text.find("cannot calibrate: " + path + want), std::string::npos) << text;
    EXPECT_FALSE(std::filesystem::exists(out));
    const int info = std::system((std::string(IRONCAL_CLI) + " info " + path + " >" + err + " 2>&1").c_str());
    ASSERT_TRUE(WIFEXITED(info));
    EXPECT_EQ(WEXITSTATUS(info), 0) << file;
    std::ifstream in2(err);
    const std::string described((std::istreambuf_iterator<char>(in2)), std::istreambuf_iterator<char>());
    EXPECT_NE(described.find("calibrate will stop"), std::string::npos) << described;
    std::filesystem::remove(err);
  }
}
