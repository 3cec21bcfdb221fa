// libFuzzer target for the log CSV reader: parse_log on the input bytes.
// The first byte picks the options (units, sign, axis maps, time window, --columns,
// --allow-saturation) so that the option-dependent paths are exercised too; the rest is the file.
// Any input must either parse or throw InputError: another exception, a crash or a sanitizer
// report is a bug. A parsed log is written back and read again (format_log_csv round trip).
// The two-part parse of long logs, forced on every input, must give the serial outcome: the
// same message, or the same samples, lines and warnings.
#include "io/log_csv.hpp"
#include "util/errors.hpp"

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>

using namespace ironcal::app;

namespace {

std::string outcome_of(std::string_view text, const LogOptions& opt, size_t split_above) {
  try {
    const Log log = detail::parse_log_in_parts(text, "fuzz.csv", opt, split_above);
    std::string out = std::to_string(log.data_rows) + " " + std::to_string(log.held_mag_rows) + "\n";
    for (const std::string& w : log.warnings) out += w + "\n";
    char b[200];
    for (const ImuSample& s : log.imu) {
      std::snprintf(b, sizeof b, "i %a %a %a %a %a %d\n", s.t, s.gyro.x(), s.gyro.z(), s.accel.x(), s.accel.z(), s.line);
      out += b;
    }
    for (const MagSample& s : log.mag) {
      std::snprintf(b, sizeof b, "m %a %a %a %d\n", s.t, s.mag.x(), s.mag.z(), s.line);
      out += b;
    }
    for (const TruthSample& s : log.truth) {
      std::snprintf(b, sizeof b, "q %a %a %d %d\n", s.t, s.q_b2t.w(), int(s.moving), s.line);
      out += b;
    }
    return out;
  } catch (const InputError& e) {
    return std::string("error ") + e.what();
  }
}

LogOptions options_from(uint8_t b) {
  LogOptions o;
  switch (b & 7u) {
    case 0: break;  // defaults: units from the header, else SI
    case 1: o.gyro_units = GyroUnits::DegPerSec; o.accel_units = AccelUnits::G; o.accel_sign = AccelSign::Gravity; break;
    case 2: o.time_units = TimeUnits::Milliseconds; o.gyro_axes = parse_axis_map("-x,y,z", "--gyro-axes"); break;
    case 3: o.mag_axes = parse_axis_map("-y,x,-z", "--mag-axes"); o.accel_axes = parse_axis_map("z,x,y", "--accel-axes"); break;
    case 4: o.window = TimeWindow{0.05, 0.2}; break;
    case 5: o.columns = parse_column_map("t=time,gx=\"Gyroscope X (deg/s)\",mz=mz"); break;
    case 6: o.time_units = TimeUnits::Microseconds; o.gyro_units = GyroUnits::RadPerSec; o.accel_units = AccelUnits::MetersPerSec2; break;
    case 7: o.window = TimeWindow{-1, 1e9}; break;
  }
  o.allow_saturation = (b & 8u) != 0;
  return o;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const LogOptions opt = options_from(data[0]);
  const std::string_view text(reinterpret_cast<const char*>(data + 1), size - 1);
  if (outcome_of(text, opt, 0) != outcome_of(text, opt, 1)) {
    std::fprintf(stderr, "the two-part parse differs from the serial one\n");
    std::abort();
  }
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
