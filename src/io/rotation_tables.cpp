#include "io/rotation_tables.hpp"

#include "io/ardupilot_compass.hpp"  // ardupilot_euler_matrix

#include <algorithm>
#include <cmath>
#include <limits>

namespace ironcal::app {

namespace {

constexpr double kDeg = 3.14159265358979323846 / 180;

// Entries 0..37 of both firmwares: the names of rotations.h, roll then pitch then yaw.
std::vector<FixedRotation> common_0_to_37() {
  return {{0, 0, 0, 0},      {1, 0, 0, 45},     {2, 0, 0, 90},     {3, 0, 0, 135},    {4, 0, 0, 180},
          {5, 0, 0, 225},    {6, 0, 0, 270},    {7, 0, 0, 315},    {8, 180, 0, 0},    {9, 180, 0, 45},
          {10, 180, 0, 90},  {11, 180, 0, 135}, {12, 0, 180, 0},   {13, 180, 0, 225}, {14, 180, 0, 270},
          {15, 180, 0, 315}, {16, 90, 0, 0},    {17, 90, 0, 45},   {18, 90, 0, 90},   {19, 90, 0, 135},
          {20, 270, 0, 0},   {21, 270, 0, 45},  {22, 270, 0, 90},  {23, 270, 0, 135}, {24, 0, 90, 0},
          {25, 0, 270, 0},   {26, 0, 180, 90},  {27, 0, 180, 270}, {28, 90, 90, 0},   {29, 180, 90, 0},
          {30, 270, 90, 0},  {31, 90, 180, 0},  {32, 270, 180, 0}, {33, 90, 270, 0},  {34, 180, 270, 0},
          {35, 270, 270, 0}, {36, 90, 180, 90}, {37, 90, 0, 270}};
}

}  // namespace

const std::vector<FixedRotation>& ardupilot_fixed_rotations() {
  static const std::vector<FixedRotation> t = [] {
    std::vector<FixedRotation> v = common_0_to_37();
    v.insert(v.end(), {{38, 90, 68.8, 293.3}, {39, 0, 315, 0}, {40, 90, 315, 0}, {41, 0, 7, 0}, {42, 45, 0, 0},
                       {43, 315, 0, 0}});
    return v;
  }();
  return t;
}

const std::vector<FixedRotation>& px4_fixed_rotations() {
  static const std::vector<FixedRotation> t = [] {
    std::vector<FixedRotation> v = common_0_to_37();
    v.insert(v.end(), {{38, 90, 68, 293}, {39, 0, 315, 0}, {40, 90, 315, 0}, {41, 270, 0, 180}});
    return v;
  }();
  return t;
}

Eigen::Matrix3d rotation_matrix(const FixedRotation& r) {
  return ardupilot_euler_matrix(r.roll_deg * kDeg, r.pitch_deg * kDeg, r.yaw_deg * kDeg);
}

const FixedRotation* find_rotation(const std::vector<FixedRotation>& table, int id) {
  const auto it = std::find_if(table.begin(), table.end(), [id](const FixedRotation& r) { return r.id == id; });
  return it == table.end() ? nullptr : &*it;
}

double rotation_angle_deg(const Eigen::Matrix3d& m) {
  return std::acos(std::clamp((m.trace() - 1) / 2, -1.0, 1.0)) / kDeg;
}

NearestRotation nearest_rotation(const std::vector<FixedRotation>& table, const Eigen::Matrix3d& m) {
  NearestRotation best;
  best.residual_deg = std::numeric_limits<double>::infinity();
  for (const FixedRotation& r : table) {
    const Eigen::Matrix3d e = rotation_matrix(r);
    const double a = rotation_angle_deg(m * e.transpose());
    if (a < best.residual_deg - 1e-9) best = {r.id, e, a};
  }
  return best;
}

}  // namespace ironcal::app
