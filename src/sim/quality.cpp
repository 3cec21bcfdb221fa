#include "sim/quality.hpp"

#include "ironcal/distortion.hpp"
#include "ironcal/strapdown.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <deque>
#include <limits>
#include <optional>

namespace ironcal::app {

namespace {

size_t first_not_before(const std::vector<ImuSample>& imu, double t) {
  return std::lower_bound(imu.begin(), imu.end(), t, [](const ImuSample& s, double v) { return s.t < v; }) - imu.begin();
}

// nearest_imu given the first sample not before t (lower_bound's index).
size_t nearest_of(const std::vector<ImuSample>& imu, size_t first, double t) {
  if (first == 0) return 0;
  if (first == imu.size()) return imu.size() - 1;
  return (imu[first].t - t < t - imu[first - 1].t) ? first : first - 1;
}

// nearest_imu for a run of times that mostly increase, as a candidate window's ends do: on sorted
// IMU times (no step back, no NaN) and a time not before the last one asked, lower_bound's index
// is found by walking on from the last one, so a pass over the log costs one walk over the IMU
// samples instead of a binary search per magnetometer sample. Otherwise the binary search.
class NearestImu {
 public:
  NearestImu(const std::vector<ImuSample>& imu, bool sorted) : imu_(imu), sorted_(sorted) {}
  size_t operator()(double t) {
    if (sorted_ && t >= last_t_)
      while (first_ < imu_.size() && imu_[first_].t < t) ++first_;
    else
      first_ = first_not_before(imu_, t);
    last_t_ = t;
    return nearest_of(imu_, first_, t);
  }

 private:
  const std::vector<ImuSample>& imu_;
  bool sorted_;
  size_t first_ = 0;
  double last_t_ = std::numeric_limits<double>::quiet_NaN();  // NaN: the first time searches
};

bool times_increase(const std::vector<ImuSample>& imu) {
  for (size_t j = 1; j < imu.size(); ++j)
    if (!(imu[j].t >= imu[j - 1].t)) return false;
  return imu.empty() || !std::isnan(imu[0].t);
}

}  // namespace

size_t nearest_imu(const std::vector<ImuSample>& imu, double t) { return nearest_of(imu, first_not_before(imu, t), t); }

bool quasi_static(const ImuSample& s, const QualityParams& p) {
  return std::abs(s.accel.norm() - p.gravity) < p.accel_tolerance && s.gyro.norm() < p.gyro_static;
}

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

struct Moments {
  long n = 0;
  double sum = 0, sum_sq = 0;
  void add(double v) { ++n, sum += v, sum_sq += v * v; }
  double mean() const { return n ? sum / n : kNaN; }
  double sd() const { return n ? std::sqrt(std::max(0.0, sum_sq / n - mean() * mean())) : kNaN; }
  double rms() const { return n ? std::sqrt(sum_sq / n) : kNaN; }
};

// Attitude with the accelerometer's tilt whose heading puts the calibrated field due north.
Eigen::Quaterniond field_north_attitude(const Eigen::Vector3d& accel, const Eigen::Vector3d& m_cal) {
  const Eigen::Quaterniond level = align<double>(accel, 0.0);
  return heading_quat(-azimuth<double>(level * m_cal)) * level;
}

// Gyro-integrated attitude from IMU sample j0 to j1, or nothing when a gap exceeds the limit:
// strapdown_step from a fresh start, the straightforward reference (WindowScan::EveryWindow).
std::optional<Eigen::Quaterniond> integrate(const std::vector<ImuSample>& imu, size_t j0, size_t j1,
                                            const Eigen::Quaterniond& q0, double max_gap) {
  StrapdownState<double> s = strapdown_start<double>(imu[j0].t, q0, Eigen::Vector3d::Zero(), imu[j0].gyro);
  for (size_t j = j0 + 1; j <= j1; ++j) {
    if (imu[j].t - imu[j - 1].t > max_gap) return std::nullopt;
    strapdown_step<double>(s, imu[j].t, imu[j].gyro);
  }
  return s.q_b2t;
}

// The gyro turn over IMU samples (j0, j1] as a running product of strapdown_step's increments,
// slid forward with the windows, so that a window the gyros cannot have turned min_turn (or with
// an IMU gap) is refused in constant time instead of integrated. Restarted on the window's own
// samples when it moves back or after as many removals as it holds, so its rounding stays that of
// a few windows' products (under 1e-10 rad at 30 000 samples a window), far inside kScreenMargin.
// The increments over (j0, j1] are kept, each computed once, and the windows it does not refuse
// are integrated from them (turned): the same arithmetic as strapdown_step's attitude, so the
// same bits, without an exponential (sin, cos) per sample and window.
class TurnScreen {
 public:
  static constexpr double kScreenMargin = 1e-6;  // rad; closer to min_turn: integrated as before

  TurnScreen(const std::vector<ImuSample>& imu, double max_gap) : imu_(imu), max_gap_(max_gap) {}

  // True when window_error would find a gap or a turn below min_turn from j0 to j1 (j0 < j1).
  bool refuses(size_t j0, size_t j1, double min_turn) {
    if (j0 < from_ || j1 < to_ || j0 >= to_ || removed_ > to_ - from_) restart(j0);
    for (; to_ < j1; ++to_) {
      if (gap_at(to_ + 1)) last_gap_ = to_ + 1;
      unit(q_ = q_ * increment(to_ + 1));
    }
    for (; from_ < j0; ++from_, ++removed_) unit(q_ = increment(from_ + 1).conjugate() * q_);
    forget_before(j0 + 1);
    return last_gap_ > j0 || quat_log<double>(q_).norm() < min_turn - kScreenMargin;
  }

  // strapdown_step's attitude from q0 at sample j0 to sample j1, after refuses(j0, j1) was false
  // (so no gap): the product of the kept increments, normalized at each step as there.
  Eigen::Quaterniond turned(const Eigen::Quaterniond& q0, size_t j0, size_t j1) {
    Eigen::Quaterniond q = q0;
    for (size_t j = j0 + 1; j <= j1; ++j)
      if (imu_[j].t - imu_[j - 1].t > 0) q = (q * increment(j)).normalized();
    return q;
  }

 private:
  bool gap_at(size_t j) const { return imu_[j].t - imu_[j - 1].t > max_gap_; }

  // q back to unit length by one Newton step (it is off by rounding only): no square root and
  // division in the serial chain; the screen's refusals need kScreenMargin, not the last bit.
  static void unit(Eigen::Quaterniond& q) { q.coeffs() *= 1.5 - 0.5 * q.coeffs().squaredNorm(); }

  // strapdown_step from sample j − 1 to j with no bias: the mean rate's exponential.
  Eigen::Quaterniond exponential(size_t j) const {
    const double dt = imu_[j].t - imu_[j - 1].t;
    if (!(dt > 0)) return Eigen::Quaterniond::Identity();
    return quat_exp<double>(0.5 * (imu_[j].gyro + imu_[j - 1].gyro) * dt);
  }

  // exponential(j), kept for j in [first_, first_ + kept_.size()): the windows' samples.
  Eigen::Quaterniond increment(size_t j) {
    if (kept_.empty()) first_ = j;
    if (j < first_) return exponential(j);
    while (first_ + kept_.size() <= j) kept_.push_back(exponential(first_ + kept_.size()));
    return kept_[j - first_];
  }

  void forget_before(size_t j) {
    for (; first_ < j && !kept_.empty(); ++first_) kept_.pop_front();
  }

  void restart(size_t j0) {
    from_ = to_ = j0, removed_ = 0, last_gap_ = 0;
    q_.setIdentity();
    forget_before(j0 + 1);
  }

  const std::vector<ImuSample>& imu_;
  double max_gap_;
  size_t from_ = 0, to_ = 0, removed_ = 0;
  size_t last_gap_ = 0;  // the latest j in (from_ at the last restart, to_] after a gap; 0: none
  Eigen::Quaterniond q_ = Eigen::Quaterniond::Identity();
  std::deque<Eigen::Quaterniond> kept_;
  size_t first_ = 0;
};

// Heading inconsistency of one window (rad): start attitude from the accelerometer and the
// calibrated field (field due north), turned by the gyros to the end, its tilt replaced by the
// accelerometer's there (smallest rotation); the error is the azimuth of the calibrated field
// in that predicted attitude. NaN when the window does not qualify. `screen` (may be null)
// refuses in constant time the windows the integration would refuse.
double window_error(const Eigen::Matrix<double, 3, 4>& S, const Log& log, size_t i, size_t k, const QualityParams& p,
                    TurnScreen* screen, NearestImu& start, NearestImu& end) {
  const size_t j0 = start(log.mag[i].t), j1 = end(log.mag[k].t);
  if (j1 <= j0 || !quasi_static(log.imu[j0], p) || !quasi_static(log.imu[j1], p)) return kNaN;
  if (screen && screen->refuses(j0, j1, p.min_turn)) return kNaN;
  const Eigen::Quaterniond q0 = field_north_attitude(log.imu[j0].accel, compensate<double>(S, log.mag[i].mag));
  const std::optional<Eigen::Quaterniond> q1 =
      screen ? std::optional<Eigen::Quaterniond>(screen->turned(q0, j0, j1)) : integrate(log.imu, j0, j1, q0, p.max_imu_gap_s);
  if (!q1 || quat_log<double>(q0.conjugate() * *q1).norm() < p.min_turn) return kNaN;
  const Eigen::Vector3d up = *q1 * log.imu[j1].accel.normalized();
  const Eigen::Quaterniond q1_level = Eigen::Quaterniond::FromTwoVectors(up, Eigen::Vector3d::UnitZ()) * *q1;
  return wrap_pi(azimuth<double>(q1_level * compensate<double>(S, log.mag[k].mag)));
}

Moments heading_errors(const Eigen::Matrix<double, 3, 4>& S, const Log& log, const QualityParams& p, WindowScan scan,
                       bool walk) {
  Moments e;
  if (log.imu.size() < 2) return e;
  std::optional<TurnScreen> screen;
  if (scan == WindowScan::Screened) screen.emplace(log.imu, p.max_imu_gap_s);
  NearestImu start(log.imu, walk), end(log.imu, walk);
  double next_start = -std::numeric_limits<double>::infinity();
  const size_t step = std::max<size_t>(p.mag_stride, 1);
  size_t k = 0;
  for (size_t i = 0; i < log.mag.size(); i += step) {
    if (log.mag[i].t < next_start) continue;
    while (k < log.mag.size() && log.mag[k].t < log.mag[i].t + p.window_s) k += step;
    if (k >= log.mag.size()) break;
    if (log.mag[k].t - log.mag[i].t > p.window_s + p.max_imu_gap_s) continue;  // magnetometer gap
    const double err = window_error(S, log, i, k, p, screen ? &*screen : nullptr, start, end);
    if (std::isnan(err)) continue;
    e.add(err);
    next_start = log.mag[i].t + p.window_step_s;
  }
  return e;
}

}  // namespace

LogQuality evaluate_log_quality(const Eigen::Matrix<double, 3, 4>& S, const Log& log, const QualityParams& p, WindowScan scan) {
  Moments field, dip;
  const size_t step = std::max<size_t>(p.mag_stride, 1);
  const bool walk = scan == WindowScan::Screened && times_increase(log.imu);  // the reference searches
  NearestImu nearest(log.imu, walk);
  for (size_t i = 0; i < log.mag.size(); i += step) {
    const MagSample& m = log.mag[i];
    const Eigen::Vector3d cal = compensate<double>(S, m.mag);
    field.add(cal.norm());
    if (log.imu.empty()) continue;
    const ImuSample& s = log.imu[nearest(m.t)];
    if (!quasi_static(s, p) || cal.norm() == 0) continue;
    dip.add(std::asin(std::clamp(-cal.normalized().dot(s.accel.normalized()), -1.0, 1.0)));  // up = specific force
  }
  const Moments heading = heading_errors(S, log, p, scan, walk);
  LogQuality q;
  q.samples = field.n;
  q.field_mean = field.mean();
  q.field_spread = field.sd() / field.mean();
  q.dip_samples = dip.n;
  q.dip_mean = dip.mean();
  q.dip_std = dip.sd();
  q.heading_windows = heading.n;
  q.heading_rms = heading.rms();
  return q;
}

namespace {

double finite_or_inf(double v) { return std::isnan(v) ? std::numeric_limits<double>::infinity() : v; }

// Index of the lowest score and of the runner-up (−1 when there is none).
std::pair<int, int> best_two(const std::vector<std::pair<std::string, LogQuality>>& rows, double LogQuality::*field) {
  int best = -1, next = -1;
  for (int i = 0; i < static_cast<int>(rows.size()); ++i) {
    const double v = finite_or_inf(rows[i].second.*field);
    if (best < 0 || v < finite_or_inf(rows[best].second.*field)) next = best, best = i;
    else if (next < 0 || v < finite_or_inf(rows[next].second.*field)) next = i;
  }
  return {best, next};
}

}  // namespace

Verdict favoured_method(const std::vector<std::pair<std::string, LogQuality>>& rows, double trusted_heading) {
  Verdict v;
  if (rows.empty()) return v;
  const auto [hb, hn] = best_two(rows, &LogQuality::heading_rms);
  char line[400];
  if (rows[hb].second.heading_rms < trusted_heading) {
    v.index = hb;
    std::snprintf(line, sizeof line, "lowest heading inconsistency with the gyros, %.2f° RMS over %ld windows", rad2deg(rows[hb].second.heading_rms),
                  rows[hb].second.heading_windows);
    v.reason = line;
    if (hn >= 0) {
      std::snprintf(line, sizeof line, " (next: %s %.2f°)", rows[hn].first.c_str(), rad2deg(rows[hn].second.heading_rms));
      v.reason += line;
    }
    std::snprintf(line, sizeof line, "; |m| spread %.2f%%", 100 * rows[hb].second.field_spread);
    v.reason += line;
    return v;
  }
  const auto [fb, fn] = best_two(rows, &LogQuality::field_spread);
  v.index = fb;
  std::snprintf(line, sizeof line, "lowest |m| spread, %.2f%%", 100 * rows[fb].second.field_spread);
  v.reason = line;
  if (fn >= 0) {
    std::snprintf(line, sizeof line, " (next: %s %.2f%%)", rows[fn].first.c_str(), 100 * rows[fn].second.field_spread);
    v.reason += line;
  }
  if (std::isnan(rows[hb].second.heading_rms))
    return v.reason += "; no window to check the heading against the gyros", v;
  std::snprintf(line, sizeof line, "; the heading check is not used: no method follows the gyros within %.0f° (best %.2f°): "
                "check --gyro-axes and --mag-axes", rad2deg(trusted_heading), rad2deg(rows[hb].second.heading_rms));
  v.reason += line;
  return v;
}

}  // namespace ironcal::app

namespace ironcal::app {

std::string quality_header() { return "  |m|sprd%  dipstd  hdg-gyro  windows  predicted 0/30/60"; }

std::string format_quality(const LogQuality& q, const HeadingPrediction& pred) {
  char line[200];
  std::snprintf(line, sizeof line, "  %8.3f  %6.3f  %8.3f  %7ld  ", 100 * q.field_spread, rad2deg(q.dip_std),
                rad2deg(q.heading_rms), q.heading_windows);
  std::string out = line;
  if (!pred.available) return out + "n/a";
  std::snprintf(line, sizeof line, "%.3f/%.3f/%.3f", pred.rms_deg[0], pred.rms_deg[1], pred.rms_deg[2]);
  return out + line;
}

nlohmann::json quality_json(const LogQuality& q, const HeadingPrediction& pred) {
  auto num = [](double v) { return std::isnan(v) ? nlohmann::json() : nlohmann::json(v); };
  nlohmann::json j = {{"field_spread_pct", num(100 * q.field_spread)}, {"field_mean", num(q.field_mean)},
                      {"dip_mean_deg", num(rad2deg(q.dip_mean))}, {"dip_std_deg", num(rad2deg(q.dip_std))},
                      {"dip_samples", q.dip_samples}, {"heading_gyro_rms_deg", num(rad2deg(q.heading_rms))},
                      {"heading_windows", q.heading_windows}};
  j["predicted_heading_error_deg"] = nullptr;
  if (pred.available)
    for (int t = 0; t < 3; ++t) j["predicted_heading_error_deg"][std::to_string(static_cast<int>(pred.tilt_deg[t]))] = pred.rms_deg[t];
  return j;
}

}  // namespace ironcal::app
