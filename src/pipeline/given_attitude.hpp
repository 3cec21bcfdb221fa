// given_attitude_observations (attitude.hpp) one observation at a time, for the evaluations that
// need each once and not the vector (144 bytes a sample: 164 MB for a 1.14 M-sample log).
#pragma once

#include "pipeline/attitude.hpp"

#include <functional>

namespace ironcal::app {

/// s; the gap over which ground_truth_observations loses the attitude.
constexpr double kGroundTruthMaxGap = 0.1;

/// Every observation given_attitude_observations returns, in the log's order, passed to `each`;
/// of every `mag_stride`-th magnetometer sample only (by its index in the log), as a thinned
/// calibration uses them (AttitudeOptions::mag_stride).
void for_each_given_attitude(const Log& log, const std::vector<TruthSample>& attitude, double max_gap_s, bool moving_only,
                             const std::function<void(const Observation&)>& each, std::size_t mag_stride = 1);

}  // namespace ironcal::app
