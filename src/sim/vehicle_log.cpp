#include "sim/vehicle_log.hpp"

#include "io/log_csv.hpp"
#include "io/rotation_tables.hpp"
#include "io/ulog_write.hpp"
#include "util/errors.hpp"

#include <Eigen/Geometry>

namespace ironcal::app {

Eigen::Matrix3d sim_to_frd() {
  Eigen::Matrix3d R;
  R << 0, 1, 0,  //
      1, 0, 0,   //
      0, 0, -1;
  return R;
}

Log rotate_body_axes(Log log, const Eigen::Matrix3d& R) {
  for (ImuSample& s : log.imu) {
    s.gyro = R * s.gyro;
    s.accel = R * s.accel;
  }
  for (MagSample& s : log.mag) s.mag = R * s.mag;
  const Eigen::Quaterniond q_new2old(Eigen::Matrix3d(R.transpose()));
  for (TruthSample& s : log.truth) s.q_b2t = (s.q_b2t * q_new2old).normalized();
  for (TruthSample& s : log.fc_attitude) s.q_b2t = (s.q_b2t * q_new2old).normalized();
  return log;
}

std::vector<MagSample> second_compass(const Log& log, const Eigen::Matrix3d& A, const Eigen::Vector3d& b) {
  std::vector<MagSample> out = log.mag;
  for (MagSample& m : out) m.mag = A * m.mag + b;
  return out;
}

namespace {

int at_or(const std::vector<int>& v, size_t i, int fallback) { return i < v.size() ? v[i] : fallback; }

std::vector<MagSample> rotated(std::vector<MagSample> m, const Eigen::Matrix3d& R) {
  for (MagSample& s : m) s.mag = R * s.mag;
  return m;
}

/// PX4's Rot of compass i (calibration::Magnetometer: CAL_MAGn_ROT external, SENS_BOARD_ROT internal).
Eigen::Matrix3d px4_rot(const VehicleCompasses& c, size_t i) {
  const int id = at_or(c.external, i, 1) ? at_or(c.orientations, i, 0) : c.board_orientation;
  const FixedRotation* r = find_rotation(px4_fixed_rotations(), id);
  if (!r) throw InputError("PX4 rotation " + std::to_string(id) + ": expected 0 to 41");
  return rotation_matrix(*r);
}

}  // namespace

SimulatedFile write_simulated(const Log& log, SimTruth truth, SimFormat format, const DataflashWriteOptions& dataflash,
                              const VehicleCompasses& compasses) {
  if (format == SimFormat::Csv) {  // the paper's CSV, whose header says no unit
    Log unitless = log;
    unitless.field_units = "log";
    return {format_log_csv(unitless), truth};
  }
  Log frd = rotate_body_axes(log, sim_to_frd());
  truth.log_axes = sim_to_frd();
  const size_t n = 1 + compasses.extra_mags.size();
  if (format == SimFormat::Ulog) {
    UlogWriteOptions u;
    frd.mag = rotated(frd.mag, px4_rot(compasses, 0).transpose());  // sensor_mag: before Magnetometer::Correct rotates it
    for (size_t i = 1; i < n; ++i)
      u.extra_magnetometers.push_back({u.mag_device_id + 0x100 * static_cast<uint32_t>(i),
                                       rotated(compasses.extra_mags[i - 1], px4_rot(compasses, i).transpose() * sim_to_frd())});
    for (size_t i = 0; i < n; ++i)
      u.int_parameters["CAL_MAG" + std::to_string(i) + "_ROT"] = at_or(compasses.external, i, 1) ? at_or(compasses.orientations, i, 0) : -1;
    u.int_parameters["SENS_BOARD_ROT"] = compasses.board_orientation;
    return {format_ulog(frd, u), truth};
  }
  truth.log_units_per_gauss = 1000;  // MAG: milligauss
  DataflashWriteOptions d = dataflash;
  for (const auto& m : compasses.extra_mags) d.extra_mags.push_back(rotated(m, sim_to_frd()));
  ParamMap p{{"AHRS_ORIENTATION", compasses.board_orientation}};
  for (size_t i = 0; i < n; ++i) {
    const int slot = static_cast<int>(i);
    p[ardupilot_compass_param("ORIENT", slot, "")] = at_or(compasses.orientations, i, 0);
    p[slot == 0 ? std::string("COMPASS_EXTERNAL") : "COMPASS_EXTERN" + std::to_string(slot + 1)] = at_or(compasses.external, i, 1);
    p[ardupilot_compass_param("DEV_ID", slot, "")] = 97539 + 256 * slot;
  }
  for (const auto& [k, v] : dataflash.parameters) p[k] = v;  // the caller's win
  d.parameters = p;
  return {format_dataflash(frd, d), truth};
}

}  // namespace ironcal::app
