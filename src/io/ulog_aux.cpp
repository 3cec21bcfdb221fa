#include "io/ulog_aux.hpp"

#include "ironcal/conventions.hpp"

#include <algorithm>
#include <cmath>

namespace ironcal::app {

namespace {

// The field's first value, NaN where the topic has no such field or the payload is short.
double get(const ulog::Subscription& s, const ulog::DataMessage& d, const char* name) {
  const auto it = s.fields.find(name);
  if (it == s.fields.end() || it->second.basic == ulog::Basic::Nested) return NAN;
  if (it->second.offset + ulog::basic_size(it->second.basic) > d.payload().size()) return NAN;
  return ulog::value_at(d.payload(), it->second, 0);
}

const ulog::Subscription* largest(const ulog::File& f, const char* topic) {
  const ulog::Subscription* best = nullptr;
  for (const auto& s : f.subscriptions)
    if (s.name == topic && (!best || s.data.size() > best->data.size())) best = &s;
  return best;
}

void read_current(const ulog::File& f, Log& log) {
  const ulog::Subscription* s = largest(f, "battery_status");
  if (!s) return;
  for (const auto& d : s->data) {
    const double t = get(*s, d, "timestamp") * 1e-6, amps = get(*s, d, "current_a");
    if (std::isfinite(t) && std::isfinite(amps) && amps >= 0) log.current.push_back({t, amps});
  }
}

void read_position(const ulog::File& f, Log& log) {
  const ulog::Subscription* s = largest(f, "sensor_gps");
  const bool scaled = !s || s->fields.count("latitude_deg") == 0;  // vehicle_gps_position's 1e-7°, mm
  if (scaled) s = largest(f, "vehicle_gps_position");
  if (!s) return;
  for (const auto& d : s->data) {
    if (!(get(*s, d, "fix_type") >= 3)) continue;  // a 3-D fix
    const double t = get(*s, d, "timestamp") * 1e-6;
    const double lat = scaled ? get(*s, d, "lat") * 1e-7 : get(*s, d, "latitude_deg");
    const double lon = scaled ? get(*s, d, "lon") * 1e-7 : get(*s, d, "longitude_deg");
    const double alt = scaled ? get(*s, d, "alt_ellipsoid") * 1e-3 : get(*s, d, "altitude_ellipsoid_m");
    const double utc = get(*s, d, "time_utc_usec");
    if (!std::isfinite(t) || !std::isfinite(lat) || !std::isfinite(lon) || std::abs(lat) > 90) continue;
    log.position.push_back({t, deg2rad(lat), deg2rad(lon), std::isfinite(alt) ? alt : 0, utc > 0 ? utc * 1e-6 : NAN});
  }
}

void read_attitude(const ulog::File& f, Log& log) {
  const ulog::Subscription* s = largest(f, "vehicle_attitude");
  if (!s) return;
  const auto q = s->fields.find("q");
  if (q == s->fields.end() || q->second.count != 4 || q->second.basic != ulog::Basic::Float) return;
  for (const auto& d : s->data) {
    if (q->second.offset + 16 > d.payload().size()) continue;
    const Eigen::Quaterniond qi(ulog::value_at(d.payload(), q->second, 0), ulog::value_at(d.payload(), q->second, 1),
                                ulog::value_at(d.payload(), q->second, 2), ulog::value_at(d.payload(), q->second, 3));
    const double t = get(*s, d, "timestamp") * 1e-6, n = qi.norm();
    if (!std::isfinite(t) || !(n > 0.5 && n < 1.5)) continue;
    TruthSample a;
    a.t = t;
    a.q_b2t = ned_to_navigation(qi.normalized());
    a.line = static_cast<int>(std::min<size_t>(f.offset_of(d), 2147483647));
    log.fc_attitude.push_back(a);
  }
}

}  // namespace

void read_ulog_extra_streams(const ulog::File& f, const std::string& fname, Log& log) {
  read_current(f, log);
  read_position(f, log);
  read_attitude(f, log);
  if (!log.current.empty())
    log.notes.push_back(fname + ": battery_status: " + std::to_string(log.current.size()) + " current samples (current_a, A)");
  if (!log.position.empty())
    log.notes.push_back(fname + ": GNSS: " + std::to_string(log.position.size()) + " 3-D fixes");
  if (!log.fc_attitude.empty())
    log.notes.push_back(fname + ": vehicle_attitude: " + std::to_string(log.fc_attitude.size()) +
                           " attitude estimates (for --attitude log)");
}

}  // namespace ironcal::app
