// A simulated log as a vehicle records it. The simulator's body frame is the paper's (x right,
// y forward, z up); PX4's (msg/SensorCombined.msg: "FRD body frame") and ArduPilot's are FRD
// (x forward, y right, z down). A ULog or DataFlash file of a simulation is written in FRD, and
// its truth records that (SimTruth::log_axes), so that `evaluate --truth` maps a calibration of
// the file back to the simulator's axes.
#pragma once

#include "io/dataflash_write.hpp"
#include "io/log.hpp"
#include "sim/simulate.hpp"

#include <Eigen/Core>
#include <string>
#include <vector>

namespace ironcal::app {

/// R with v_frd = R·v_sim: forward = sim y, right = sim x, down = −sim z (a proper rotation).
Eigen::Matrix3d sim_to_frd();

/// The log with every body-frame vector rotated, v' = R·v (gyro, accelerometer, magnetometer),
/// and the ground-truth attitude of the new body axes, q' = q·Rᵀ. The accelerometer stays
/// specific force: at rest level an FRD log reads z ≈ −9.81 m/s², as PX4 and ArduPilot log it.
Log rotate_body_axes(Log log, const Eigen::Matrix3d& R_old2new);

/// A second compass beside the log's: each magnetometer sample m as A·m + b (another affine
/// distortion of the same field, in the log's unit and axes), for the several-compass paths
/// (DataflashWriteOptions::extra_mags, UlogWriteOptions::extra_magnetometers).
std::vector<MagSample> second_compass(const Log& log, const Eigen::Matrix3d& A, const Eigen::Vector3d& b);

enum class SimFormat { Csv, Ulog, Dataflash };

struct SimulatedFile {
  std::string bytes;
  SimTruth truth;  ///< with log_axes and log_units_per_gauss of the file
};

/// How the vehicle's compasses are mounted and configured (ArduPilot and PX4 files only).
struct VehicleCompasses {
  /// Further compasses (MAG instance / sensor_mag multi_id 1, 2): their raw field in the
  /// simulator's axes and unit, at the same motion (simulate() of another seed).
  std::vector<std::vector<MagSample>> extra_mags;
  /// Per compass: the orientation it is mounted with, as the firmware's setting (ArduPilot
  /// COMPASS_ORIENTn, a rotations.h value; PX4 CAL_MAGn_ROT). The firmware turns the sensor's
  /// field by it: ArduPilot logs MAG after that (the logged field stays the body's), PX4 logs
  /// sensor_mag before it (the sensor's own field, rotation.h matrixᵀ times the body's).
  std::vector<int> orientations;
  /// Per compass: ArduPilot COMPASS_EXTERNALn (0 internal: AHRS_ORIENTATION applies instead);
  /// PX4 internal writes CAL_MAGn_ROT = -1 and SENS_BOARD_ROT turns it. Default 1.
  std::vector<int> external;
  int board_orientation = 0;  ///< ArduPilot AHRS_ORIENTATION / PX4 SENS_BOARD_ROT
};

/// A simulation's log (simulate()) as a file: the log CSV as simulated; a ULog in FRD; a
/// DataFlash log in FRD and milligauss, `dataflash` giving, say, the prior calibration the
/// firmware applies before logging MAG (DataflashWriteOptions::compass_cals, in FRD mGauss).
SimulatedFile write_simulated(const Log& log, SimTruth truth, SimFormat format, const DataflashWriteOptions& dataflash = {},
                              const VehicleCompasses& compasses = {});

}  // namespace ironcal::app
