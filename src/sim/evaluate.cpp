#include "sim/evaluate.hpp"

#include "ironcal/distortion.hpp"
#include "pipeline/given_attitude.hpp"
#include "util/errors.hpp"

#include <algorithm>
#include <cmath>

namespace ironcal::app {

double HeadingTest::worst_max_abs_deg() const {
  double w = 0;
  for (const TiltResult& t : tilts) w = std::max(w, t.max_abs_deg);
  return w;
}

HeadingTest heading_test(const Eigen::Matrix<double, 3, 4>& S_log, const SimTruth& truth,
                         const std::vector<double>& tilts_deg, int points, TiltAxis tilt_axis) {
  const Eigen::Matrix<double, 3, 4> S = calibration_in_simulator_axes(S_log, truth);
  HeadingTest out;
  const Eigen::Vector3d field = earth_field(truth.config.horizontal_field, deg2rad(truth.config.inclination_deg));
  const Eigen::Vector3d axis = tilt_axis == TiltAxis::X ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  for (double tilt : tilts_deg) {
    TiltResult tr;
    tr.tilt_deg = tilt;
    double sum = 0, sum_sq = 0;
    for (int i = 0; i < points; ++i) {
      const double heading = 2 * M_PI * i / points;
      const Eigen::Quaterniond q = heading_quat(heading) * Eigen::Quaterniond(Eigen::AngleAxisd(deg2rad(tilt), axis));
      const Eigen::Vector3d raw = distort<double>(truth.k, truth.b, q.conjugate() * field);
      const double e = rad2deg(heading_error<double>(q, compensate<double>(S, raw)));
      tr.errors_deg.push_back(e);
      tr.max_abs_deg = std::max(tr.max_abs_deg, std::abs(e));
      sum += e;
      sum_sq += e * e;
    }
    const double mean = sum / points;
    tr.rms_deg = std::sqrt(sum_sq / points);
    tr.std_deg = std::sqrt(std::max(0.0, sum_sq / points - mean * mean));
    out.tilts.push_back(tr);
  }
  return out;
}

GroundTruthEvaluation evaluate_against_ground_truth(const Eigen::Matrix<double, 3, 4>& S, const Log& log, std::size_t mag_stride) {
  if (log.truth.size() < 2) throw InputError(log.path + ": no ground-truth columns (gt_qw, gt_qx, gt_qy, gt_qz) to evaluate against");
  std::vector<double> err;  // of ground_truth_observations, one at a time
  err.reserve(log.mag.size() / std::max<std::size_t>(mag_stride, 1) + 1);
  for_each_given_attitude(log, log.truth, kGroundTruthMaxGap, log.has_moving_column,
                          [&](const Observation& o) { err.push_back(heading_error<double>(o.q_b2t, compensate<double>(S, o.m_raw))); }, mag_stride);
  if (err.empty()) throw InputError(log.path + ": no magnetometer sample has a ground-truth attitude");
  double s = 0, c = 0;
  for (double e : err) s += std::sin(e), c += std::cos(e);
  const double offset = std::atan2(s, c);
  GroundTruthEvaluation g;
  g.samples = static_cast<long>(err.size());
  g.offset_deg = rad2deg(offset);
  double sq = 0;
  for (double& e : err) {
    e = std::abs(rad2deg(wrap_pi(e - offset)));
    sq += e * e;
    g.max_deg = std::max(g.max_deg, e);
  }
  g.rms_deg = std::sqrt(sq / err.size());
  // The 95th percentile is the one element a full sort would put there: nth_element, in linear time.
  const auto p95 = err.begin() + static_cast<std::ptrdiff_t>(std::min(err.size() - 1, static_cast<size_t>(0.95 * err.size())));
  std::nth_element(err.begin(), p95, err.end());
  g.p95_deg = *p95;
  return g;
}

}  // namespace ironcal::app
