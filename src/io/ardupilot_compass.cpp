#include "io/ardupilot_compass.hpp"

#include "io/firmware_orientation.hpp"

#include "util/errors.hpp"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <sstream>

namespace ironcal::app {

namespace {

double get(const ParamMap& p, const std::string& name, double fallback) {
  const auto it = p.find(name);
  return it == p.end() ? fallback : it->second;
}

}  // namespace

std::string ardupilot_compass_param(const char* base, int instance, const char* axis) {
  std::string n = std::string("COMPASS_") + base + (instance == 0 ? "" : std::to_string(instance + 1));
  return axis[0] ? n + "_" + axis : n;
}

ArduPilotCompass ardupilot_compass(const ParamMap& p, int i, bool motor_after_iron) {
  const auto v = [&](const char* base, const char* axis, double fallback) {
    return get(p, ardupilot_compass_param(base, i, axis), fallback);
  };
  ArduPilotCompass c;
  c.motor_after_iron = motor_after_iron;
  c.offsets = {v("OFS", "X", 0), v("OFS", "Y", 0), v("OFS", "Z", 0)};
  // correct_field sets diagonals that are all zero to (1, 1, 1); one a log does not list is taken
  // as 1 (the firmware's calibration always writes all three).
  Eigen::Vector3d dia(v("DIA", "X", 0), v("DIA", "Y", 0), v("DIA", "Z", 0));
  if (dia.isZero(0)) dia.setOnes();
  const char* axes[3] = {"X", "Y", "Z"};
  for (int k = 0; k < 3; ++k)
    if (!p.count(ardupilot_compass_param("DIA", i, axes[k]))) dia[k] = 1;
  const double xy = v("ODI", "X", 0), xz = v("ODI", "Y", 0), yz = v("ODI", "Z", 0);
  c.iron << dia.x(), xy, xz, xy, dia.y(), yz, xz, yz, dia.z();
  const double s = v("SCALE", "", 0);
  if (s >= 1 / 1.5 && s <= 1.5) c.scale = s;  // Compass::have_scale_factor
  c.motor = {v("MOT", "X", 0), v("MOT", "Y", 0), v("MOT", "Z", 0)};
  const double ct = get(p, "COMPASS_MOTCT", 0);
  c.motor_type = ct == 1 ? MotorCompensation::Throttle : ct == 2 ? MotorCompensation::Current : MotorCompensation::Disabled;
  return c;
}

Eigen::Vector3d ardupilot_motor_offset(const ArduPilotCompass& c, double current_a, double throttle) {
  switch (c.motor_type) {
    case MotorCompensation::Throttle: return c.motor * throttle;
    case MotorCompensation::Current: return c.motor * current_a;
    case MotorCompensation::Disabled: break;
  }
  return Eigen::Vector3d::Zero();
}

ParamMap ardupilot_compass_params(const ArduPilotCompass& c, int i) {
  const char* axes[3] = {"X", "Y", "Z"};
  const double odi[3] = {c.iron(0, 1), c.iron(0, 2), c.iron(1, 2)};
  ParamMap p;
  for (int k = 0; k < 3; ++k) {
    p[ardupilot_compass_param("OFS", i, axes[k])] = c.offsets(k);
    p[ardupilot_compass_param("DIA", i, axes[k])] = c.iron(k, k);
    p[ardupilot_compass_param("ODI", i, axes[k])] = odi[k];
    p[ardupilot_compass_param("MOT", i, axes[k])] = c.motor(k);
  }
  p[ardupilot_compass_param("SCALE", i, "")] = c.scale;
  p["COMPASS_MOTCT"] = static_cast<double>(c.motor_type);
  return p;
}

ParamMap parse_ardupilot_param_file(const std::string& text, const std::string& name) {
  const auto trim = [](const std::string& s) {
    const size_t a = s.find_first_not_of(" \t\r"), b = s.find_last_not_of(" \t\r");
    return a == std::string::npos ? std::string() : s.substr(a, b - a + 1);
  };
  ParamMap p;
  std::istringstream in(text);
  int line_no = 0;
  for (std::string line; std::getline(in, line);) {
    ++line_no;
    line = trim(line.substr(0, line.find('#')));
    if (line.empty()) continue;
    const size_t sep = line.find_first_of(", \t");
    const std::string key = trim(line.substr(0, sep)), value = sep == std::string::npos ? "" : trim(line.substr(sep + 1));
    size_t used = 0;
    double x = NAN;
    try {
      x = std::stod(value, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (key.empty() || used == 0 || used != value.size() || !std::isfinite(x))
      throw InputError(name + ":" + std::to_string(line_no) + ": expected NAME,VALUE (an ArduPilot parameter file), got \"" +
                       line.substr(0, 60) + "\"");
    p[key] = x;
  }
  return p;
}

Eigen::Vector3d ardupilot_correct_field(const ArduPilotCompass& c, const Eigen::Vector3d& raw,
                                        const Eigen::Vector3d& motor_offset) {
  if (!c.motor_after_iron) return c.iron * (raw + c.offsets + motor_offset);
  return c.iron * (c.scale * (raw + c.offsets)) + motor_offset;
}

Eigen::Vector3d ardupilot_uncorrect_field(const ArduPilotCompass& c, const Eigen::Vector3d& logged,
                                          const Eigen::Vector3d& motor_offset) {
  const Eigen::Matrix3d inv = c.iron.inverse();
  if (!c.motor_after_iron) return inv * logged - c.offsets - motor_offset;
  return inv * (logged - motor_offset) / c.scale - c.offsets;
}

bool has_soft_iron(const ArduPilotCompass& c) {
  return c.scale != 1 || !c.iron.isIdentity(0);
}

Eigen::Matrix3d ardupilot_euler_matrix(double roll, double pitch, double yaw) {
  const double cr = std::cos(roll), sr = std::sin(roll), cp = std::cos(pitch), sp = std::sin(pitch);
  const double cy = std::cos(yaw), sy = std::sin(yaw);
  Eigen::Matrix3d m;
  m << cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy,  //
      cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy,   //
      -sp, sr * cp, cr * cp;
  return m;
}

Eigen::Vector3d ardupilot_euler_angles(const Eigen::Matrix3d& m) {
  return {std::atan2(m(2, 1), m(2, 2)), -std::asin(std::clamp(m(2, 0), -1.0, 1.0)), std::atan2(m(1, 0), m(0, 0))};
}

Eigen::Matrix3d ardupilot_orientation(const ParamMap& p, int instance) {
  const std::string name = ardupilot_compass_param("ORIENT", instance, "");
  const double orient = get(p, name, 0);
  const std::optional<Eigen::Matrix3d> m = ardupilot_rotation(p, static_cast<int>(orient), name);
  if (!m || orient != std::round(orient))
    throw InputError(name + " = " + std::to_string(orient) + ": not an orientation ironcal models (0-43, 101, 102; 100 with COMPASS_CUS_*)");
  return *m;
}

int ardupilot_state_index(const ParamMap& p, int priority) {
  const double id = get(p, "COMPASS_PRIO" + std::to_string(priority + 1) + "_ID", 0);
  if (id == 0) return priority;
  for (int s = 0; s < 3; ++s)
    if (get(p, ardupilot_compass_param("DEV_ID", s, ""), -1) == id) return s;
  return priority;
}

}  // namespace ironcal::app
