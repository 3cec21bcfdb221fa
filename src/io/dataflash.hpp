// ArduPilot DataFlash (.bin) reader (docs/logs.md "ArduPilot DataFlash"): IMU (or IMU2.., or the
// instance field I) gives the IMU samples, MAG (or MAG2.., or I) the magnetometer in milligauss with
// the firmware's own offsets taken off again, into the same Log the CSV reader gives. Bad input:
// InputError "NAME:OFFSET: ..." (byte offset in the file).
#pragma once

#include "io/log.hpp"
#include "io/log_csv.hpp"

#include <string>
#include <string_view>

namespace ironcal::app {

/// The file starts with a DataFlash message header (0xA3 0x95) of an FMT message (type 128).
bool is_dataflash(std::string_view bytes);

/// Parses a whole DataFlash log; `name` is used in messages and Log::path. Sample `line` fields
/// hold the byte offset of their message. Throws InputError on bad input, DegenerateData when the
/// magnetometer gives no data or is logged too slowly to calibrate.
Log parse_dataflash(std::string_view bytes, const std::string& name, const LogOptions& opt);

}  // namespace ironcal::app
