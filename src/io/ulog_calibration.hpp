// The calibration PX4 applies to a magnetometer before vehicle_magnetometer publishes it, read
// from a ULog's parameters so that it can be taken off again: src/lib/sensor_calibration/
// Magnetometer.cpp (Correct, ParametersUpdate, set_rotation), the slot found by CAL_MAGn_ID.
#pragma once

#include "io/log.hpp"

#include <Eigen/Core>
#include <cstdint>
#include <string>

namespace ironcal::app {

struct Px4MagCalibration {
  int slot = -1;  ///< n of CAL_MAGn_*, -1 when no slot holds the device id
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();  ///< CAL_MAGn_XOFF.. (gauss)
  Eigen::Matrix3d scale = Eigen::Matrix3d::Identity();  ///< XSCALE.. on the diagonal, XODIAG.. off it
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();  ///< level adjustment × CAL_MAGn_ROT (or SENS_BOARD_ROT)
  int rotation_enum = 0;
  bool external = false;  ///< CAL_MAGn_ROT ≥ 0; internal sensors (ROT −1) follow SENS_BOARD_ROT
  bool power_compensated = false;  ///< CAL_MAG_COMP_TYP ≠ 0 with a non-zero CAL_MAGn_XCOMP..: not un-applied
  std::string describe;  ///< the parameters, for a note
};

/// The PX4 Rotation enum's matrix (src/lib/conversion/rotation.h rot_lookup: roll, pitch, yaw in
/// degrees, Dcm of the 3-2-1 Euler angles); false for a value outside the table.
bool px4_rotation(int rotation, Eigen::Matrix3d& out);

/// The calibration of the slot whose CAL_MAGn_ID is `device_id` (slot -1 and the identity when
/// none is). Throws InputError naming the parameter when a rotation is outside PX4's table or the
/// scale matrix is singular.
Px4MagCalibration px4_mag_calibration(const ParamMap& p, uint32_t device_id, const std::string& fname);

/// The sensor's own field from the corrected one: Correct is rotation · (scale · (raw − offset)),
/// so raw = scale⁻¹ · rotationᵀ · corrected + offset.
Eigen::Vector3d px4_uncorrect(const Px4MagCalibration& c, const Eigen::Vector3d& corrected);

}  // namespace ironcal::app
