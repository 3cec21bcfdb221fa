// In-memory form of a log CSV (DESIGN.md "Log CSV"): samples already in SI units, the sign
// conventions of ironcal (specific force) and the body axes of the IMU.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cstdint>
#include <map>
#include <limits>
#include <optional>
#include <string>
#include <vector>

namespace ironcal::app {

/// Name → value of a firmware's parameters (ArduPilot PARM, PX4 ULog 'P', an exported file).
using ParamMap = std::map<std::string, double>;

/// The samples from..to (s, both included) that a command works on (--from/--to). Reading a log
/// with one keeps only the rows inside; calibrating with one uses only the magnetometer samples
/// inside, while the IMU samples before it still carry the attitude from the log's first rest.
struct TimeWindow {
  double from = -std::numeric_limits<double>::infinity();
  double to = std::numeric_limits<double>::infinity();
  bool contains(double t) const { return t >= from && t <= to; }
};

/// The window of --from/--to: unset when neither is given, else open on the side not given.
inline std::optional<TimeWindow> time_window(std::optional<double> from, std::optional<double> to) {
  if (!from && !to) return std::nullopt;
  return TimeWindow{from.value_or(-std::numeric_limits<double>::infinity()),
                    to.value_or(std::numeric_limits<double>::infinity())};
}

/// The mean rate (Hz) of n samples from t0 to t1 (s); 0 when it is undefined.
inline double mean_rate_hz(size_t n, double t0, double t1) { return n > 1 && t1 > t0 ? double(n - 1) / (t1 - t0) : 0; }

struct ImuSample {
  double t = 0;                                   ///< s
  Eigen::Vector3d gyro = Eigen::Vector3d::Zero();   ///< rad/s, body axes
  Eigen::Vector3d accel = Eigen::Vector3d::Zero();  ///< m/s², specific force (+g up at rest)
  int line = 0;                                   ///< 1-based line in the file
};

struct MagSample {
  double t = 0;                                   ///< s
  Eigen::Vector3d mag = Eigen::Vector3d::Zero();  ///< log units, body axes (after any axis map)
  int line = 0;
};

struct TruthSample {
  double t = 0;
  Eigen::Quaterniond q_b2t = Eigen::Quaterniond::Identity();  ///< ground-truth body→navigation
  bool moving = true;  ///< the log's `moving` flag, true where the column is absent
  int line = 0;
};

/// Battery current drawn at time t: the motors' field follows it (b(t) = b + c·I, issue 12).
struct CurrentSample {
  double t = 0;     ///< s
  double amps = 0;  ///< A
};

/// A position fix of the log's GNSS receiver (WGS-84), for the World Magnetic Model's priors.
struct PositionFix {
  double t = 0;                       ///< s
  double lat_rad = 0, lon_rad = 0;    ///< geodetic
  double alt_m = 0;                   ///< height above the WGS-84 ellipsoid
  double unix_s = std::numeric_limits<double>::quiet_NaN();  ///< UTC of the fix, when the log has it
};

/// body[i] = sign[i] * raw[source[i]]
struct AxisMap {
  std::array<int, 3> source{0, 1, 2};
  std::array<double, 3> sign{1, 1, 1};
  Eigen::Vector3d apply(const Eigen::Vector3d& raw) const {
    return {sign[0] * raw[source[0]], sign[1] * raw[source[1]], sign[2] * raw[source[2]]};
  }
};

/// How a log was read: the flags (or the header text) that made its samples, so that a later
/// command on the same log reads it alike (the calibration JSON's "log_reading").
struct LogReading {
  std::string gyro_units = "rad/s", accel_units = "m/s2", time_units = "s", accel_sign = "specific-force";
  AxisMap gyro_axes, accel_axes, mag_axes;
  std::map<std::string, std::string> columns;  ///< --columns, canonical name -> header text
  /// The body axis that points forward: the format's (FRD firmware logs: +x), else the paper's +y.
  std::string forward = "+y";
};

/// A closed time range (s).
struct TimeSpan {
  double from = 0, to = 0;
};

struct Log {
  std::string path;
  std::vector<ImuSample> imu;
  std::vector<MagSample> mag;
  std::vector<TruthSample> truth;
  /// The flight controller's own attitude estimate (ULog vehicle_attitude, DataFlash XKQ/NKQ/ATT),
  /// body→ironcal navigation frame, for --attitude log; empty when the log has none.
  std::vector<TruthSample> fc_attitude;
  std::vector<CurrentSample> current;   ///< empty when the log has no battery current
  std::vector<PositionFix> position;    ///< empty when the log has no GNSS fix
  bool has_moving_column = false;
  int data_rows = 0;            ///< rows after the header that carried any data
  int held_mag_rows = 0;        ///< repeated magnetometer values dropped (held by the logger)
  /// Runs of gyro samples pinned at a saturated axis's extreme: the rotation there is unknown,
  /// so the attitude chains are cut across them (attitude_plan.cpp).
  std::vector<TimeSpan> gyro_saturated;
  AxisMap gyro_axes;  ///< the map the reader applied to the gyro (--gyro-axes)
  /// The magnetometer's unit (DESIGN "field_units": uT, gauss, mGauss, or log when the log does
  /// not say) and where its samples came from (format, stream, instance).
  std::string field_units = "log";
  std::string source = "csv";
  /// The magnetometer instance read (DataFlash MAG instance, ULog multi_id); -1 when the log has one
  /// stream only or does not say (CSV). Its device id where the log records it (ULog device_id).
  int mag_instance = -1;
  std::optional<std::uint32_t> mag_device_id;
  /// "ardupilot" or "px4" for a firmware log, "" otherwise, and that firmware's parameters as the
  /// log recorded them at its start: the calibration and orientation settings the samples were
  /// logged with (export.hpp composes its output with them).
  std::string firmware;
  ParamMap parameters;
  /// The firmware's own name and version where the log states it (ArduPilot's MSG "ArduCopter
  /// V4.0.3 (...)"), "" when it does not.
  std::string firmware_version;
  std::vector<std::string> warnings;  ///< one line each: what a user must act on (stderr, diagnostics)
  std::vector<std::string> notes;     ///< one line each: what was read and how (--verbose, diagnostics.notes)
  /// With LogOptions::keep_degenerate: why calibrate would refuse this log (exit 3), found while
  /// reading (a magnetometer that gave nothing, or too few samples of a slow one); empty when none.
  std::string refusal;
  /// The magnetometer's rate when it is below kMinMagRateHz, with what to set to log it faster:
  /// such a log is judged by what its samples determine, and a refusal ends with this; empty
  /// at a common rate.
  std::string slow_magnetometer;
  LogReading reading;  ///< how the samples were read (units, axis maps, sign, forward axis)
  /// Every magnetometer instance the log holds (DataFlash MAG instances, ULog sensor_mag
  /// multi_id), for `calibrate --mag all`; empty for a log of one stream (CSV).
  std::vector<int> mag_instances;

  /// True inside one of the gyro_saturated spans: the rotation there is unknown.
  bool gyro_saturated_at(double t) const {
    for (const TimeSpan& s : gyro_saturated)
      if (t >= s.from && t <= s.to) return true;
    return false;
  }
};

/// The log with only its magnetometer samples inside `w`: the IMU and the truth stay whole, so
/// that an evaluation of a window scores the samples a calibration of that window used.
inline Log with_magnetometer_in(Log log, const TimeWindow& w) {
  log.mag.erase(std::remove_if(log.mag.begin(), log.mag.end(), [&](const MagSample& m) { return !w.contains(m.t); }),
                log.mag.end());
  return log;
}

}  // namespace ironcal::app
