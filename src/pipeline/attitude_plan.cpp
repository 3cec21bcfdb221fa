// Any log → attitude chains: where the integration must stop (gaps, a saturated gyro), where each
// chain takes its tilt from (a rest, else gravity averaged over it), and the gyro bias (the static
// start, another rest, else the gyro–gravity fit). docs/logs.md, "Logs without a static start".
#include "io/text.hpp"
#include "pipeline/attitude.hpp"
#include "pipeline/gyro_gravity.hpp"
#include "util/errors.hpp"

#include <algorithm>
#include <cmath>

namespace ironcal::app {
namespace {

/// A chain shorter than this holds too little turn to fix its own heading: its samples are left out.
constexpr double kMinChainS = 2.0;
/// The prior on a bias that no rest measured, when the gravity fit cannot give one (rad/s).
constexpr double kUnmeasuredBiasSigma = 0.02;

struct Rest {
  size_t begin = 0, end = 0;  ///< IMU indices [begin, end)
  double t_first = 0, t_last = 0;
  double duration() const { return t_last - t_first; }
};

/// The detector tests deviations from the running mean, so a steady level turn passes it; a rest
/// also turns slower than this (above the zero-rate offset of a cheap MEMS gyro, ~3°/s).
constexpr double kMaxRestRate = 0.05;  // rad/s

/// Every rest of at least the detector's minimum duration, in time order: the detector of the
/// static start run again from where the previous run ended.
std::vector<Rest> find_rests(const Log& log, const AttitudeOptions& opt) {
  std::vector<Rest> out;
  for (size_t i = 0; i < log.imu.size();) {
    StaticDetectorState<double> st;
    size_t j = i;
    // A rest ends at an IMU gap: what happened in the gap is unknown.
    while (j < log.imu.size() && (j == i || log.imu[j].t - log.imu[j - 1].t <= opt.max_gap_s) &&
           static_detector_step(st, opt.static_detector, log.imu[j].t, log.imu[j].gyro, log.imu[j].accel))
      ++j;
    const bool slow = st.count > 0 && (st.gyro_sum / st.count).norm() < kMaxRestRate;
    if (static_duration(st) >= opt.static_detector.min_duration && slow) out.push_back({i, j, st.t_first, st.t_last});
    i = std::max(j, i + 1);
  }
  return out;
}

struct RestMeans {
  Eigen::Vector3d gyro = Eigen::Vector3d::Zero(), gyro_sigma = Eigen::Vector3d::Zero(), accel = Eigen::Vector3d::Zero();
  int samples = 0;
  double t_use = 0;  ///< end of the part averaged
};

/// Means of a rest without its last part (the detector ends a little after the motion starts).
RestMeans rest_means(const Log& log, const Rest& r, const AttitudeOptions& opt) {
  RestMeans m;
  m.t_use = r.t_last - std::min(opt.static_trim_s, 0.2 * r.duration());
  Eigen::Vector3d sq = Eigen::Vector3d::Zero();
  for (size_t k = r.begin; k < r.end && log.imu[k].t <= m.t_use; ++k) {
    m.gyro += log.imu[k].gyro;
    sq += log.imu[k].gyro.cwiseAbs2();
    m.accel += log.imu[k].accel;
    ++m.samples;
  }
  const double n = std::max(m.samples, 1);
  m.gyro /= n;
  m.accel /= n;
  m.gyro_sigma = ((sq / n - m.gyro.cwiseAbs2()).cwiseMax(0.0) / n).cwiseSqrt();
  return m;
}

/// The spans the gyro integration can cross, each ended by a gap or a saturated sample, and the
/// pieces too short to use.
struct CutChains {
  std::vector<AttitudeChain> chains;
  int dropped = 0;
  double dropped_s = 0;
};

CutChains cut_chains(const Log& log, const AttitudeOptions& opt) {
  CutChains out;
  auto close = [&](AttitudeChain c, double t_last, std::string why) {
    c.t_to = t_last;
    c.ends = std::move(why);
    if (c.t_to - c.t_from >= kMinChainS) out.chains.push_back(c);
    else out.dropped_s += c.t_to - c.t_from, ++out.dropped;
  };
  bool open = false;
  AttitudeChain cur;
  for (size_t i = 0; i < log.imu.size(); ++i) {
    const double t = log.imu[i].t;
    const bool bad = log.gyro_saturated_at(t);
    if (open && bad) {
      close(cur, log.imu[i - 1].t, printf_to_string("the gyro saturates at %.2f s", t));
      open = false;
    } else if (open && t - log.imu[i - 1].t > opt.max_gap_s) {
      close(cur, log.imu[i - 1].t,
            printf_to_string("an IMU gap of %.2f s at %.2f s", t - log.imu[i - 1].t, log.imu[i - 1].t));
      open = false;
    }
    if (!open && !bad) {
      cur = AttitudeChain{};
      cur.t_from = t;
      open = true;
    }
  }
  if (open) close(cur, log.imu.back().t, "");
  return out;
}

/// Where chain `c` takes its tilt: the static start when it holds it (the paper's alignment), else
/// its longest rest, else gravity over its quasi-static samples.
void anchor_chain(AttitudeChain& c, const Log& log, const std::vector<Rest>& rests, bool static_start,
                  const Eigen::Vector3d& bias, const AttitudeOptions& opt) {
  const Rest* best = nullptr;
  for (const Rest& r : rests)
    if (r.t_first >= c.t_from && r.t_last <= c.t_to && (!best || r.duration() > best->duration())) best = &r;
  if (static_start && rests.front().t_first >= c.t_from && rests.front().t_last <= c.t_to) best = &rests.front();
  if (best) {
    const RestMeans m = rest_means(log, *best, opt);
    c.anchored_at_rest = true;
    c.rest_specific_force = m.accel;
    c.t_anchor = best->t_first <= c.t_from ? c.t_from : 0.5 * (best->t_first + m.t_use);
    return;
  }
  double sum_t = 0;
  long n = 0;
  for (const ImuSample& s : log.imu)
    if (s.t >= c.t_from && s.t <= c.t_to && quasi_static(s, bias, opt)) sum_t += s.t, ++n;
  c.anchored_at_rest = false;
  c.t_anchor = n > 0 ? sum_t / static_cast<double>(n) : 0.5 * (c.t_from + c.t_to);
}

}  // namespace

Alignment plan_attitude(const Log& log, const AttitudeOptions& opt) {
  Alignment al;
  if (log.imu.empty()) return al;
  const std::vector<Rest> rests = find_rests(log, opt);
  CutChains cut = cut_chains(log, opt);
  al.chains = std::move(cut.chains);
  if (cut.dropped > 0)
    al.warnings.push_back(
        log.path + ": " + std::to_string(cut.dropped) +
        " piece(s) of the log between gaps or saturated gyro samples, " +
        printf_to_string("%.1f s in all, are shorter than %.0f s and not used", cut.dropped_s, kMinChainS));
  if (al.chains.empty())
    throw DegenerateData(log.path + ": no piece of the IMU stream of " + printf_to_string("%.0f s", kMinChainS) +
                         " or more between gaps and saturated gyro samples: log the IMU without gaps");
  const Rest* bias_rest = nullptr;
  for (const Rest& r : rests)
    if (!bias_rest || r.duration() > bias_rest->duration()) bias_rest = &r;
  al.static_start = !rests.empty() && rests.front().begin == 0;
  if (al.static_start) bias_rest = &rests.front();  // the paper's procedure: the rest it aligns on
  al.t_start = al.chains.front().t_from;
  al.t_static_end = al.t_start;
  if (bias_rest) {
    const RestMeans m = rest_means(log, *bias_rest, opt);
    al.bias_from_rest = true;
    al.gyro_bias = m.gyro;
    al.gyro_bias_sigma = m.gyro_sigma;
    al.mean_specific_force = m.accel;
    al.static_samples = m.samples;
    al.rest_from = bias_rest->t_first;
    al.rest_to = bias_rest->t_last;
    if (al.static_start) {
      al.t_start = bias_rest->t_first;
      al.t_static_end = bias_rest->t_last;
      al.q0 = align<double>(m.accel, 0.0, opt.forward_body);
    }
  } else {
    const BiasFit fit = fit_gyro_bias_to_gravity(log, opt);
    if (fit.ok) al.gyro_bias = fit.bias;
    al.gyro_bias_sigma = fit.ok ? fit.sigma : Eigen::Vector3d::Constant(kUnmeasuredBiasSigma);
    const std::string from =
        fit.ok ? printf_to_string("from how the gyro carries gravity over %.0f half-second windows (%.2f °/s)",
                                  fit.windows, rad2deg(fit.bias.norm()))
               : std::string("unmeasured (taken as zero)");
    al.warnings.push_back(log.path + ": no rest of " + printf_to_string("%.0f s", opt.static_detector.min_duration) +
                          " or more in the log: the gyro bias is " + from +
                          " and the tilt comes from gravity averaged over the motion; a few seconds still before the "
                          "first turn give the best calibration");
  }
  if (!al.static_start && bias_rest)
    al.warnings.push_back(log.path + ": no rest at the start: the gyro bias and the tilt come from the rest at " +
                          printf_to_string("%.1f–%.1f s", bias_rest->t_first, bias_rest->t_last));
  for (AttitudeChain& c : al.chains) anchor_chain(c, log, rests, al.static_start, al.gyro_bias, opt);
  if (al.chains.size() > 1) {
    std::string cuts;
    for (size_t k = 0; k + 1 < al.chains.size(); ++k) cuts += (k ? "; " : "") + al.chains[k].ends;
    al.warnings.push_back(log.path + ": the attitude is integrated in " + std::to_string(al.chains.size()) +
                          " pieces (" + cuts + "), each with its own heading");
  }
  return al;
}

}  // namespace ironcal::app
