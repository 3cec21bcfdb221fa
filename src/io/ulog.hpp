// PX4 ULog reader (docs/logs.md "PX4 ULog"): sensor_combined gives the IMU samples,
// sensor_mag (or, in old logs, sensor_combined.magnetometer_ga) the magnetometer, into the same
// Log the CSV reader gives. Bad input: InputError "NAME:OFFSET: ..." (byte offset in the file).
#pragma once

#include "io/log.hpp"
#include "io/log_csv.hpp"

#include <string>
#include <string_view>

namespace ironcal::app {

/// The file starts with the 7-byte ULog magic "ULog" 0x01 0x12 0x35.
bool is_ulog(std::string_view bytes);

/// Parses a whole ULog file; `name` is used in messages and Log::path. Sample `line` fields hold
/// the byte offset of their 'D' message. Throws InputError on bad input, DegenerateData when the
/// magnetometer is logged too slowly to calibrate.
Log parse_ulog(std::string_view bytes, const std::string& name, const LogOptions& opt);

}  // namespace ironcal::app
