// PX4 ULog writer: a Log as PX4's logger (src/modules/logger) would record it, per the spec
// PX4-Autopilot docs/en/dev_log/ulog_file_format.md (commit 1e905bd5): header, flag bits, 'I' info,
// 'F' formats, 'P' parameters, then 'A' subscriptions and 'D' data in time order. Topics and their
// field order and padding are those of PX4 v1.16.2 (docs/logs.md "Writing ULog and DataFlash").
// The Log's body frame is written as it is: PX4's is FRD (sim/frd.hpp turns the simulator's into it).
#pragma once

#include "io/log.hpp"

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace ironcal::app {

/// A further magnetometer, logged as sensor_mag instance (multi_id) 1, 2, ...
struct UlogMagInstance {
  uint32_t device_id = 0;
  std::vector<MagSample> samples;  ///< in the Log's magnetometer unit, time-ordered
};

struct UlogWriteOptions {
  std::string ver_sw = "ironcal-simulate";  ///< 'I' ver_sw (PX4 writes its git hash)
  std::string ver_hw = "IRONCAL_SIM";       ///< 'I' ver_hw, the board
  uint32_t mag_device_id = 0x000C1E09;      ///< sensor_mag instance 0 (and CAL_MAG0_ID)
  std::vector<UlogMagInstance> extra_magnetometers;
  std::map<std::string, int32_t> int_parameters;  ///< 'P' messages besides the ones always written
  std::map<std::string, float> float_parameters;
};

/// The file's bytes: sensor_combined (Log::imu), sensor_mag in gauss (Log::mag, converted from
/// Log::field_units), battery_status (Log::current, when any) and sensor_gps (Log::position, when
/// any). Timestamps are the samples' times in µs. Throws InputError when the magnetometer's unit is
/// unknown or a time is negative.
std::string format_ulog(const Log& log, const UlogWriteOptions& opt);

}  // namespace ironcal::app
