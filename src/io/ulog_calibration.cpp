#include "io/ulog_calibration.hpp"

#include "io/text.hpp"
#include "ironcal/conventions.hpp"
#include "util/errors.hpp"

#include <Eigen/Geometry>
#include <cmath>

namespace ironcal::app {

namespace {

// rot_lookup of src/lib/conversion/rotation.h (ROTATION_NONE = 0 .. ROTATION_ROLL_270_YAW_315 = 47).
constexpr short kRotations[][3] = {
    {0, 0, 0},     {0, 0, 45},    {0, 0, 90},    {0, 0, 135},  {0, 0, 180},   {0, 0, 225},   {0, 0, 270},  {0, 0, 315},
    {180, 0, 0},   {180, 0, 45},  {180, 0, 90},  {180, 0, 135}, {0, 180, 0},  {180, 0, 225}, {180, 0, 270}, {180, 0, 315},
    {90, 0, 0},    {90, 0, 45},   {90, 0, 90},   {90, 0, 135}, {270, 0, 0},   {270, 0, 45},  {270, 0, 90}, {270, 0, 135},
    {0, 90, 0},    {0, 270, 0},   {0, 180, 90},  {0, 180, 270}, {90, 90, 0},  {180, 90, 0},  {270, 90, 0}, {90, 180, 0},
    {270, 180, 0}, {90, 270, 0},  {180, 270, 0}, {270, 270, 0}, {90, 180, 90}, {90, 0, 270}, {90, 68, 293}, {0, 315, 0},
    {90, 315, 0},  {270, 0, 180}, {270, 0, 270}, {0, 90, 180}, {0, 9, 180},   {0, 45, 0},    {270, 0, 225}, {270, 0, 315}};

// matrix::Dcm(Euler(roll, pitch, yaw)): Rz(yaw)·Ry(pitch)·Rx(roll), radians.
Eigen::Matrix3d dcm(double roll, double pitch, double yaw) {
  return (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

double get(const ParamMap& p, const std::string& n, double dflt) {
  const auto it = p.find(n);
  return it == p.end() ? dflt : it->second;
}

}  // namespace

bool px4_rotation(int r, Eigen::Matrix3d& out) {
  if (r < 0 || r >= int(std::size(kRotations))) return false;
  out = dcm(deg2rad(double(kRotations[r][0])), deg2rad(double(kRotations[r][1])), deg2rad(double(kRotations[r][2])));
  return true;
}

Px4MagCalibration px4_mag_calibration(const ParamMap& p, uint32_t device_id, const std::string& fname) {
  Px4MagCalibration c;
  for (int n = 0; n < 4 && device_id != 0; ++n)  // calibration::FindCalibrationIndex
    if (get(p, "CAL_MAG" + std::to_string(n) + "_ID", 0) == double(device_id)) c.slot = n;
  const std::string base = "CAL_MAG" + std::to_string(c.slot) + "_";
  if (c.slot >= 0) {
    const char* axes = "XYZ";
    for (int i = 0; i < 3; ++i) {
      c.offset[i] = get(p, base + axes[i] + "OFF", 0);
      c.scale(i, i) = get(p, base + axes[i] + "SCALE", 1);
    }
    c.scale(0, 1) = c.scale(1, 0) = get(p, base + "XODIAG", 0);  // Magnetometer::set_offdiagonal
    c.scale(0, 2) = c.scale(2, 0) = get(p, base + "YODIAG", 0);
    c.scale(1, 2) = c.scale(2, 1) = get(p, base + "ZODIAG", 0);
    for (const char* a : {"XCOMP", "YCOMP", "ZCOMP"}) c.power_compensated |= get(p, base + a, 0) != 0;
    c.power_compensated &= get(p, "CAL_MAG_COMP_TYP", 0) != 0;
  }
  const double rot = c.slot >= 0 ? get(p, base + "ROT", -1) : -1;
  c.external = rot >= 0;
  const std::string rot_name = c.external ? base + "ROT" : "SENS_BOARD_ROT";
  c.rotation_enum = static_cast<int>(c.external ? rot : get(p, "SENS_BOARD_ROT", 0));
  Eigen::Matrix3d r;
  if (!px4_rotation(c.rotation_enum, r))
    throw InputError(fname + ": " + rot_name + " = " + format_number(c.rotation_enum, "%.0f") +
                     " is not one of PX4's rotations (0 to 47)");
  // GetSensorLevelAdjustment: SENS_BOARD_X/Y/Z_OFF in degrees, applied to every sensor.
  const Eigen::Matrix3d level = dcm(deg2rad(get(p, "SENS_BOARD_X_OFF", 0)), deg2rad(get(p, "SENS_BOARD_Y_OFF", 0)),
                                    deg2rad(get(p, "SENS_BOARD_Z_OFF", 0)));
  c.rotation = level * r;
  if (!(std::abs(c.scale.determinant()) > 1e-6))
    throw InputError(fname + ": the " + base + "*SCALE/*ODIAG matrix is singular: the sensor's field cannot be recovered");
  c.describe = c.slot < 0 ? "no CAL_MAGn_ID holds its device id: no offsets or scales"
                          : base + "XOFF..ZOFF = (" + format_number(c.offset[0], "%.6g") + ", " +
                                format_number(c.offset[1], "%.6g") + ", " + format_number(c.offset[2], "%.6g") +
                                ") G, scales (" + format_number(c.scale(0, 0), "%.6g") + ", " +
                                format_number(c.scale(1, 1), "%.6g") + ", " + format_number(c.scale(2, 2), "%.6g") +
                                "), off-diagonals (" + format_number(c.scale(0, 1), "%.6g") + ", " +
                                format_number(c.scale(0, 2), "%.6g") + ", " + format_number(c.scale(1, 2), "%.6g") + ")";
  c.describe += ", rotation " + rot_name + " = " + std::to_string(c.rotation_enum) +
                (c.external ? " (external)" : " (internal: the board's)");
  return c;
}

Eigen::Vector3d px4_uncorrect(const Px4MagCalibration& c, const Eigen::Vector3d& corrected) {
  return c.scale.lu().solve(c.rotation.transpose() * corrected) + c.offset;
}

}  // namespace ironcal::app
