// libFuzzer target for the log CSV reader: parse_log on the input bytes.
// The first byte picks the options (units, sign, axis maps, time window, --columns,
// --allow-saturation) so that the option-dependent paths are exercised too; the rest is the file.
// Any input must either parse or throw InputError: another exception, a crash or a sanitizer
// report is a bug. A parsed log is written back and read again (format_log_csv round trip).
#include "io_util.hpp"
#include "log_csv.hpp"

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>

using namespace ironcal::app;

namespace {

LogOptions options_from(uint8_t b) {
  LogOptions o;
  switch (b & 7u) {
    case 0: break;  // defaults: units from the header, else SI
    case 1: o.gyro_units = GyroUnits::DegPerSec; o.accel_units = AccelUnits::G; o.accel_sign = AccelSign::Gravity; break;
    case 2: o.time_units = TimeUnits::Milliseconds; o.gyro_axes = parse_axis_map("-x,y,z", "--gyro-axes"); break;
    case 3: o.mag_axes = parse_axis_map("-y,x,-z", "--mag-axes"); o.accel_axes = parse_axis_map("z,x,y", "--accel-axes"); break;
    case 4: o.from = 0.05; o.to = 0.2; break;
    case 5: o.columns = parse_column_map("t=time,gx=\"Gyroscope X (deg/s)\",mz=mz"); break;
    case 6: o.time_units = TimeUnits::Microseconds; o.gyro_units = GyroUnits::RadPerSec; o.accel_units = AccelUnits::MetersPerSec2; break;
    case 7: o.from = -1; o.to = 1e9; break;
  }
  o.allow_saturation = (b & 8u) != 0;
  return o;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const LogOptions opt = options_from(data[0]);
  const std::string_view text(reinterpret_cast<const char*>(data + 1), size - 1);
  Log log;
  try {
    log = parse_log(text, "fuzz.csv", opt);
  } catch (const InputError& e) {
    const std::string msg = e.what();
    // One line naming the file: the contract of every InputError of the reader.
    if (msg.find('\n') != std::string::npos || msg.rfind("fuzz.csv", 0) != 0) {
      std::fprintf(stderr, "bad InputError message: %s\n", msg.c_str());
      std::abort();
    }
    return 0;
  }
  // What was accepted must survive the canonical writer and be accepted again.
  const std::string again = format_log_csv(log);
  try {
    LogOptions plain;
    plain.allow_saturation = true;
    const Log back = parse_log(again, "fuzz-again.csv", plain);
    if (back.imu.size() != log.imu.size()) {
      std::fprintf(stderr, "round trip changed the IMU sample count: %zu -> %zu\n", log.imu.size(), back.imu.size());
      std::abort();
    }
  } catch (const InputError& e) {
    // The plausibility checks may legitimately refuse converted units (e.g. ms read as s); only
    // a structural refusal of our own output is a bug.
    const std::string msg = e.what();
    if (msg.find("fuzz-again.csv:") == 0 && msg.find("not physical") == std::string::npos &&
        msg.find("median magnitude") == std::string::npos && msg.find("only ") == std::string::npos) {
      std::fprintf(stderr, "format_log_csv output refused: %s\n", msg.c_str());
      std::abort();
    }
  }
  return 0;
}
