// Writes the seed files of fuzz/corpus/ulog and fuzz/corpus/dataflash (`make fuzz-corpus`): a few
// seconds of the simulated procedure at 10 Hz, in FRD, through format_ulog and format_dataflash:
// one plain file each, and one with every stream and option the writers have (a second
// magnetometer and IMU, battery current, GNSS fixes, a prior ArduPilot calibration).
#include "io/dataflash_write.hpp"
#include "io/files.hpp"
#include "io/ulog_write.hpp"
#include "sim/simulate.hpp"
#include "sim/vehicle_log.hpp"

#include <algorithm>
#include <cstdio>

using namespace ironcal::app;

namespace {

// `seconds` of the procedure; the battery and GNSS streams thinned to `streams_hz`, or dropped.
Log short_log(double seconds, double streams_hz) {
  SimConfig c;
  c.seed = 11;
  c.rate_hz = 10;
  c.static_s = 1;
  c.turn_s = 3;
  c.battery.rate_hz = 10;
  c.site.rate_hz = 5;
  Log log = rotate_body_axes(simulate(c, nullptr), sim_to_frd());
  const auto late = [seconds](const auto& s) { return s.t > seconds; };
  log.imu.erase(std::remove_if(log.imu.begin(), log.imu.end(), late), log.imu.end());
  log.mag.erase(std::remove_if(log.mag.begin(), log.mag.end(), late), log.mag.end());
  log.truth.clear();
  const auto off_rate = [streams_hz, seconds](const auto& s) {
    return streams_hz <= 0 || s.t > seconds || std::remainder(s.t * streams_hz, 1.0) != 0;
  };
  log.current.erase(std::remove_if(log.current.begin(), log.current.end(), off_rate), log.current.end());
  log.position.erase(std::remove_if(log.position.begin(), log.position.end(), off_rate), log.position.end());
  return log;
}

std::vector<MagSample> second_magnetometer(const Log& log) {
  std::vector<MagSample> out;
  for (const MagSample& m : log.mag) out.push_back({m.t + 0.004, 0.95 * m.mag + Eigen::Vector3d(0.03, -0.01, 0.02), 0});
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string dir = argc > 1 ? argv[1] : "fuzz/corpus";
  const Log plain = short_log(3, 0), full = short_log(2, 2);
  write_file_atomic(dir + "/ulog/sim_procedure.ulg", format_ulog(plain, UlogWriteOptions{}));
  UlogWriteOptions u;
  u.extra_magnetometers = {{0x000D2209, second_magnetometer(full)}};
  u.float_parameters = {{"CAL_MAG0_XOFF", 0.05f}};
  write_file_atomic(dir + "/ulog/two_mags_battery_gps.ulg", format_ulog(full, u));
  write_file_atomic(dir + "/dataflash/sim_procedure.bin", format_dataflash(plain, DataflashWriteOptions{}));
  DataflashWriteOptions d;
  d.extra_imus = {full.imu};
  d.extra_mags = {second_magnetometer(full)};
  ArduPilotCompass prior;
  prior.offsets = {25, -40, 60};
  prior.iron << 1.03, 0.01, -0.02, 0.01, 0.97, 0.005, -0.02, 0.005, 1.01;
  prior.scale = 1.02;
  prior.motor = {1.5, -2, 0.5};
  prior.motor_type = MotorCompensation::Current;
  d.compass_cals = {prior, prior};
  write_file_atomic(dir + "/dataflash/prior_cal_two_instances_bat_gps.bin", format_dataflash(full, d));
  std::printf("wrote 2 ULog and 2 DataFlash seeds into %s\n", dir.c_str());
  return 0;
}
