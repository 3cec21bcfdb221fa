#include "io/firmware_orientation.hpp"

#include "io/ardupilot_compass.hpp"
#include "io/rotation_tables.hpp"

#include <cmath>
#include <cstdint>
#include <cstdio>

namespace ironcal::app {

namespace {

constexpr double kRadPerDeg = 3.14159265358979323846 / 180;

double get(const ParamMap& p, const std::string& n, double fallback) {
  const auto it = p.find(n);
  return it == p.end() ? fallback : it->second;
}

void keep(const ParamMap& from, const std::string& name, ParamMap& to) {
  if (const auto it = from.find(name); it != from.end()) to[name] = it->second;
}

std::string value_text(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.6g", v);
  return b;
}

FirmwareOrientation ardupilot(const Log& log) {
  const ParamMap& p = log.parameters;
  FirmwareOrientation f;
  f.firmware = "ardupilot";
  f.slot = ardupilot_state_index(p, log.mag_instance < 0 ? 0 : log.mag_instance);
  for (int s = 0; s < 3; ++s) {
    keep(p, ardupilot_compass_param("ORIENT", s, ""), f.settings);
    keep(p, ardupilot_external_param(s), f.settings);
    keep(p, ardupilot_compass_param("DEV_ID", s, ""), f.settings);
    keep(p, "COMPASS_PRIO" + std::to_string(s + 1) + "_ID", f.settings);
  }
  for (const char* n : {"AHRS_ORIENTATION", "CUST_ROT_ENABLE", "CUST_ROT1_ROLL", "CUST_ROT1_PITCH", "CUST_ROT1_YAW",
                        "CUST_ROT2_ROLL", "CUST_ROT2_PITCH", "CUST_ROT2_YAW", "COMPASS_OFFS_MAX", "COMPASS_CUS_ROLL",
                        "COMPASS_CUS_PIT", "COMPASS_CUS_YAW", "AHRS_CUSTOM_ROLL", "AHRS_CUSTOM_PIT", "AHRS_CUSTOM_YAW"})
    keep(p, n, f.settings);
  const std::string ext = ardupilot_external_param(f.slot);
  if (p.count(ext)) f.external = static_cast<int>(get(p, ext, 1));
  const std::string name = f.external == 0 ? "AHRS_ORIENTATION" : ardupilot_compass_param("ORIENT", f.slot, "");
  const double value = get(p, name, 0);
  if (const auto m = ardupilot_rotation(p, static_cast<int>(value), name, log.firmware_version); m && value == std::round(value))
    f.logged = *m;
  else if (value == kArduPilotOldCustomRotation) {
    const std::string k = name == "AHRS_ORIENTATION" ? "AHRS_CUSTOM_" : "COMPASS_CUS_";
    f.unsupported = name + " = 100 (the custom rotation before ArduPilot 4.2): " +
                    (p.count(k + "ROLL") && p.count(k + "PIT") && p.count(k + "YAW")
                         ? "the log does not name the firmware version, which decides whether " + k + "* are degrees (4.0 and later) or radians"
                         : "the log has no " + k + "ROLL/PIT/YAW");
  }
  else f.unsupported = name + " = " + value_text(value) + " is not an orientation ironcal models (0-43, 100-102)";
  return f;
}

FirmwareOrientation px4(const Log& log) {
  const ParamMap& p = log.parameters;
  FirmwareOrientation f;
  f.firmware = "px4";
  f.slot = log.mag_instance < 0 ? 0 : log.mag_instance;
  for (int n = 0; n < 4; ++n) {
    const std::string id = "CAL_MAG" + std::to_string(n) + "_ID";
    if (log.mag_device_id && p.count(id) && static_cast<std::uint32_t>(static_cast<std::int64_t>(p.at(id))) == *log.mag_device_id)
      f.slot = n;
    keep(p, id, f.settings);
    keep(p, "CAL_MAG" + std::to_string(n) + "_ROT", f.settings);
  }
  for (const char* n : {"SENS_BOARD_ROT", "SENS_BOARD_X_OFF", "SENS_BOARD_Y_OFF", "SENS_BOARD_Z_OFF"}) keep(p, n, f.settings);
  const std::string rot = "CAL_MAG" + std::to_string(f.slot) + "_ROT";
  if (p.count(rot)) f.external = p.at(rot) < 0 ? 0 : 1;
  if (log.source.rfind("ulog sensor_mag", 0) == 0) return f;  // logged before the rotation
  // magnetometer_ga: after Dcm(level)·rotation
  const double value = f.external == 0 ? get(p, "SENS_BOARD_ROT", 0) : get(p, rot, 0);
  const FixedRotation* e = find_rotation(px4_fixed_rotations(), static_cast<int>(value));
  if (e) f.logged = px4_level_adjustment(p) * rotation_matrix(*e);
  else f.unsupported = (f.external == 0 ? std::string("SENS_BOARD_ROT") : rot) + " = " + value_text(value) + " is not a PX4 rotation (0-41)";
  return f;
}

}  // namespace

std::string ardupilot_external_param(int slot) {
  return slot == 0 ? "COMPASS_EXTERNAL" : "COMPASS_EXTERN" + std::to_string(slot + 1);
}

std::optional<Eigen::Matrix3d> ardupilot_rotation(const ParamMap& p, int value, const std::string& setting,
                                                  const std::string& version) {
  if (value == kArduPilotOldCustomRotation) {
    const bool board = setting == "AHRS_ORIENTATION";
    const std::string k = board ? "AHRS_CUSTOM_" : "COMPASS_CUS_";
    if (!p.count(k + "ROLL") || !p.count(k + "PIT") || !p.count(k + "YAW")) return std::nullopt;
    int major = 0, minor = 0;
    const size_t v = version.find(" V");
    const bool known = v != std::string::npos && std::sscanf(version.c_str() + v + 2, "%d.%d", &major, &minor) == 2;
    if (board && !known) return std::nullopt;  // degrees or radians: the version decides
    const double unit = board && major < 4 ? 1 : kRadPerDeg;
    return ardupilot_euler_matrix(p.at(k + "ROLL") * unit, p.at(k + "PIT") * unit, p.at(k + "YAW") * unit);
  }
  if (value == kArduPilotCustomRotation1 || value == kArduPilotCustomRotation1 + 1) {
    const std::string k = "CUST_ROT" + std::to_string(value - kArduPilotCustomRotation1 + 1) + "_";
    return ardupilot_euler_matrix(get(p, k + "ROLL", 0) * kRadPerDeg, get(p, k + "PITCH", 0) * kRadPerDeg, get(p, k + "YAW", 0) * kRadPerDeg);
  }
  if (const FixedRotation* r = find_rotation(ardupilot_fixed_rotations(), value)) return rotation_matrix(*r);
  return std::nullopt;
}

Eigen::Matrix3d px4_level_adjustment(const ParamMap& p) {
  return ardupilot_euler_matrix(get(p, "SENS_BOARD_X_OFF", 0) * kRadPerDeg, get(p, "SENS_BOARD_Y_OFF", 0) * kRadPerDeg,
                                get(p, "SENS_BOARD_Z_OFF", 0) * kRadPerDeg);
}

std::optional<FirmwareOrientation> firmware_orientation(const Log& log) {
  if (log.firmware == "ardupilot") return ardupilot(log);
  if (log.firmware == "px4") return px4(log);
  return std::nullopt;
}

}  // namespace ironcal::app
