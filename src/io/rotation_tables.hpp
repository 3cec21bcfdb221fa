// The fixed sensor orientations of ArduPilot and PX4 (COMPASS_ORIENT, AHRS_ORIENTATION;
// CAL_MAGn_ROT, SENS_BOARD_ROT), each as the roll, pitch and yaw (degrees) the firmware's matrix
// is built from, v_body = Rz(yaw)·Ry(pitch)·Rx(roll)·v_sensor (ardupilot_euler_matrix):
// - ArduPilot libraries/AP_Math/rotations.h, enum Rotation 0..43 (each name gives its angles;
//   vector3.cpp Vector3<T>::rotate writes each out by hand; 38 is from_euler(90, 68.8, 293.3),
//   whose matrix vector3.cpp lists). 101/102 are the custom rotations (AP_CustomRotations).
// - PX4 src/lib/conversion/rotation.h, rot_lookup 0..41 (integer degrees; rotation.cpp
//   get_rot_matrix = Dcmf(Eulerf(roll, pitch, yaw)), the same 3-2-1 product). The numbering
//   is the one aligned with MAV_SENSOR_ORIENTATION (PX4 v1.12 and later).
#pragma once

#include <Eigen/Core>

#include <vector>

namespace ironcal::app {

struct FixedRotation {
  int id = 0;
  double roll_deg = 0, pitch_deg = 0, yaw_deg = 0;
};

const std::vector<FixedRotation>& ardupilot_fixed_rotations();
const std::vector<FixedRotation>& px4_fixed_rotations();

/// Rz(yaw)·Ry(pitch)·Rx(roll) of the entry.
Eigen::Matrix3d rotation_matrix(const FixedRotation& r);
/// The entry `id` of `table`; nullptr when the table has none.
const FixedRotation* find_rotation(const std::vector<FixedRotation>& table, int id);

/// Angle (degrees) of a rotation matrix.
double rotation_angle_deg(const Eigen::Matrix3d& m);

struct NearestRotation {
  int id = 0;
  Eigen::Matrix3d matrix = Eigen::Matrix3d::Identity();
  double residual_deg = 0;  ///< angle of m·matrixᵀ
};
/// The entry of `table` closest to the rotation m (smallest angle of m·Eᵀ).
NearestRotation nearest_rotation(const std::vector<FixedRotation>& table, const Eigen::Matrix3d& m);

}  // namespace ironcal::app
