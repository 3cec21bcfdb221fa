#include "io/dataflash_aux.hpp"

#include "ironcal/conventions.hpp"

#include <Eigen/Geometry>
#include <cmath>

namespace ironcal::app {

namespace {

namespace df = dataflash;

const std::vector<df::Message>* messages(const df::File& f, const df::Format* fmt) {
  if (!fmt) return nullptr;
  const auto it = f.messages.find(fmt->type);
  return it == f.messages.end() ? nullptr : &it->second;
}

double get(const df::Message& m, const df::Column* c, double scale = 1) { return c ? df::value(m, *c) * scale : NAN; }

// Boot time of a message (s).
struct BootClock {
  const df::Column* col = nullptr;
  double scale = 0;
  explicit BootClock(const df::Format& fmt, bool gps) {
    if ((col = df::column(fmt, "TimeUS"))) scale = 1e-6;
    else if (gps && (col = df::column(fmt, "T"))) scale = 1e-3;
    else if ((col = df::column(fmt, "TimeMS"))) scale = 1e-3;
  }
};

void read_current(const df::File& f, Log& log) {
  const df::Format* fmt = df::find(f, "BAT");
  if (!messages(f, fmt)) fmt = df::find(f, "CURR");
  const auto* ms = messages(f, fmt);
  if (!ms) return;
  const df::Column* curr = df::column(*fmt, "Curr");
  const df::Column* inst = df::column(*fmt, "Inst");
  const BootClock clk(*fmt, false);
  if (!curr || !clk.col) return;
  const double scale = curr->type == 'h' ? 0.01 : 1;  // centiamps in an int16
  for (const df::Message& m : *ms) {
    if (inst && df::value(m, *inst) != 0) continue;  // the first battery
    const double amps = get(m, curr, scale);
    if (std::isfinite(amps) && amps >= 0) log.current.push_back({get(m, clk.col, clk.scale), amps});
  }
}

void read_position(const df::File& f, Log& log) {
  const df::Format* fmt = df::find(f, "GPS");
  const auto* ms = messages(f, fmt);
  if (!ms) return;
  const df::Column *lat = df::column(*fmt, "Lat"), *lng = df::column(*fmt, "Lng"), *alt = df::column(*fmt, "Alt");
  const df::Column* status = df::column(*fmt, "Status");
  const df::Column* inst = df::column(*fmt, "I");
  const df::Column* week = df::column(*fmt, "GWk") ? df::column(*fmt, "GWk") : df::column(*fmt, "Week");
  const df::Column* tow = df::column(*fmt, "GMS") ? df::column(*fmt, "GMS") : df::column(*fmt, "TimeMS");
  const BootClock clk(*fmt, true);
  if (!lat || !lng || !status || !clk.col) return;
  for (const df::Message& m : *ms) {
    if ((inst && df::value(m, *inst) != 0) || df::value(m, *status) < 3) continue;
    const double la = df::value(m, *lat), lo = df::value(m, *lng);  // 'L': ×1e-7 by the reader
    if (!std::isfinite(la) || !std::isfinite(lo) || std::abs(la) > 90 || (la == 0 && lo == 0)) continue;
    const double w = get(m, week), ms_of_week = get(m, tow);
    const double utc = week && tow && w > 0 ? df::kGpsEpochUnixS + w * df::kGpsWeekS + ms_of_week * 1e-3 - df::kGpsLeapS : NAN;
    const double h = get(m, alt);
    log.position.push_back({get(m, clk.col, clk.scale), deg2rad(la), deg2rad(lo), std::isfinite(h) ? h : 0, utc});
  }
}

// XKQ (EKF3) or NKQ (EKF2) Q1..Q4 of core 0, else ATT Roll/Pitch/Yaw (degrees after the format
// character's scaling; ZYX Euler angles, body → NED as AP_AHRS logs them).
void read_attitude(const df::File& f, Log& log) {
  for (const char* name : {"XKQ", "NKQ", "NKQ1"}) {
    const df::Format* fmt = df::find(f, name);
    const auto* ms = messages(f, fmt);
    if (!ms) continue;
    const df::Column* q[4] = {df::column(*fmt, "Q1"), df::column(*fmt, "Q2"), df::column(*fmt, "Q3"), df::column(*fmt, "Q4")};
    const df::Column* core = df::column(*fmt, "C");
    const BootClock clk(*fmt, false);
    if (!q[0] || !q[1] || !q[2] || !q[3] || !clk.col) continue;
    for (const df::Message& m : *ms) {
      if (core && df::value(m, *core) != 0) continue;
      const Eigen::Quaterniond qi(df::value(m, *q[0]), df::value(m, *q[1]), df::value(m, *q[2]), df::value(m, *q[3]));
      const double n = qi.norm();
      if (!(n > 0.5 && n < 1.5)) continue;
      TruthSample a;
      a.t = get(m, clk.col, clk.scale);
      a.q_b2t = ned_to_navigation(qi.normalized());
      log.fc_attitude.push_back(a);
    }
    if (!log.fc_attitude.empty()) return;
  }
  const df::Format* fmt = df::find(f, "ATT");
  const auto* ms = messages(f, fmt);
  if (!ms) return;
  const df::Column *roll = df::column(*fmt, "Roll"), *pitch = df::column(*fmt, "Pitch"), *yaw = df::column(*fmt, "Yaw");
  const BootClock clk(*fmt, false);
  if (!roll || !pitch || !yaw || !clk.col) return;
  for (const df::Message& m : *ms) {
    const Eigen::Quaterniond q = Eigen::AngleAxisd(deg2rad(df::value(m, *yaw)), Eigen::Vector3d::UnitZ()) *
                                 Eigen::AngleAxisd(deg2rad(df::value(m, *pitch)), Eigen::Vector3d::UnitY()) *
                                 Eigen::AngleAxisd(deg2rad(df::value(m, *roll)), Eigen::Vector3d::UnitX());
    TruthSample a;
    a.t = get(m, clk.col, clk.scale);
    a.q_b2t = ned_to_navigation(q);
    log.fc_attitude.push_back(a);
  }
}

}  // namespace

void read_dataflash_extra_streams(const df::File& f, const std::string& fname, Log& log) {
  read_current(f, log);
  read_position(f, log);
  read_attitude(f, log);
  if (!log.current.empty())
    log.notes.push_back(fname + ": battery current: " + std::to_string(log.current.size()) + " samples (A)");
  if (!log.position.empty())
    log.notes.push_back(fname + ": GNSS: " + std::to_string(log.position.size()) + " 3-D fixes");
  if (!log.fc_attitude.empty())
    log.notes.push_back(fname + ": " + std::to_string(log.fc_attitude.size()) + " attitude estimates (for --attitude log)");
}

}  // namespace ironcal::app
