// What the ULog and DataFlash writers share: little-endian packing (both formats are little-endian,
// as is every host the readers run on), microsecond clocks, the magnetometer's unit, and the
// time-ordered merge of a log's streams into one message sequence.
#pragma once

#include "io/export.hpp"  // FieldUnits
#include "io/log.hpp"

#include <cstdint>
#include <cstring>
#include <functional>
#include <string>
#include <vector>

namespace ironcal::app {

/// Appends the bytes of `v` (little-endian host).
template <class T> void put_le(std::string& out, T v) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof v);
  out.append(b, sizeof v);
}

/// Appends `s` cut or NUL-padded to `n` bytes.
void put_text(std::string& out, const std::string& s, size_t n);

/// t seconds as whole microseconds (rounded). Throws InputError for a negative or non-finite time.
uint64_t to_microseconds(double t_s);

/// Multiplier from the log's magnetometer unit (Log::field_units) to `to`. Throws InputError when
/// the log does not say its unit ("log").
double field_factor(const Log& log, FieldUnits to);

/// The latest battery current at or before t (A), as a firmware's battery monitor holds it; 0
/// before the first sample.
double latest_current(const std::vector<CurrentSample>& current, double t_s);

/// One stream of time-ordered messages: `count` messages, the i-th at `time_us(i)`, written by
/// `write(i)`.
struct Stream {
  size_t count = 0;
  std::function<uint64_t(size_t)> time_us;
  std::function<std::string(size_t)> write;
};
/// All messages of all streams in time order (a stable merge: equal times keep the streams' order).
std::string merge_in_time(const std::vector<Stream>& streams);

}  // namespace ironcal::app
