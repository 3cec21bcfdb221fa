// A check of a reader's flight-controller attitude (Log::fc_attitude): the specific force it
// carries into the navigation frame, averaged over the IMU samples, points up with the length of g.
#pragma once

#include "io/log.hpp"

#include <Eigen/Core>

namespace ironcal::test {

inline Eigen::Vector3d mean_specific_force_in_navigation(const app::Log& log) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  size_t j = 0, n = 0;
  for (const app::ImuSample& s : log.imu) {
    while (j + 1 < log.fc_attitude.size() && log.fc_attitude[j + 1].t < s.t) ++j;
    if (j + 1 >= log.fc_attitude.size()) break;
    sum += log.fc_attitude[j].q_b2t * s.accel;
    ++n;
  }
  return n ? Eigen::Vector3d(sum / double(n)) : Eigen::Vector3d::Zero();
}

}  // namespace ironcal::test
