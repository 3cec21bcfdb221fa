#include "io/log_write.hpp"

#include "util/errors.hpp"

#include <algorithm>
#include <cmath>

namespace ironcal::app {

void put_text(std::string& out, const std::string& s, size_t n) {
  std::string t = s.substr(0, n);
  t.resize(n, '\0');
  out += t;
}

uint64_t to_microseconds(double t_s) {
  const double us = std::round(t_s * 1e6);
  if (!(us >= 0 && us < 18446744073709551616.0))  // 2^64
    throw InputError("a sample at t = " + std::to_string(t_s) + " s: ULog and DataFlash times are microseconds since boot, "
                     "from 0 to 2^64");
  return static_cast<uint64_t>(us);
}

double field_factor(const Log& log, FieldUnits to) {
  if (log.field_units == "log")
    throw InputError(log.path + ": the magnetometer's unit is not known (\"log\"); ULog needs gauss, DataFlash milligauss");
  return unit_factor(parse_field_units(log.field_units), to);
}

double latest_current(const std::vector<CurrentSample>& current, double t_s) {
  const auto after = std::upper_bound(current.begin(), current.end(), t_s,
                                      [](double t, const CurrentSample& c) { return t < c.t; });
  return after == current.begin() ? 0.0 : std::prev(after)->amps;
}

std::string merge_in_time(const std::vector<Stream>& streams) {
  std::string out;
  std::vector<size_t> next(streams.size(), 0);
  for (;;) {
    size_t best = streams.size();
    uint64_t best_t = 0;
    for (size_t s = 0; s < streams.size(); ++s) {
      if (next[s] >= streams[s].count) continue;
      const uint64_t t = streams[s].time_us(next[s]);
      if (best == streams.size() || t < best_t) best = s, best_t = t;
    }
    if (best == streams.size()) return out;
    out += streams[best].write(next[best]++);
  }
}

}  // namespace ironcal::app
