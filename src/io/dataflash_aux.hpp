// The streams of a DataFlash log that refine a calibration without being needed for it: the
// battery current (current compensation) and the GNSS fixes (the World Magnetic Model's priors).
#pragma once

#include "io/dataflash_reader.hpp"
#include "io/log.hpp"

#include <string>

namespace ironcal::app {

/// BAT (ArduPilot 4.x, Curr in A, instance Inst) or CURR (older; Curr int16 centiamps as
/// Log_Write_Current wrote `current_amps * 100`, or a float in A) into log.current; the 3-D fixes
/// (Status ≥ 3) of GPS (Lat, Lng ×1e-7°, Alt above mean sea level; GPS week and ms of week give
/// the UTC) into log.position. Times: TimeUS, else the boot-time ms column T of old GPS messages
/// (whose TimeMS is the GPS time of week), else TimeMS. The flight controller's attitude (XKQ,
/// NKQ or ATT) into log.fc_attitude, in ironcal's navigation frame.
void read_dataflash_extra_streams(const dataflash::File& f, const std::string& fname, Log& log);

}  // namespace ironcal::app
