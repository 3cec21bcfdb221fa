#include "pipeline/log_info.hpp"

#include "io/log_csv.hpp"
#include "io/text.hpp"
#include "ironcal/conventions.hpp"
#include "pipeline/attitude_choice.hpp"
#include "pipeline/chains.hpp"
#include "pipeline/motion.hpp"
#include "util/errors.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <sstream>

namespace ironcal::app {
namespace {

template <typename Sample>
StreamInfo stream_of(const std::string& name, const std::string& units, const std::vector<Sample>& samples) {
  StreamInfo s;
  s.name = name;
  s.units = units;
  s.samples = static_cast<long>(samples.size());
  if (samples.empty()) return s;
  s.from = samples.front().t;
  s.to = samples.back().t;
  std::vector<double> t;
  t.reserve(samples.size());
  for (const Sample& x : samples) t.push_back(x.t);
  for (size_t i = 1; i < t.size(); ++i) s.max_gap_s = std::max(s.max_gap_s, t[i] - t[i - 1]);
  s.rate_hz = stream_rate(t).hz;  // within the pieces between gaps: a stop does not lower it
  return s;
}

/// A refusal of a slow magnetometer's log ends as calibrate's does (calibrate.cpp).
std::string with_rate_advice(const Log& log, const std::string& refusal) {
  return log.slow_magnetometer.empty() ? refusal : refusal + "; " + log.slow_magnetometer;
}

}  // namespace

LogInfo describe_log(const Log& log, const AttitudeOptions& opt) {
  LogInfo info;
  info.path = log.path;
  info.streams.push_back(stream_of("imu (gyro + accelerometer)", "rad/s, m/s² specific force", log.imu));
  info.streams.push_back(stream_of("magnetometer", log.field_units == "log" ? "log units" : log.field_units, log.mag));
  if (!log.truth.empty()) info.streams.push_back(stream_of("ground truth (gt_q*)", "body→navigation quaternion", log.truth));
  info.gyro_saturated = log.gyro_saturated;
  info.warnings = log.warnings;
  info.notes = log.notes;
  info.refusal = log.refusal;
  if (!info.refusal.empty()) return info;
  if (log.fc_attitude.size() >= 2)
    info.streams.push_back(stream_of("flight controller's attitude", "body→navigation quaternion", log.fc_attitude));
  const AttitudeChoice choice = choose_attitude(log);  // what calibrate's default (--attitude auto) takes
  info.warnings.insert(info.warnings.end(), choice.warnings.begin(), choice.warnings.end());
  info.notes.insert(info.notes.end(), choice.notes.begin(), choice.notes.end());
  if (choice.use_log) {
    info.attitude_source = "log";
    try {
      require_calibration_motion(log.path, given_attitude_observations(log, log.fc_attitude, kFcAttitudeMaxGap));
    } catch (const DegenerateData& e) {
      info.refusal = with_rate_advice(log, e.what());
    }
    return info;
  }
  try {
    info.axes = check_gyro_axes(log, opt);
    info.axes_flag = gyro_axes_flag(log, info.axes.best);
    info.plan = plan_attitude(log, opt);
    info.warnings.insert(info.warnings.end(), info.plan.warnings.begin(), info.plan.warnings.end());
    // What calibrate checks next: the motion of the main attitude piece, and that the
    // magnetometer follows it.
    const std::vector<Observation> obs = integrate_observations(log, info.plan, info.plan.gyro_bias, opt).obs;
    if (chain_count(obs) > 1) require_calibration_motion(log.path, chain_subset(obs, main_chain(obs)));
    else require_calibration_motion(log.path, obs);
    require_magnetometer_follows(log, info.plan, obs);
  } catch (const DegenerateData& e) {
    info.refusal = with_rate_advice(log, e.what());
  }
  return info;
}

std::string format_log_info(const LogInfo& info, bool notes) {
  std::ostringstream o;
  o << "log: " << info.path << "\n";
  for (const StreamInfo& s : info.streams)
    o << "  " << s.name << ": " << s.samples << " samples"
      << printf_to_string(", %.3f–%.3f s, %.1f Hz", s.from, s.to, s.rate_hz)
      << printf_to_string(", longest gap %.3f s", s.max_gap_s) << " (" << s.units << ")\n";
  for (const TimeSpan& t : info.gyro_saturated) o << printf_to_string("  gyro saturated: %.3f–%.3f s\n", t.from, t.to);
  if (info.axes.windows > 0)
    o << printf_to_string("  gyro against gravity: %.1f° RMS over %.0f windows in which gravity moves",
                          info.axes.given_deg, info.axes.windows)
      << (info.axes.disagrees() ? " — the axes disagree: --gyro-axes=" + to_string(info.axes_flag) +
                                      printf_to_string(" agrees within %.1f°", info.axes.best_deg)
                                : std::string(" (agrees)"))
      << "\n";
  if (!info.refusal.empty()) {
    o << "calibrate will stop: " << info.refusal << "\n";
  } else {
    const Alignment& al = info.plan;
    o << "calibrate will use:\n";
    if (info.attitude_source == "log")
      o << "  the flight controller's attitude (the log's), not the gyro\n";
    else if (al.static_start)
      o << printf_to_string("  a static start of %.1f s (gyro bias and tilt from it)\n", al.t_static_end - al.t_start);
    else if (al.bias_from_rest)
      o << printf_to_string("  no static start; gyro bias from the rest at %.1f–%.1f s\n", al.rest_from, al.rest_to);
    else o << "  no rest of 1 s: gyro bias from the gyro–gravity fit\n";
    if (info.attitude_source != "log")
      o << printf_to_string("  gyro bias [%.5f %.5f %.5f] rad/s\n", al.gyro_bias.x(), al.gyro_bias.y(), al.gyro_bias.z());
    for (size_t k = 0; k < al.chains.size(); ++k) {
      const AttitudeChain& c = al.chains[k];
      o << printf_to_string("  attitude piece %.0f: %.3f–%.3f s", k + 1, c.t_from, c.t_to)
        << (c.anchored_at_rest ? printf_to_string(", tilt from the rest at %.1f s", c.t_anchor)
                               : printf_to_string(", tilt from gravity averaged (anchor %.1f s)", c.t_anchor))
        << (c.ends.empty() ? std::string() : ", ends: " + c.ends) << "\n";
    }
  }
  if (!info.compasses.empty()) o << "compasses (tilt-compensated heading, each against the one read):\n";
  for (const CompassAgreement& c : info.compasses) o << "  " << format_compass_agreement(c) << "\n";
  if (notes)
    for (const std::string& n : info.notes) o << "note: " << n << "\n";
  for (const std::string& w : info.warnings) o << "warning: " << w << "\n";
  return o.str();
}

std::string log_info_json(const LogInfo& info) {
  nlohmann::json j;
  j["log"] = info.path;
  for (const StreamInfo& s : info.streams)
    j["streams"].push_back({{"name", s.name}, {"units", s.units}, {"samples", s.samples}, {"from_s", s.from}, {"to_s", s.to},
                            {"rate_hz", s.rate_hz}, {"max_gap_s", s.max_gap_s}});
  j["gyro_saturated"] = nlohmann::json::array();
  for (const TimeSpan& t : info.gyro_saturated) j["gyro_saturated"].push_back({{"from_s", t.from}, {"to_s", t.to}});
  j["gyro_axes"] = {{"windows", info.axes.windows}, {"disagreement_deg", info.axes.given_deg},
                    {"disagrees", info.axes.disagrees()}, {"best", to_string(info.axes_flag)}, {"best_deg", info.axes.best_deg}};
  if (!info.refusal.empty()) {
    j["refusal"] = info.refusal;
  } else {
    const Alignment& al = info.plan;
    j["attitude_source"] = info.attitude_source;
    j["static_start_s"] = al.static_start ? al.t_static_end - al.t_start : 0.0;
    j["bias_source"] = al.static_start ? "static start" : al.bias_from_rest ? "rest" : "gyro-gravity fit";
    j["gyro_bias_rad_s"] = {al.gyro_bias.x(), al.gyro_bias.y(), al.gyro_bias.z()};
    j["attitude_pieces"] = nlohmann::json::array();
    for (const AttitudeChain& c : al.chains)
      j["attitude_pieces"].push_back({{"from_s", c.t_from}, {"to_s", c.t_to}, {"anchor_s", c.t_anchor},
                                      {"anchored_at_rest", c.anchored_at_rest}, {"ends", c.ends}});
  }
  j["compasses"] = compass_agreement_json(info.compasses);
  j["warnings"] = info.warnings;
  j["notes"] = info.notes;
  return j.dump(2) + "\n";
}

}  // namespace ironcal::app
