// Text helpers shared by the log readers: the canonical column names, blanks trimmed, ASCII lower
// case (column names and units are ASCII; a locale must not change how they compare).
#pragma once

#include <string>
#include <string_view>

namespace ironcal::app {

/// The log CSV's columns (DESIGN.md), in the order of the reader's slots.
inline constexpr const char* kLogColumns[] = {"t",  "gx", "gy",    "gz",    "ax",    "ay",    "az",    "mx",
                                              "my", "mz", "gt_qw", "gt_qx", "gt_qy", "gt_qz", "moving"};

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

}  // namespace ironcal::app
