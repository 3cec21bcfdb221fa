// Text helpers shared by the log readers: the canonical column names, blanks trimmed, ASCII lower
// case (column names and units are ASCII; a locale must not change how they compare), numbers for
// messages, and the `line` of a sample read from a binary log.
#pragma once

#include <algorithm>
#include <climits>
#include <cstddef>
#include <cstdio>
#include <string>
#include <string_view>

namespace ironcal::app {

/// The log CSV's columns (DESIGN.md, docs/logs.md), in the order of the reader's slots: the
/// sensors, the ground truth, then what calibrate also uses (battery current, GNSS fixes, the
/// flight controller's attitude).
inline constexpr const char* kLogColumns[] = {"t",     "gx",    "gy",    "gz",    "ax",    "ay",      "az",
                                              "mx",    "my",    "mz",    "gt_qw", "gt_qx", "gt_qy",   "gt_qz",
                                              "moving", "current", "lat", "lon",  "alt",   "gnss_utc", "fc_qw",
                                              "fc_qx", "fc_qy", "fc_qz"};

/// `s` without leading and trailing spaces and tabs.
inline std::string_view trim_blanks(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

inline std::string lower_ascii(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = (c >= 'A' && c <= 'Z') ? static_cast<char>(c - 'A' + 'a') : c;
  return out;
}

/// `format` with the numbers in it, each passed as a double (so its conversions are %f, %e, %g).
/// Formatted once into a stack buffer; only a longer text is formatted again, at its length.
template <typename... Numbers> std::string printf_to_string(const char* format, Numbers... numbers) {
  char b[128];
  const int n = std::snprintf(b, sizeof b, format, static_cast<double>(numbers)...);
  if (n <= 0) return {};
  if (static_cast<std::size_t>(n) < sizeof b) return std::string(b, static_cast<std::size_t>(n));
  std::string out(static_cast<std::size_t>(n), '\0');
  std::snprintf(out.data(), out.size() + 1, format, static_cast<double>(numbers)...);
  return out;
}

/// `x` for a message, by the printf format `f`.
inline std::string format_number(double x, const char* f = "%.3g") { return printf_to_string(f, x); }

/// A binary log's byte offset as a sample's `line` (messages name it), saturated to int.
inline int line_of_offset(std::size_t offset) { return static_cast<int>(std::min<std::size_t>(offset, INT_MAX)); }

}  // namespace ironcal::app
