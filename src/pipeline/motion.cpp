#include "pipeline/motion.hpp"

#include "ironcal/refine_solver.hpp"

#include "ironcal/conventions.hpp"
#include "util/errors.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <utility>

namespace ironcal::app {

MotionSummary summarize_motion(const std::vector<Observation>& obs) {
  MotionSummary m;
  if (obs.empty()) return m;
  const Eigen::Vector3d up0 = obs.front().q_b2t.conjugate() * Eigen::Vector3d::UnitZ();
  for (size_t i = 1; i < obs.size(); ++i) {
    if (obs[i].chain != obs[i - 1].chain) continue;  // the heading jumps between attitude chains
    const Eigen::Quaterniond dq = obs[i].q_b2t * obs[i - 1].q_b2t.conjugate();  // nav-frame increment
    const double dyaw = std::abs(quat_log<double>(dq).z());
    const Eigen::Vector3d up = obs[i].q_b2t.conjugate() * Eigen::Vector3d::UnitZ();
    const double tilt = rad2deg(std::acos(std::clamp(up.dot(up0), -1.0, 1.0)));
    m.heading_swept_deg += rad2deg(dyaw);
    m.max_tilt_deg = std::max(m.max_tilt_deg, tilt);
    if (tilt > 10) m.tilted_turn_deg += rad2deg(dyaw);
  }
  return m;
}

std::string describe_missing_motion(const std::vector<Observation>& obs) {
  const MotionSummary m = summarize_motion(obs);
  char msg[400];
  if (m.heading_swept_deg < 90 && m.max_tilt_deg < 10) {
    std::snprintf(msg, sizeof msg,
                  "no rotation (%.0f° of turn, %.0f° of tilt): turn the device one full turn level, then tilt "
                  "it about 30° and turn once more",
                  m.heading_swept_deg, m.max_tilt_deg);
  } else if (m.max_tilt_deg < 10) {
    std::snprintf(msg, sizeof msg,
                  "rotation without tilt (largest tilt %.1f°): the vertical axis is unobservable: tilt about "
                  "30° and turn once more",
                  m.max_tilt_deg);
  } else if (m.heading_swept_deg < 180) {
    std::snprintf(msg, sizeof msg,
                  "too little of a turn (%.0f° in all): turn one full turn level and one full turn tilted "
                  "about 30°",
                  m.heading_swept_deg);
  } else if (m.tilted_turn_deg < 90) {
    std::snprintf(msg, sizeof msg,
                  "the device was tilted (%.0f°) but hardly turned while tilted (%.0f°): turn once more "
                  "while tilted about 30°",
                  m.max_tilt_deg, m.tilted_turn_deg);
  } else {
    return "";
  }
  return msg;
}

void require_calibration_motion(const std::string& path, const std::vector<Observation>& obs, bool prior,
                                bool inclination_known) {
  if (obs.size() < 50) {
    char msg[200];
    std::snprintf(msg, sizeof msg, "%s: only %zu magnetometer samples inside the integrated attitude stream "
                  "(50 needed): record the whole procedure", path.c_str(), obs.size());
    throw DegenerateData(msg);
  }
  if (prior && inclination_known) return;
  const std::string missing = describe_missing_motion(obs);
  // Without tilt a wrong vertical offset or scale of the prior moves only the inclination
  // (docs/logs.md): the model's inclination is what checks it.
  if (!missing.empty())
    throw DegenerateData(path + ": " + missing +
                         (prior ? "; the log's calibration (the prior) cannot stand in for it without the field's "
                                  "inclination, which checks its vertical axis: --location, or GNSS fixes in the log, "
                                  "give the World Magnetic Model's"
                                : ""));
}

namespace {

/// Per-axis noise (log units) from the steps between consecutive readings in [from, to],
/// robustly (a step in the rest, a magnet moved, or a slow drift do not count); NaN under 10.
double step_noise(const Log& log, double from, double to) {
  auto first = std::lower_bound(log.mag.begin(), log.mag.end(), from, [](const MagSample& s, double t) { return s.t < t; });
  std::vector<double> steps;
  for (auto it = first; it != log.mag.end() && it + 1 != log.mag.end() && (it + 1)->t <= to; ++it)
    steps.push_back((it[1].mag - it[0].mag).squaredNorm());
  if (steps.size() < 10) return NAN;
  return std::sqrt(robust_axis_variance(std::move(steps)) / 2);  // a step has twice a reading's variance
}

}  // namespace

void require_magnetometer_follows(const Log& log, const Alignment& al, const std::vector<Observation>& obs) {
  // The spread of a rotating field is about its horizontal magnitude; real noise is ~1 % of it.
  constexpr double kMinSpreadToNoise = 5;
  // Without a rest, all steps: the motion overstates the noise, but a turning magnetometer's
  // steps stay far below its spread (BROAD-like logs: ~50×).
  const bool rest = al.rest_to > al.rest_from;
  const double axis_noise = rest ? step_noise(log, al.rest_from, al.rest_to) : step_noise(log, -INFINITY, INFINITY);
  if (!std::isfinite(axis_noise) || obs.size() < 10) return;
  const double noise = std::sqrt(3.0) * axis_noise;  // of the 3-vector
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  double sum_sq = 0;
  for (const Observation& o : obs) sum += o.m_raw, sum_sq += o.m_raw.squaredNorm();
  const double n = static_cast<double>(obs.size());
  const double spread = std::sqrt(std::max(0.0, sum_sq / n - (sum / n).squaredNorm()));
  if (!(spread < kMinSpreadToNoise * noise)) return;  // readings quantised to 0 steps: noise ~0, passes
  char msg[400];
  std::snprintf(msg, sizeof msg,
                "%s: the magnetometer readings do not follow the rotation the gyros measured (their spread %.3g is "
                "%.1f× their noise at rest %.3g): a stuck or unconnected magnetometer, or the wrong columns: check "
                "the mx, my, mz columns and their axis map",
                log.path.c_str(), spread, spread / noise, noise);
  throw DegenerateData(msg);
}

double magnetometer_noise_at_rest(const Log& log, const Alignment& al) {
  return al.rest_to > al.rest_from ? step_noise(log, al.rest_from, al.rest_to) : NAN;
}

double robust_axis_variance(std::vector<double> squared_norms) {
  return ironcal::robust_axis_variance(Span<double>{squared_norms.data(), squared_norms.size()});
}

double model_residual_rms(const std::vector<Observation>& obs, const Eigen::Matrix<double, 3, 4>& S,
                          double heading0, double inclination, double m0) {
  const Eigen::Matrix3d Rpsi = heading_rotation(heading0);
  const Eigen::Vector3d field = earth_field(m0, inclination);
  double sum = 0;
  for (const Observation& o : obs) {
    const Eigen::Vector3d r = Rpsi * (o.q_b2t * (S.col(0) + S.rightCols<3>() * o.m_raw)) - field;
    sum += r.squaredNorm();
  }
  return obs.empty() ? 0.0 : std::sqrt(sum / (3.0 * obs.size()));
}

}  // namespace ironcal::app
