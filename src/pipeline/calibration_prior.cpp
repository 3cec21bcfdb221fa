#include "pipeline/calibration_prior.hpp"

#include "io/ardupilot_compass.hpp"
#include "io/ulog_calibration.hpp"
#include "ironcal/distortion.hpp"

#include <algorithm>
#include <cmath>

namespace ironcal::app {
namespace {

/// The axis map the reader applied (m_log = M·m_firmware), as a matrix.
Eigen::Matrix3d axis_matrix(const AxisMap& a) {
  Eigen::Matrix3d m = Eigen::Matrix3d::Zero();
  for (int i = 0; i < 3; ++i) m(i, a.source[i]) = a.sign[i];
  return m;
}

/// [A·offset | A], then in the log's axes.
Eigen::Matrix<double, 3, 4> s_of(const Eigen::Matrix3d& a, const Eigen::Vector3d& offset, const AxisMap& axes) {
  const Eigen::Matrix3d m = axis_matrix(axes);
  Eigen::Matrix<double, 3, 4> s;
  s.col(0) = m * a * offset;
  s.rightCols<3>() = m * a * m.transpose();
  return s;
}

std::optional<CalibrationPrior> ardupilot_prior(const Log& log) {
  const int slot = ardupilot_state_index(log.parameters, std::max(0, log.mag_instance));
  if (!log.parameters.count(ardupilot_compass_param("OFS", slot, "X"))) return std::nullopt;
  const ArduPilotCompass c = ardupilot_compass(log.parameters, slot);
  if (c.offsets.isZero(0) && !has_soft_iron(c)) return std::nullopt;
  const std::string n = slot ? std::to_string(slot + 1) : "";
  return CalibrationPrior{"ArduPilot COMPASS_OFS" + n + "/DIA" + n + "/ODI" + n + "/SCALE" + n,
                          s_of(c.iron * c.scale, c.offsets, log.reading.mag_axes)};
}

std::optional<CalibrationPrior> px4_prior(const Log& log) {
  if (log.source.find("vehicle_magnetometer") == std::string::npos || !log.mag_device_id) return std::nullopt;
  const Px4MagCalibration c = px4_mag_calibration(log.parameters, *log.mag_device_id, log.path);
  if (c.slot < 0 || (c.offset.isZero(0) && c.scale.isIdentity(0))) return std::nullopt;
  const std::string n = "CAL_MAG" + std::to_string(c.slot);
  return CalibrationPrior{"PX4 " + n + "_*OFF/*SCALE/*ODIAG/ROT",
                          s_of(c.rotation * c.scale, -c.offset, log.reading.mag_axes)};
}

}  // namespace

std::optional<CalibrationPrior> calibration_prior(const Log& log) {
  if (log.firmware == "ardupilot") return ardupilot_prior(log);
  if (log.firmware == "px4") return px4_prior(log);
  return std::nullopt;
}

RefinePriors<double> with_calibration_prior(RefinePriors<double> pr, const CalibrationPrior& prior,
                                            const std::vector<Observation>& obs) {
  double raw = 0, corrected = 0;
  for (const Observation& o : obs) {
    raw += o.m_raw.norm();
    corrected += (prior.S.col(0) + prior.S.rightCols<3>() * o.m_raw).norm();
  }
  const double field = raw / std::max<double>(1, obs.size());
  const Eigen::Matrix<double, 3, 4> S = corrected > 0 ? Eigen::Matrix<double, 3, 4>(prior.S * (raw / corrected)) : prior.S;
  const double scale = S.rightCols<3>().diagonal().cwiseAbs().maxCoeff();
  pr.has_s = true;
  pr.s = s_to_state<double>(S);
  for (int i = 0; i < 12; ++i) {
    const int row = i / 4, col = i % 4;
    pr.s_sigma(i) = col == 0 ? kPriorOffsetSigma * field
                             : (col - 1 == row ? kPriorDiagonalSigma : kPriorOffDiagonalSigma) * scale;
  }
  return pr;
}

GlobalInitResult<double> prior_start(const std::vector<Observation>& obs, const Eigen::Matrix<double, 3, 4>& S) {
  Eigen::Vector3d n = Eigen::Vector3d::Zero();
  for (const Observation& o : obs) n += o.q_b2t * compensate(S, o.m_raw);
  n /= std::max<double>(1, obs.size());
  GlobalInitResult<double> gi;
  const double h = std::hypot(n.x(), n.y());
  if (!(h > 0)) return gi;
  gi.ok = true;
  gi.S = S / h;
  gi.heading0 = std::atan2(-n.x(), n.y());
  gi.tan_incl = -n.z() / h;
  return gi;
}

const char* s_coefficient_name(int i) {
  static const char* const names[12] = {"offset_x", "k_xx", "k_xy", "k_xz", "offset_y", "k_yx",
                                        "k_yy",     "k_yz", "offset_z", "k_zx", "k_zy", "k_zz"};
  return names[i];
}

}  // namespace ironcal::app
