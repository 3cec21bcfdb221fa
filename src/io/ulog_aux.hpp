// The streams of a ULog that refine a calibration without being needed for it: the battery
// current (current compensation), the GNSS fixes (the World Magnetic Model's priors) and the
// flight controller's attitude estimate (--attitude log).
#pragma once

#include "io/log.hpp"
#include "io/ulog_reader.hpp"

#include <string>

namespace ironcal::app {

/// battery_status.current_a (the instance with the most samples; PX4 msg/BatteryStatus.msg, −1
/// when the battery does not measure it) into log.current, and the 3-D fixes of sensor_gps
/// (latitude_deg, longitude_deg, altitude_ellipsoid_m: msg/SensorGps.msg, PX4 v1.14 on) or of
/// vehicle_gps_position (lat, lon in 1e-7°, alt_ellipsoid in mm: older logs) into log.position;
/// vehicle_attitude.q (Hamilton w, x, y, z, FRD body → NED: msg/VehicleAttitude.msg) into
/// log.fc_attitude, in ironcal's navigation frame.
void read_ulog_extra_streams(const ulog::File& f, const std::string& fname, Log& log);

}  // namespace ironcal::app
