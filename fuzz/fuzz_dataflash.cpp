// libFuzzer target for the ArduPilot DataFlash reader: parse_dataflash on the input bytes, with
// the default options and again with --mag 1, a time window and axis maps (fuzz_binary_log.hpp:
// the contract). A parsed log is written again (format_dataflash) and must read back with the same
// IMU samples (the magnetometer is cut to int16 milligauss on the way, so its count may change).
#include "fuzz_binary_log.hpp"
#include "io/dataflash.hpp"
#include "io/dataflash_write.hpp"

#include <cstdint>

using namespace ironcal::app;
using ironcal::fuzz::parse_checked;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  parse_checked(parse_dataflash, bytes, "fuzz.bin", ironcal::fuzz::other_options());
  const std::optional<Log> log = parse_checked(parse_dataflash, bytes, "fuzz.bin", LogOptions{});
  if (!log) return 0;
  std::string again;
  try {
    again = format_dataflash(*log, DataflashWriteOptions{});
  } catch (const InputError&) {
    return 0;  // times beyond what a uint64 of microseconds holds
  }
  LogOptions lenient;
  lenient.allow_saturation = true;  // values clamped to int16 may now sit at the range's end
  try {
    const Log back = parse_dataflash(again, "fuzz-again.bin", lenient);
    if (back.imu.size() == log->imu.size()) return 0;
    std::fprintf(stderr, "format_dataflash's output read back with %zu IMU samples instead of %zu\n", back.imu.size(),
                 log->imu.size());
  } catch (const DegenerateData&) {
    return 0;  // the magnetometer cut to int16 can read (0, 0, 0), or keep under 10 distinct samples
  } catch (const InputError& e) {
    std::fprintf(stderr, "format_dataflash's output refused: %s\n", e.what());
  }
  std::abort();
}
