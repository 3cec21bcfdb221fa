// Log CSV writer (DESIGN.md "Log CSV", docs/logs.md): the canonical columns, numbers in shortest
// round-trip form, so parse_log reads back exactly what was written; the magnetometer's unit in
// its header where the log knows it, and the streams calibrate also uses where the log has them.
#include "io/log_csv.hpp"

#include <algorithm>
#include <charconv>
#include <functional>
#include <cmath>
#include <limits>
#include <vector>

namespace ironcal::app {

namespace {
void put(std::string& out, double x) {
  char b[32];
  const auto r = std::to_chars(b, b + sizeof b, x);  // shortest form that reads back exactly
  out += ',';
  out.append(b, r.ptr);
}
void put_quaternion(std::string& out, const Eigen::Quaterniond& q) {
  for (double c : {q.w(), q.x(), q.y(), q.z()}) put(out, c);
}
constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;

// One time-ordered stream of the log: n samples, the i-th at t(i); `cells` writes its columns
// for sample i, `blank` writes them empty.
struct CsvStream {
  size_t n = 0, next = 0;
  std::function<double(size_t)> t;
  std::function<void(std::string&, size_t)> cells;
  std::string blank;
};
}  // namespace

std::string format_log_csv(const Log& log) {
  const bool moving = log.has_moving_column, gt = moving || !log.truth.empty();
  const bool utc = std::any_of(log.position.begin(), log.position.end(), [](const PositionFix& f) { return std::isfinite(f.unix_s); });
  const std::string mu = log.field_units == "log" ? "" : " (" + log.field_units + ")";
  std::string out = "t,gx,gy,gz,ax,ay,az,mx" + mu + ",my" + mu + ",mz" + mu;
  std::vector<CsvStream> cols;
  cols.push_back({log.imu.size(), 0, [&](size_t i) { return log.imu[i].t; }, [&](std::string& o, size_t i) {
                    for (int a = 0; a < 3; ++a) put(o, log.imu[i].gyro[a]);
                    for (int a = 0; a < 3; ++a) put(o, log.imu[i].accel[a]);
                  }, ",,,,,,"});
  cols.push_back({log.mag.size(), 0, [&](size_t i) { return log.mag[i].t; }, [&](std::string& o, size_t i) {
                    for (int a = 0; a < 3; ++a) put(o, log.mag[i].mag[a]);
                  }, ",,,"});
  if (gt) {
    out += ",gt_qw,gt_qx,gt_qy,gt_qz";
    if (moving) out += ",moving";
    cols.push_back({log.truth.size(), 0, [&](size_t i) { return log.truth[i].t; }, [&, moving](std::string& o, size_t i) {
                      put_quaternion(o, log.truth[i].q_b2t);
                      if (moving) o += log.truth[i].moving ? ",1" : ",0";
                    }, moving ? ",,,,," : ",,,,"});
  }
  if (!log.current.empty()) {
    out += ",current (A)";
    cols.push_back({log.current.size(), 0, [&](size_t i) { return log.current[i].t; },
                    [&](std::string& o, size_t i) { put(o, log.current[i].amps); }, ","});
  }
  if (!log.position.empty()) {
    out += ",lat (deg),lon (deg),alt (m)";
    if (utc) out += ",gnss_utc (s)";
    cols.push_back({log.position.size(), 0, [&](size_t i) { return log.position[i].t; }, [&, utc](std::string& o, size_t i) {
                      const PositionFix& f = log.position[i];
                      put(o, f.lat_rad * kRadToDeg);
                      put(o, f.lon_rad * kRadToDeg);
                      put(o, f.alt_m);
                      if (!utc) return;
                      if (std::isfinite(f.unix_s)) put(o, f.unix_s);
                      else o += ',';
                    }, utc ? ",,,," : ",,,"});
  }
  if (!log.fc_attitude.empty()) {
    out += ",fc_qw,fc_qx,fc_qy,fc_qz";
    cols.push_back({log.fc_attitude.size(), 0, [&](size_t i) { return log.fc_attitude[i].t; },
                    [&](std::string& o, size_t i) { put_quaternion(o, log.fc_attitude[i].q_b2t); }, ",,,,"});
  }
  out += '\n';
  out.reserve(out.size() + log.imu.size() * 140 + log.mag.size() * 60 + log.truth.size() * 60);
  constexpr double inf = std::numeric_limits<double>::infinity();
  // Merge the time-ordered streams; a row takes at most one sample of each at its time.
  for (;;) {
    double t = inf;
    bool any = false;
    for (const CsvStream& c : cols)
      if (c.next < c.n) t = std::min(t, c.t(c.next)), any = true;
    if (!any) break;
    char b[32];
    out.append(b, std::to_chars(b, b + sizeof b, t).ptr);
    for (CsvStream& c : cols) {
      // !(x > t) rather than x == t, so that a NaN time cannot stall the merge.
      if (c.next < c.n && !(c.t(c.next) > t)) c.cells(out, c.next++);
      else out += c.blank;
    }
    out += '\n';
  }
  return out;
}

}  // namespace ironcal::app
