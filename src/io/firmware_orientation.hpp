// The orientation settings a firmware log records for the compass it logged, and the rotation
// the firmware applied to that compass's field before logging it (docs/export.md "Orientation"):
// - ArduPilot (AP_Compass_Backend::rotate_field, then correct_field, then MAG is logged): an
//   external compass (COMPASS_EXTERNALn = 1, or 2 = ForcedExternal: any non-zero) is turned by
//   COMPASS_ORIENTn, an internal one (0) by AHRS_ORIENTATION instead; 101/102 are the custom
//   rotations CUST_ROT1_*/CUST_ROT2_* (AP_CustomRotations: m = from_euler(roll, pitch, yaw)), 100
//   the older one (ardupilot_rotation).
//   Parameters are per compass state index (COMPASS_PRIOn_ID names the DEV_ID of MAG instance n).
// - PX4: sensor_mag is logged before calibration::Magnetometer::Correct (VehicleMagnetometer
//   corrects each sensor_mag report), which rotates last by Dcm(SENS_BOARD_X/Y/Z_OFF) times
//   CAL_MAGn_ROT (external) or SENS_BOARD_ROT (internal, CAL_MAGn_ROT = -1): the logged field
//   has no rotation. sensor_combined.magnetometer_ga (older logs) is logged after it.
#pragma once

#include "io/log.hpp"

#include <Eigen/Core>

#include <optional>
#include <string>

namespace ironcal::app {

struct FirmwareOrientation {
  std::string firmware;  ///< "ardupilot" | "px4"
  int slot = 0;          ///< ArduPilot compass state index (COMPASS_*, *2, *3); PX4 CAL_MAGn
  /// ArduPilot COMPASS_EXTERNALn (0 internal, 1 external, 2 forced external); PX4 0 when
  /// CAL_MAGn_ROT = -1 (internal), else 1; -1 when the log does not record it.
  int external = -1;
  ParamMap settings;  ///< the orientation parameters the log holds, as the firmware names them
  /// The rotation applied last before the logged field (ArduPilot COMPASS_ORIENTn or
  /// AHRS_ORIENTATION; PX4 identity for sensor_mag).
  Eigen::Matrix3d logged = Eigen::Matrix3d::Identity();
  std::string unsupported;  ///< why `logged` is not known (a setting ironcal does not model); "" when known
};

/// The settings of `log`'s magnetometer; nothing for a log that is not a firmware's (CSV).
std::optional<FirmwareOrientation> firmware_orientation(const Log& log);

/// ArduPilot's matrix for the value of orientation setting `setting` ("AHRS_ORIENTATION" or a
/// COMPASS_ORIENTn): a fixed rotation (rotations.h), 101/102 with CUST_ROTk_* from `p`, or 100,
/// the custom rotation before ArduPilot 4.2 (ROTATION_CUSTOM, now ROTATION_CUSTOM_OLD): from_euler
/// of COMPASS_CUS_ROLL/PIT/YAW for a compass (degrees, AP_Compass_Backend::set_rotation), of
/// AHRS_CUSTOM_ROLL/PIT/YAW for the board (AP_AHRS::set_orientation: degrees from 4.0, radians
/// before, ArduPilot issue 12000; `version` is Log::firmware_version). Nothing for a value
/// ironcal does not model, or 100 without its angles in `p` (4.2 converts 100 into 101/102 at boot).
std::optional<Eigen::Matrix3d> ardupilot_rotation(const ParamMap& p, int value, const std::string& setting = "",
                                                  const std::string& version = "");
/// The custom rotation of ArduPilot before 4.2 (COMPASS_ORIENTn or AHRS_ORIENTATION = 100).
constexpr int kArduPilotOldCustomRotation = 100;
/// PX4's Dcm(SENS_BOARD_X/Y/Z_OFF) (calibration::GetSensorLevelAdjustment).
Eigen::Matrix3d px4_level_adjustment(const ParamMap& p);

/// "COMPASS_EXTERNAL", "COMPASS_EXTERN2", "COMPASS_EXTERN3" (AP_Compass.cpp parameter names).
std::string ardupilot_external_param(int slot);

}  // namespace ironcal::app
