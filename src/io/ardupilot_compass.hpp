// ArduPilot's compass correction as the firmware applies it before MAG is logged
// (libraries/AP_Compass/AP_Compass_Backend.cpp, correct_field; checked in the master branch of
// 2024 and in the 2014-15 copies with the older order). The field is rotated to the body frame
// first (rotate_field), so every vector here is in the body frame, milligauss.
//   current:  mag = IRON · (SCALE · (raw + OFS)) + MOT_OFFSET
//   AC < 3.5: mag = IRON · (raw + OFS + MOT_OFFSET)          (no SCALE parameter yet)
// IRON = [DIA_X ODI_X ODI_Y; ODI_X DIA_Y ODI_Z; ODI_Y ODI_Z DIA_Z], DIA all zero read as 1;
// SCALE applies only inside Compass::have_scale_factor's range (COMPASS_MIN/MAX_SCALE_FACTOR,
// AP_Compass_config.h: 1/1.5 .. 1.5); MOT_OFFSET = COMPASS_MOT · (throttle or current), logged
// per message as MAG.MOX..Z (Compass::get_motor_offsets). ArduPilot 4.5.5 has the current order
// too (its AP_Compass_Backend.cpp, checked for the DataFlash writer, io/dataflash_write.hpp).
#pragma once

#include "io/log.hpp"  // ParamMap

#include <Eigen/Core>
#include <map>
#include <string>

namespace ironcal::app {


/// "COMPASS_" + base + the instance's suffix ("", "2", "3") + "_" + axis (none when axis is "").
std::string ardupilot_compass_param(const char* base, int instance, const char* axis);

/// COMPASS_MOTCT (libraries/AP_Compass/AP_Compass.h, AP_COMPASS_MOT_COMP_*); per motor (3) is not modelled.
enum class MotorCompensation { Disabled = 0, Throttle = 1, Current = 2 };

struct ArduPilotCompass {
  Eigen::Vector3d offsets = Eigen::Vector3d::Zero();  ///< COMPASS_OFS*, mG, added
  Eigen::Matrix3d iron = Eigen::Matrix3d::Identity();  ///< DIA/ODI
  double scale = 1;                ///< COMPASS_SCALE* where the firmware applies it, else 1
  bool motor_after_iron = true;    ///< false before ArduCopter 3.5
  /// COMPASS_MOT*: mG per ampere (COMPASS_MOTCT = 2) or per unit throttle (= 1) (AP_Compass.cpp @Units).
  Eigen::Vector3d motor = Eigen::Vector3d::Zero();
  MotorCompensation motor_type = MotorCompensation::Disabled;  ///< COMPASS_MOTCT, one for all compasses
};

/// The correction of compass `instance` (0-based) from its parameters; absent ones take the
/// firmware's defaults (offsets 0, DIA 1, ODI 0, SCALE not applied).
ArduPilotCompass ardupilot_compass(const ParamMap& p, int instance, bool motor_after_iron = true);

/// The firmware's formula: the field it logs from the body-frame raw field.
Eigen::Vector3d ardupilot_correct_field(const ArduPilotCompass& c, const Eigen::Vector3d& raw,
                                        const Eigen::Vector3d& motor_offset);

/// The motor offset correct_field adds: COMPASS_MOT* × throttle (0..1) or × battery current (A)
/// as COMPASS_MOTCT says (AP_Compass_Backend::correct_field; MAG.MOX..Z logs it).
Eigen::Vector3d ardupilot_motor_offset(const ArduPilotCompass& c, double current_a, double throttle);

/// The PARM entries that hold compass `instance`'s correction: COMPASS_OFS/DIA/ODI/MOT[n]_X..Z,
/// COMPASS_SCALE[n] and COMPASS_MOTCT.
ParamMap ardupilot_compass_params(const ArduPilotCompass& c, int instance);

/// An ArduPilot parameter file (Mission Planner "NAME,VALUE", or "NAME VALUE"/tab as MAVProxy
/// saves it; '#' comments). Throws InputError "NAME:LINE: ..." on a line that is neither.
ParamMap parse_ardupilot_param_file(const std::string& text, const std::string& name);

/// Its inverse: the raw field from the logged one.
Eigen::Vector3d ardupilot_uncorrect_field(const ArduPilotCompass& c, const Eigen::Vector3d& logged,
                                          const Eigen::Vector3d& motor_offset);

/// True when the correction changes the field beyond offsets (iron or scale not identity).
bool has_soft_iron(const ArduPilotCompass& c);

/// COMPASS_ORIENT = ROTATION_CUSTOM_1 (libraries/AP_Math/rotations.h, ArduPilot 4.2 and later;
/// 100 = ROTATION_CUSTOM_OLD before): the rotation CUST_ROT1_ROLL/PITCH/YAW hold.
constexpr int kArduPilotCustomRotation1 = 101;

/// ArduPilot's Matrix3::from_euler (libraries/AP_Math/matrix3.cpp), the matrix a custom
/// rotation applies (AP_CustomRotations.cpp: v = m·v): Rz(yaw)·Ry(pitch)·Rx(roll), radians.
Eigen::Matrix3d ardupilot_euler_matrix(double roll, double pitch, double yaw);
/// Its inverse (roll, pitch, yaw in radians; pitch within ±π/2).
Eigen::Vector3d ardupilot_euler_angles(const Eigen::Matrix3d& m);

/// The rotation rotate_field applies to an external compass `instance` (state index) before
/// correct_field (AP_Compass_Backend.cpp): COMPASS_ORIENTn (absent: 0), a fixed rotation
/// (io/rotation_tables.hpp), 101/102 with CUST_ROTk_* (degrees, AP_CustomRotations) or 100 with
/// COMPASS_CUS_* (before 4.2: ardupilot_rotation). Throws InputError for a value ironcal does not
/// model.
Eigen::Matrix3d ardupilot_orientation(const ParamMap& p, int instance);

/// The compass state index (COMPASS_*n parameters) of MAG instance `priority`: instances are in
/// priority order (Compass::get_field takes a Priority), COMPASS_PRIOn_ID names the DEV_ID that
/// holds priority n.
int ardupilot_state_index(const ParamMap& p, int priority);

}  // namespace ironcal::app
