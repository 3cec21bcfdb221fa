// ArduPilot DataFlash (.bin) writer: a Log as ArduPilot 4.5's AP_Logger would record it, message
// layouts and units per ArduPilot 4.5.5's LogStructure.h files (AP_Logger, AP_InertialSensor,
// AP_BattMonitor, AP_GPS; MAG in AP_Logger's, later moved to AP_Compass's, unchanged; see
// docs/logs.md "Writing ULog and DataFlash"). The start of the file is as
// LoggerMessageWriter_DFLogStart writes it: FMT, PARM, UNIT, MULT, FMTU, the firmware's MSG; then
// IMU, MAG, BAT and GPS in time order. The Log's body frame is written as it is: ArduPilot's is FRD
// (sim/frd.hpp turns the simulator's into it).
#pragma once

#include "io/ardupilot_compass.hpp"
#include "io/log.hpp"

#include <map>
#include <string>
#include <vector>

namespace ironcal::app {

struct DataflashWriteOptions {
  std::vector<std::vector<ImuSample>> extra_imus;  ///< IMU instances I = 1, 2, ... (time-ordered)
  std::vector<std::vector<MagSample>> extra_mags;  ///< MAG I = 1, 2, ...: raw field, the Log's unit
  /// The calibration the firmware holds for compass I = index (absent: the defaults, which change
  /// nothing). Written into PARM and applied to the raw field before MAG logs it, as
  /// AP_Compass_Backend::correct_field does (ardupilot_correct_field with ardupilot_motor_offset);
  /// MAG.OfsX.. and MOX.. log its offsets and motor offsets. Only compass 0's COMPASS_MOTCT is used
  /// (it is one parameter).
  std::vector<ArduPilotCompass> compass_cals;
  /// For COMPASS_MOTCT = 1: the throttle (0..1) the motor offset scales with, taken as
  /// battery current / this, clipped to 1 (the Log has no throttle).
  double full_throttle_current_a = 40;
  std::string firmware = "ArduCopter V4.5.5 (ironcal simulate)";  ///< the MSG naming the firmware
  std::map<std::string, double> parameters;  ///< further PARM entries (override the written ones)
};

/// The file's bytes: IMU (Log::imu as I = 0), MAG in int16 milligauss (Log::mag converted from
/// Log::field_units, corrected by compass_cals[0], cut toward zero as the firmware's int16_t casts
/// do), BAT (Log::current, when any) and GPS (Log::position, when any); TimeUS in µs. Throws
/// InputError when the magnetometer's unit is unknown or a time is negative.
std::string format_dataflash(const Log& log, const DataflashWriteOptions& opt);

}  // namespace ironcal::app
