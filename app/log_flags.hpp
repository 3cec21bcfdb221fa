// Flags every command that reads a log shares (docs/logs.md lists them).
#pragma once

#include "io/log_csv.hpp"

#include <CLI/CLI.hpp>
#include <optional>
#include <string>

namespace ironcal::cli {

struct LogFlags {
  std::string gyro_units, accel_units, time_units = "s", accel_sign = "specific-force";
  std::string columns, gyro_axes, accel_axes, mag_axes;
  std::optional<double> from, to;  ///< s
  bool allow_saturation = false;
  int mag_instance = -1;

  void add_to(CLI::App* cmd) {
    cmd->add_option("--gyro-units", gyro_units, "rad/s|deg/s (default: from the header, else rad/s)");
    cmd->add_option("--accel-units", accel_units, "m/s2|g (default: from the header, else m/s2)");
    cmd->add_option("--time-units", time_units, "s|ms|us of the t column")->capture_default_str();
    cmd->add_option("--accel-sign", accel_sign, "specific-force (+g up at rest) | gravity (-g up at rest)")
        ->capture_default_str();
    cmd->add_option("--columns", columns, "map canonical names to the log's headers: t=\"Time (s)\",gx=...");
    cmd->add_option("--gyro-axes", gyro_axes, "gyro axis map into the body frame, e.g. -x,y,z");
    cmd->add_option("--accel-axes", accel_axes, "accelerometer axis map, e.g. x,y,z");
    cmd->add_option("--mag-axes", mag_axes, "magnetometer axis map, e.g. -y,x,z");
    cmd->add_option("--from", from, "use samples from this time on (s)");
    cmd->add_option("--to", to, "use samples up to this time (s)");
    cmd->add_flag("--allow-saturation", allow_saturation, "warn about saturated sensor runs instead of refusing the log");
    cmd->add_option("--mag", mag_instance, "PX4 ULog: the sensor_mag instance (multi_id) to read (default: most samples)")
        ->check(CLI::NonNegativeNumber);
  }

  app::LogOptions options() const {
    app::LogOptions o;
    if (!gyro_units.empty()) o.gyro_units = app::parse_gyro_units(gyro_units);
    if (!accel_units.empty()) o.accel_units = app::parse_accel_units(accel_units);
    o.time_units = app::parse_time_units(time_units);
    o.accel_sign = app::parse_accel_sign(accel_sign);
    if (!columns.empty()) o.columns = app::parse_column_map(columns);
    if (!gyro_axes.empty()) o.gyro_axes = app::parse_axis_map(gyro_axes, "--gyro-axes");
    if (!accel_axes.empty()) o.accel_axes = app::parse_axis_map(accel_axes, "--accel-axes");
    if (!mag_axes.empty()) o.mag_axes = app::parse_axis_map(mag_axes, "--mag-axes");
    o.window = app::time_window(from, to);
    o.allow_saturation = allow_saturation;
    o.mag_instance = mag_instance;
    return o;
  }
};

}  // namespace ironcal::cli
