// What the ULog and DataFlash fuzz targets share: the reader's contract (parse, or throw
// InputError or DegenerateData with one line starting with the file name; anything else aborts)
// and the second set of options every input is also read with.
#pragma once

#include "io/log_csv.hpp"
#include "util/errors.hpp"

#include <cstdio>
#include <cstdlib>
#include <optional>
#include <string>
#include <string_view>

namespace ironcal::fuzz {

inline void check_message(const std::string& msg, const char* name) {
  if (msg.find('\n') != std::string::npos || msg.rfind(name, 0) != 0) {
    std::fprintf(stderr, "bad error message: %s\n", msg.c_str());
    std::abort();
  }
}

/// `parse(bytes, name, opt)`, its refusals checked; nullopt when it refused.
template <class Parse>
std::optional<app::Log> parse_checked(Parse parse, std::string_view bytes, const char* name, const app::LogOptions& opt) {
  try {
    return parse(bytes, name, opt);
  } catch (const app::InputError& e) {
    check_message(e.what(), name);
  } catch (const app::DegenerateData& e) {
    check_message(e.what(), name);
  }
  return std::nullopt;
}

/// --mag 1, --from 0.5 --to 1e4 and axis maps of all three sensors.
inline app::LogOptions other_options() {
  app::LogOptions o;
  o.mag_instance = 1;
  o.window = app::TimeWindow{0.5, 1e4};
  o.gyro_axes = app::parse_axis_map("-y,x,z", "--gyro-axes");
  o.accel_axes = app::parse_axis_map("y,-x,z", "--accel-axes");
  o.mag_axes = app::parse_axis_map("z,-x,y", "--mag-axes");
  return o;
}

}  // namespace ironcal::fuzz
