// Reader and writer of the log CSV (DESIGN.md "Log CSV"). The reader converts to the conventions
// of log.hpp (SI units, specific force, IMU body axes) and rejects bad input with one InputError
// line "FILE:LINE:COLUMN: message" (or "FILE:LINE: ..." / "FILE: ..." where no column/line applies).
#pragma once

#include "io/log.hpp"

#include <array>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace ironcal::app {

enum class GyroUnits { RadPerSec, DegPerSec };
enum class AccelUnits { MetersPerSec2, G };
enum class TimeUnits { Seconds, Milliseconds, Microseconds };
/// Gravity: the log reads -g on the up axis at rest, so the reader negates the accelerometer.
enum class AccelSign { SpecificForce, Gravity };

struct LogOptions {
  std::optional<GyroUnits> gyro_units;    ///< unset: from the header text ("(deg/s)"), else rad/s
  std::optional<AccelUnits> accel_units;  ///< unset: from the header text ("(g)"), else m/s²
  TimeUnits time_units = TimeUnits::Seconds;
  AccelSign accel_sign = AccelSign::SpecificForce;
  AxisMap gyro_axes, accel_axes, mag_axes;
  /// canonical name (t, gx..mz, gt_qw..gt_qz, moving) -> header text in the file
  std::map<std::string, std::string> columns;
  std::optional<TimeWindow> window;  ///< rows kept; unset: all
  bool keeps(double t) const { return !window || window->contains(t); }
  /// Report a saturated sensor axis as a warning instead of an error (--allow-saturation).
  bool allow_saturation = false;
  /// false: the gt_q* and moving columns are checked in the header but their cells are not read
  /// (log.truth stays empty), for commands that do not use them (calibrate without ground truth).
  bool read_ground_truth = true;
  /// ULog: the sensor_mag instance (multi_id) to read; -1: the one with the most samples.
  int mag_instance = -1;
  /// Record a log that cannot be calibrated in Log::refusal instead of throwing DegenerateData,
  /// so that `info` can describe it.
  bool keep_degenerate = false;
  /// The samples the readers' rate checks judge when the log is read whole (calibrate's
  /// --from/--to: the IMU before the window still carries the attitude); unset: `window`.
  std::optional<TimeWindow> check_window;
  /// --mag-units: uT | gauss | mGauss; empty: from the header ("mx (uT)") or the format, else "log".
  std::string mag_units;
  /// The bytes are a read-only file mapping (read_log sets it): a binary reader going through
  /// them faults pages in ahead and releases those behind (MappedReadWindow, util/memory.hpp).
  bool mapped_file = false;
};

/// Below this magnetometer rate (Hz) a turn leaves few samples: the reader warns and says what to
/// set to log faster (Log::slow_magnetometer), the calibration judges what the samples determine.
constexpr double kMinMagRateHz = 5.0;

/// A stream's rate within its pieces, so that a stop (the logger paused, a dropout) does not
/// lower it: the gaps are the intervals longer than max(10 median intervals, 1 s), and the rate is
/// the samples' intervals over the time between the gaps.
struct StreamRate {
  double hz = 0;  ///< 0 with fewer than 2 samples or no time between the gaps
  std::vector<TimeSpan> gaps;
};
StreamRate stream_rate(const std::vector<double>& t);

/// InputError naming --from/--to when the window holds no time (from > to, or NaN).
void check_time_window(const std::optional<TimeWindow>& w);

/// "-y,x,z" -> source {1,0,2}, sign {-1,1,1}. InputError naming `flag` on a bad spec.
AxisMap parse_axis_map(const std::string& spec, const std::string& flag);
/// `t="Time (s)",gx="Gyroscope X (deg/s)"` or `t=time,gx=g1`. InputError naming --columns.
std::map<std::string, std::string> parse_column_map(const std::string& spec);
GyroUnits parse_gyro_units(const std::string& s);    ///< rad/s | deg/s (--gyro-units)
AccelUnits parse_accel_units(const std::string& s);  ///< m/s2 | g (--accel-units)
TimeUnits parse_time_units(const std::string& s);    ///< s | ms | us (--time-units)
AccelSign parse_accel_sign(const std::string& s);    ///< specific-force | gravity (--accel-sign)
/// uT | gauss | mGauss (and µT, G, mG ...) as Log::field_units spells them (--mag-units).
std::string parse_mag_units(const std::string& s);
/// The unit of the magnetometer: the --mag-units `flag` where given, else what the log says
/// (`from_log`, "log" when it says nothing). InputError naming both, prefixed by `where`, when
/// they differ.
std::string resolve_mag_units(const std::string& flag, const std::string& from_log, const std::string& where);
/// "+y", "-x", "z", ... as a unit vector of the body frame. InputError naming --forward.
Eigen::Vector3d parse_forward(const std::string& spec);
/// The axis `v` points along most, as parse_forward reads it back: "+x", "-y", ...
std::string forward_to_string(const Eigen::Vector3d& v);
/// "-y,x,z": the spec parse_axis_map reads back.
std::string to_string(const AxisMap& m);
/// The Log::reading of a log read with `opt` in units g, a, forward axis `forward`.
LogReading reading_of(const LogOptions& opt, GyroUnits g, AccelUnits a, const std::string& forward);

/// Reads the file and parses it: a PX4 ULog (by its magic, io/ulog.hpp), an ArduPilot DataFlash log
/// (0xA3 0x95 + FMT, io/dataflash.hpp) or a log CSV.
Log read_log(const std::string& path, const LogOptions& opt);
/// Parses log CSV text; `name` is the file name used in messages and Log::path.
Log parse_log(std::string_view text, const std::string& name, const LogOptions& opt);

/// Samples given as arrays instead of a file (the Python module's calibrate): IMU samples at
/// imu_t (gyro rad/s, accel m/s² specific force, body axes), magnetometer samples at mag_t (log
/// units, body axes), and optionally the battery current and GNSS fixes.
struct SampleArrays {
  std::vector<double> imu_t;
  std::vector<Eigen::Vector3d> gyro, accel;
  std::vector<double> mag_t;
  std::vector<Eigen::Vector3d> mag;
  std::vector<double> current_t, current_amps;
  std::vector<PositionFix> position;  ///< GNSS fixes, for the World Magnetic Model's priors
  std::string field_units = "log";  ///< uT | gauss | mGauss | log
};
/// The Log of those samples, checked as read_log checks a file's (finite values, time order,
/// sample counts, units, saturation); `name` stands for the file in messages and Log::path,
/// sample k is "line" k + 1. Throws InputError.
Log log_from_arrays(const SampleArrays& a, const std::string& name, bool allow_saturation = false);

/// Canonical CSV: t,gx,gy,gz,ax,ay,az,mx,my,mz[,gt_qw,gt_qx,gt_qy,gt_qz][,moving]; one row per IMU
/// sample, magnetometer and truth samples merged into it at equal time, else on their own rows.
/// Numbers are written in shortest round-trip form, so parse_log reproduces them exactly.
std::string format_log_csv(const Log& log);

/// What one line of a log CSV carried: at most one IMU and one magnetometer sample.
struct LineSamples {
  std::optional<ImuSample> imu;
  std::optional<MagSample> mag;
};

/// The log CSV one line at a time, for a stream that has no end yet (`ironcal live`): the header
/// is resolved as parse_log resolves it (columns by name, units flags and header text) and each
/// later line read as parse_log reads its rows. Lines are counted from 1 in the order given. The
/// whole-log checks (sample counts, units, saturation) are left to the caller. Ground-truth
/// columns are not read. Throws InputError "NAME:LINE[:COLUMN]: message".
class LogCsvLines {
 public:
  LogCsvLines(const std::string& name, const LogOptions& opt);
  ~LogCsvLines();
  LogCsvLines(LogCsvLines&&) noexcept;
  LogCsvLines& operator=(LogCsvLines&&) noexcept;
  /// One line, without its end of line (a trailing CR is dropped).
  LineSamples push(std::string_view line);
  /// parse_log's whole-log checks (sample counts, plausible units, saturation) on the samples
  /// read so far, `log`; adds its warnings. Throws InputError as parse_log would.
  void check(Log& log) const;
  bool has_header() const;
  long line() const;                      ///< lines given so far
  const std::string& field_units() const; ///< from the magnetometer's header, as Log::field_units

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

namespace detail {
/// Above this much text after the header, parse_log parses two halves on two threads.
constexpr size_t kParseInPartsBytes = size_t(8) << 20;
/// parse_log with the split threshold as a parameter (0: never split), for the tests that the
/// split changes nothing. `mapped_file`: the text is a read-only file mapping, whose pages the
/// parse faults in ahead and releases behind it (MappedReadWindow).
Log parse_log_in_parts(std::string_view text, const std::string& name, const LogOptions& opt,
                       size_t min_bytes_to_split, bool mapped_file = false);
/// One accelerometer reading as logged (the IMU samples may repeat it when accel is slower).
struct Reading {
  Eigen::Vector3d v;
  int line;
};
/// What the plausibility and saturation checks (log_checks.cpp) need besides the log.
struct CheckContext {
  std::string name;
  GyroUnits gyro_units;
  AccelUnits accel_units;
  std::array<std::string, 9> columns;  ///< header name behind body gyro x..z, accel x..z, mag x..z
  bool allow_saturation;
  bool windowed;  ///< --from/--to left out some rows
};
/// Throws InputError naming the flag for options that no flag parser would produce.
void validate_options(const LogOptions& opt);
/// Throws InputError on too few samples, implausible units or a saturated axis; adds warnings.
/// `accel_readings` null: the readings are the IMU samples' accel, one each.
void check_log(Log& log, const std::vector<Reading>* accel_readings, const CheckContext& ctx);
/// A firmware log's streams before check_log: the magnetometer's rate (stream_rate) over the
/// samples of opt.check_window, else all, as a note giving it and its gaps; below kMinMagRateHz a
/// warning and Log::slow_magnetometer naming `source` and ending with `advice` (what to set to log
/// it faster). A slow rate is not a refusal: what the samples determine is the calibration's to
/// judge (its predicted error). Fewer than 10 IMU (without the log's attitude) or magnetometer
/// samples is DegenerateData: the log is valid, its data too few (exit 3, not bad input).
void check_firmware_streams(Log& log, const std::string& fname, const std::string& source, const LogOptions& opt,
                            const std::string& advice);
}  // namespace detail

}  // namespace ironcal::app
