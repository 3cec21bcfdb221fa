#include "sim/vehicle_log.hpp"

#include "io/log_csv.hpp"
#include "io/ulog_write.hpp"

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
  return log;
}

std::vector<MagSample> second_compass(const Log& log, const Eigen::Matrix3d& A, const Eigen::Vector3d& b) {
  std::vector<MagSample> out = log.mag;
  for (MagSample& m : out) m.mag = A * m.mag + b;
  return out;
}

SimulatedFile write_simulated(const Log& log, SimTruth truth, SimFormat format, const DataflashWriteOptions& dataflash) {
  if (format == SimFormat::Csv) {  // the paper's CSV, whose header says no unit
    Log unitless = log;
    unitless.field_units = "log";
    return {format_log_csv(unitless), truth};
  }
  const Log frd = rotate_body_axes(log, sim_to_frd());
  truth.log_axes = sim_to_frd();
  if (format == SimFormat::Ulog) return {format_ulog(frd, UlogWriteOptions{}), truth};
  truth.log_units_per_gauss = 1000;  // MAG: milligauss
  return {format_dataflash(frd, dataflash), truth};
}

}  // namespace ironcal::app
