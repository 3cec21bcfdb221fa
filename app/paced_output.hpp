// `simulate --realtime`: a CSV log written a row at a time at the rate of its own t column, as
// a device would stream it (docs/live.md).
#pragma once

#include "util/errors.hpp"

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>

namespace ironcal::cli {

/// Writes `csv` (header first, t in its first column, in seconds) to `path` ("-": stdout) as a
/// stream, not atomically: each row when `speed` × the wall time since the first row reaches its
/// t. Stops quietly when the reader has gone (a closed pipe).
inline void write_paced(const std::string& path, const std::string& csv, double speed) {
  if (!(speed > 0)) throw app::InputError("--speed: must be positive");
  std::FILE* f = path == "-" ? stdout : std::fopen(path.c_str(), "w");
  if (!f) throw app::InputError(path + ": cannot open for writing");
  const auto start = std::chrono::steady_clock::now();
  bool first_row = true;
  double t0 = 0;
  for (size_t b = 0; b < csv.size();) {
    size_t e = csv.find('\n', b);
    e = e == std::string::npos ? csv.size() : e + 1;
    if (b > 0) {  // a data row: wait for its time
      const double t = std::strtod(csv.c_str() + b, nullptr);
      if (first_row) t0 = t, first_row = false;
      std::this_thread::sleep_until(start + std::chrono::duration<double>((t - t0) / speed));
    }
    if (std::fwrite(csv.data() + b, 1, e - b, f) != e - b || std::fflush(f) != 0) break;
    b = e;
  }
  if (f != stdout) std::fclose(f);
}

}  // namespace ironcal::cli
