// Flags every command that reads a log shares (docs/logs.md lists them).
#pragma once

#include "io/calibration_json.hpp"
#include "io/log_csv.hpp"
#include "util/errors.hpp"

#include <CLI/CLI.hpp>
#include <cstdlib>
#include <iostream>
#include <optional>
#include <string>
#include <vector>

namespace ironcal::cli {

struct LogFlags {
  // Empty: not given (from the calibration's "log_reading" where a command reads one, else the
  // header's or the format's, else the defaults of docs/logs.md).
  std::string gyro_units, accel_units, time_units, accel_sign, mag_units;
  std::string columns, gyro_axes, accel_axes, mag_axes;
  bool verbose = false;
  std::optional<double> from, to;  ///< s
  bool allow_saturation = false;
  std::string mag;  ///< --mag: an instance number, or "all" (calibrate)

  void add_to(CLI::App* cmd) {
    cmd->add_option("--gyro-units", gyro_units, "rad/s|deg/s (default: from the header, else rad/s)");
    cmd->add_option("--accel-units", accel_units, "m/s2|g (default: from the header, else m/s2)");
    cmd->add_option("--time-units", time_units, "s|ms|us of the t column (default: s)");
    cmd->add_option("--accel-sign", accel_sign, "specific-force (+g up at rest, the default) | gravity (-g up at rest)");
    cmd->add_option("--mag-units", mag_units,
                    "uT|gauss|mGauss of the magnetometer (default: from the header, mx (uT), or the format; else unknown)");
    cmd->add_flag("-v,--verbose", verbose, "also print the notes: what was read and how (streams, rates, firmware)");
    cmd->add_option("--columns", columns, "map canonical names to the log's headers: t=\"Time (s)\",gx=...");
    cmd->add_option("--gyro-axes", gyro_axes, "gyro axis map into the body frame, e.g. -x,y,z");
    cmd->add_option("--accel-axes", accel_axes, "accelerometer axis map, e.g. x,y,z");
    cmd->add_option("--mag-axes", mag_axes, "magnetometer axis map, e.g. -y,x,z");
    cmd->add_option("--from", from, "use samples from this time on (s)");
    cmd->add_option("--to", to, "use samples up to this time (s)");
    cmd->add_flag("--allow-saturation", allow_saturation, "warn about saturated sensor runs instead of refusing the log");
    cmd->add_option("--mag", mag, "the magnetometer instance to read: DataFlash MAG instance, ULog sensor_mag "
                                  "multi_id (default: most samples); calibrate: all for each of them");
  }
  bool mag_all() const { return mag == "all"; }

  /// The options; a flag not given takes the value `saved` recorded (a calibration's "log_reading").
  app::LogOptions options(const std::optional<app::LogReading>& saved = std::nullopt) const {
    app::LogOptions o;
    const auto pick = [&](const std::string& flag, const std::string& from_saved) { return flag.empty() && saved ? from_saved : flag; };
    if (const std::string g = pick(gyro_units, saved ? saved->gyro_units : ""); !g.empty()) o.gyro_units = app::parse_gyro_units(g);
    if (const std::string a = pick(accel_units, saved ? saved->accel_units : ""); !a.empty()) o.accel_units = app::parse_accel_units(a);
    if (const std::string t = pick(time_units, saved ? saved->time_units : ""); !t.empty()) o.time_units = app::parse_time_units(t);
    if (const std::string s = pick(accel_sign, saved ? saved->accel_sign : ""); !s.empty()) o.accel_sign = app::parse_accel_sign(s);
    if (!mag_units.empty()) o.mag_units = app::parse_mag_units(mag_units);
    if (!columns.empty()) o.columns = app::parse_column_map(columns);
    else if (saved) o.columns = saved->columns;
    if (!gyro_axes.empty()) o.gyro_axes = app::parse_axis_map(gyro_axes, "--gyro-axes");
    else if (saved) o.gyro_axes = saved->gyro_axes;
    if (!accel_axes.empty()) o.accel_axes = app::parse_axis_map(accel_axes, "--accel-axes");
    else if (saved) o.accel_axes = saved->accel_axes;
    if (!mag_axes.empty()) o.mag_axes = app::parse_axis_map(mag_axes, "--mag-axes");
    else if (saved) o.mag_axes = saved->mag_axes;
    o.window = app::time_window(from, to);
    o.allow_saturation = allow_saturation;
    if (mag_all()) throw app::InputError("--mag all: only calibrate reads every instance; give one instance number");
    if (!mag.empty()) {
      char* end = nullptr;
      const long n = std::strtol(mag.c_str(), &end, 10);
      if (end == mag.c_str() || *end != '\0' || n < 0 || n > 255)
        throw app::InputError("--mag: expected an instance number 0 to 255 or all, got \"" + mag + "\"");
      o.mag_instance = static_cast<int>(n);
    }
    return o;
  }

  /// The options for a log read with calibration `cal`: its "log_reading" for the flags not
  /// given, and the magnetometer instance it calibrated unless --mag says another.
  app::LogOptions options_for(const app::CalibrationFile& cal) const {
    app::LogOptions o = options(cal.reading);
    if (mag.empty() && cal.instance >= 0) o.mag_instance = cal.instance;
    return o;
  }

  /// Prints the warnings, and with --verbose the notes first, to stderr.
  void print(const std::vector<std::string>& warnings, const std::vector<std::string>& notes) const {
    if (verbose)
      for (const std::string& n : notes) std::cerr << "ironcal: note: " << n << "\n";
    for (const std::string& w : warnings) std::cerr << "ironcal: warning: " << w << "\n";
  }
};

/// The forward axis of a heading: the --forward `flag`, else the one the calibration was made
/// with, else the log's own (Log::reading.forward).
inline std::string forward_axis(const std::string& flag, const app::CalibrationFile* cal, const app::Log& log) {
  if (!flag.empty()) return flag;
  if (cal && cal->reading) return cal->reading->forward;
  return log.reading.forward;
}

}  // namespace ironcal::cli
