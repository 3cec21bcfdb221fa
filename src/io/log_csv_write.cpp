// Log CSV writer (DESIGN.md "Log CSV"): the canonical columns, numbers in shortest round-trip
// form, so parse_log reads back exactly what was written.
#include "io/log_csv.hpp"

#include <algorithm>
#include <charconv>
#include <limits>

namespace ironcal::app {

namespace {
void put(std::string& out, double x) {
  char b[32];
  const auto r = std::to_chars(b, b + sizeof b, x);  // shortest form that reads back exactly
  out += ',';
  out.append(b, r.ptr);
}
}  // namespace

std::string format_log_csv(const Log& log) {
  const bool moving = log.has_moving_column, gt = moving || !log.truth.empty();
  std::string out = "t,gx,gy,gz,ax,ay,az,mx,my,mz";
  if (gt) out += ",gt_qw,gt_qx,gt_qy,gt_qz";
  if (moving) out += ",moving";
  out += '\n';
  out.reserve(out.size() + log.imu.size() * 140 + log.mag.size() * 60 + log.truth.size() * 60);
  size_t i = 0, j = 0, k = 0;
  constexpr double inf = std::numeric_limits<double>::infinity();
  // Merge the three time-ordered streams; a row takes at most one sample of each at its time.
  while (i < log.imu.size() || j < log.mag.size() || k < log.truth.size()) {
    const double ti = i < log.imu.size() ? log.imu[i].t : inf;
    const double tj = j < log.mag.size() ? log.mag[j].t : inf;
    const double tk = k < log.truth.size() ? log.truth[k].t : inf;
    const double t = std::min({ti, tj, tk});
    // !(x > t) rather than x == t, so that a NaN time cannot stall the merge.
    const bool use_i = i < log.imu.size() && !(ti > t), use_j = j < log.mag.size() && !(tj > t),
               use_k = k < log.truth.size() && !(tk > t);
    char b[32];
    out.append(b, std::to_chars(b, b + sizeof b, t).ptr);
    if (use_i) {
      for (int a = 0; a < 3; ++a) put(out, log.imu[i].gyro[a]);
      for (int a = 0; a < 3; ++a) put(out, log.imu[i].accel[a]);
      ++i;
    } else {
      out += ",,,,,,";
    }
    if (use_j) {
      for (int a = 0; a < 3; ++a) put(out, log.mag[j].mag[a]);
      ++j;
    } else {
      out += ",,,";
    }
    if (use_k) {
      const auto& q = log.truth[k].q_b2t;
      for (double c : {q.w(), q.x(), q.y(), q.z()}) put(out, c);
      if (moving) out += log.truth[k].moving ? ",1" : ",0";
      ++k;
    } else if (gt) {
      out += moving ? ",,,,," : ",,,,";
    }
    out += '\n';
  }
  return out;
}

}  // namespace ironcal::app
