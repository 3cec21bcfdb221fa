// From ULog topics to the Log of log.hpp. Frames and units, checked in PX4-Autopilot (see
// docs/logs.md "PX4 ULog"): sensor_combined's gyro_rad (rad/s) and accelerometer_m_s2 (m/s²)
// are in the FRD body frame (msg/SensorCombined.msg); at rest on a level vehicle the
// accelerometer reads (0, 0, -g) (commander/calibration_routines.cpp, detect_orientation:
// ORIENTATION_RIGHTSIDE_UP is "[ 0, 0, -g ]"; sample.ulg reads a median z of -9.8 on the ground).
// Up is -z in FRD, so that is +g on the up axis: specific force as ironcal means it, no flip.
// sensor_mag's x, y, z are gauss in the FRD board frame (msg/SensorMag.msg).
#include "io/ulog.hpp"

#include "io/text.hpp"
#include "io/ulog_aux.hpp"
#include "io/ulog_calibration.hpp"
#include "io/ulog_reader.hpp"
#include "util/errors.hpp"
#include "util/memory.hpp"
#include "util/parallel.hpp"

#include <algorithm>
#include <climits>
#include <cfloat>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <exception>

namespace ironcal::app {

namespace {

constexpr int32_t kRelativeTimestampInvalid = 2147483647;  // msg/SensorCombined.msg

// A top-level field of the expected basic type and length, or nullptr when `optional`.
const ulog::FieldRef* field(const ulog::Subscription& s, const std::string& name, ulog::Basic type, size_t count,
                            const std::string& fname, bool optional = false) {
  const auto it = s.fields.find(name);
  if (it == s.fields.end() || it->second.basic != type || it->second.count != count) {
    if (optional && it == s.fields.end()) return nullptr;
    throw InputError(fname + ":" + std::to_string(s.offset) + ": " + s.name + " has no field " + name + " of " +
                     (count == 1 ? "a single value" : std::to_string(count) + " values") + " of the expected type");
  }
  return &it->second;
}

Eigen::Vector3d vec3(std::string_view p, const ulog::FieldRef& f) {
  return {ulog::value_at(p, f, 0), ulog::value_at(p, f, 1), ulog::value_at(p, f, 2)};
}

// The instance of `topic` with the most samples (or the one asked for); nullptr if none.
const ulog::Subscription* pick(const ulog::File& f, const std::string& topic, int instance, const std::string& fname) {
  const ulog::Subscription* best = nullptr;
  std::string have;
  for (const auto& s : f.subscriptions) {
    if (s.name != topic) continue;
    have += (have.empty() ? "" : ", ") + std::to_string(s.multi_id);
    if (instance >= 0 ? s.multi_id == instance : (!best || s.data.size() > best->data.size())) best = &s;
  }
  if (instance >= 0 && !best && !have.empty())
    throw InputError(fname + ": --mag " + std::to_string(instance) + ": " + topic + " has instance(s) " + have + " only");
  return best;
}

// The device id of a subscription's first message, 0 when it logs none.
uint32_t device_id_of(const ulog::Subscription& s) {
  const auto it = s.fields.find("device_id");
  if (it == s.fields.end() || it->second.basic != ulog::Basic::UInt32 || it->second.count != 1 || s.data.empty()) return 0;
  return static_cast<uint32_t>(ulog::value_at(s.data[0].payload(), it->second, 0));
}

std::string hex_id(uint32_t id) {
  char b[24];
  std::snprintf(b, sizeof b, "0x%X", unsigned(id));
  return b;
}

std::string instances_of(const ulog::File& f, const std::string& topic) {
  std::string out;
  for (const auto& s : f.subscriptions)
    if (s.name == topic) {
      const uint32_t id = device_id_of(s);
      out += (out.empty() ? "" : ", ") + std::to_string(s.multi_id) + (id ? " device_id " + hex_id(id) : "") + " (" +
             std::to_string(s.data.size()) + " samples)";
    }
  return out;
}

// Why a topic could not be read, where the parser skipped it: " (…: why)" for a message.
std::string unreadable(const ulog::File& f, const std::string& topic) {
  const auto it = f.unreadable.find(topic);
  return it == f.unreadable.end() ? "" : " (" + topic + " was skipped: " + it->second + ")";
}

/// A pass over one topic's messages in a mapped file: MappedReadWindow over the bytes they span.
class MappedPayloads {
 public:
  MappedPayloads(const std::vector<ulog::DataMessage>& data, bool mapped_file)
      : window_(data.empty() ? nullptr : data.front().payload().data(),
                data.empty() ? nullptr : data.back().payload().data() + data.back().payload().size(), mapped_file && !data.empty()) {}
  void operator()(const ulog::DataMessage& d) { window_(d.payload().data()); }

 private:
  MappedReadWindow window_;
};

struct ImuRead {
  std::vector<detail::Reading> readings;  // valid accelerometer readings
  bool readings_are_imu = true;
  size_t outside = 0;  // samples left out by --from/--to
};

ImuRead read_imu(const ulog::File& f, const std::string& fname, const LogOptions& opt, Log& log) {
  const ulog::Subscription* s = pick(f, "sensor_combined", -1, fname);
  if (!s || s->data.empty()) return {};  // parse_ulog: vehicle_attitude may stand in
  using ulog::Basic;
  const auto* ts = field(*s, "timestamp", Basic::UInt64, 1, fname);
  const auto* gyro = field(*s, "gyro_rad", Basic::Float, 3, fname);
  const auto* acc = field(*s, "accelerometer_m_s2", Basic::Float, 3, fname);
  const auto* rel = field(*s, "accelerometer_timestamp_relative", Basic::Int32, 1, fname, true);
  ImuRead out;
  bool have_accel = false;
  Eigen::Vector3d accel = Eigen::Vector3d::Zero();
  size_t invalid = 0, before_accel = 0, nonfinite = 0;
  double last_t = -INFINITY, rel_max = 0;
  const double sign = opt.accel_sign == AccelSign::Gravity ? -1.0 : 1.0;
  reserve_huge(log.imu, s->data.size(), true);  // sized once: growing it copies and faults in fresh pages
  MappedPayloads window(s->data, opt.mapped_file);
  for (const auto& d : s->data) {
    window(d);
    const std::string_view p = d.payload();
    const double t = ulog::value_at(p, *ts, 0) * 1e-6;
    if (t < last_t)
      throw InputError(fname + ":" + std::to_string(f.offset_of(d)) + ": sensor_combined timestamp goes backwards (" +
                       format_number(t, "%.6f") + " s after " + format_number(last_t, "%.6f") + " s)");
    last_t = t;
    const Eigen::Vector3d g = vec3(p, *gyro), a = vec3(p, *acc);
    const double r = rel ? ulog::value_at(p, *rel, 0) : 0;
    const bool accel_valid = r != kRelativeTimestampInvalid && a.allFinite();
    if (!g.allFinite()) { ++nonfinite; continue; }
    if (accel_valid) {
      accel = opt.accel_axes.apply(a) * sign;
      have_accel = true;
      rel_max = std::max(rel_max, std::abs(r));
    } else {
      ++invalid;
    }
    if (!have_accel) { ++before_accel; continue; }
    if (!opt.keeps(t)) { ++out.outside; continue; }
    // The accelerometer is paired with the gyro of its message (it is at t + rel, µs apart).
    if (!accel_valid && out.readings_are_imu) {
      out.readings_are_imu = false;
      for (const auto& p : log.imu) out.readings.push_back({p.accel, p.line});
    }
    const int line = line_of_offset(f.offset_of(d));
    if (accel_valid && !out.readings_are_imu) out.readings.push_back({accel, line});
    log.imu.push_back({t, opt.gyro_axes.apply(g), accel, line});
  }
  std::string w = fname + ": IMU: sensor_combined instance " + std::to_string(s->multi_id) + ", " +
                  std::to_string(log.imu.size()) + " samples, " +
                  format_number(mean_rate_hz(log.imu.size(), log.imu.empty() ? 0 : log.imu.front().t,
                                             log.imu.empty() ? 0 : log.imu.back().t)) +
                  " Hz (gyro_rad, accelerometer_m_s2";
  w += rel ? " at up to " + format_number(rel_max * 1e-3) + " ms from the gyro)" : ")";
  log.notes.push_back(w);
  if (invalid)
    log.notes.push_back(fname + ": " + std::to_string(invalid) +
                        " sensor_combined messages mark the accelerometer invalid; the previous reading is used");
  if (before_accel)
    log.notes.push_back(fname + ": " + std::to_string(before_accel) + " IMU samples before the first valid accelerometer reading were dropped");
  if (nonfinite) log.notes.push_back(fname + ": " + std::to_string(nonfinite) + " sensor_combined messages with a non-finite gyro were dropped");
  return out;
}

// Appends kept samples. `last` set: drop repeats of it (sensor_combined holds the last
// magnetometer value between its updates; each sensor_mag message is a sample, repeats included).
void add_mag(Log& log, const LogOptions& opt, double t, const Eigen::Vector3d& m, size_t offset, Eigen::Vector3d* last,
             bool& have_last) {
  if (!last) {
    if (opt.keeps(t)) log.mag.push_back({t, opt.mag_axes.apply(m), line_of_offset(offset)});
    return;
  }
  Eigen::Vector3d& held = *last;
  const bool repeat = have_last && m == held;
  held = m;
  have_last = true;
  if (!opt.keeps(t)) return;
  if (repeat) ++log.held_mag_rows;
  else log.mag.push_back({t, opt.mag_axes.apply(m), line_of_offset(offset)});
}

/// What the firmware applied to magnetometer_ga: the CAL_MAG_PRIME slot's (else slot 0's) offsets,
/// scales and rotation as the log's parameters give them (PX4 sensors module of that era).
std::string applied_mag_calibration(const ulog::File& f) {
  const auto prime = f.parameters.find("CAL_MAG_PRIME");
  int slot = 0;
  for (int i = 0; i < 4 && prime != f.parameters.end(); ++i) {
    const auto id = f.parameters.find("CAL_MAG" + std::to_string(i) + "_ID");
    if (id != f.parameters.end() && id->second == prime->second && prime->second != 0) slot = i;
  }
  const std::string base = "CAL_MAG" + std::to_string(slot) + "_";
  std::string r;
  for (const char* name : {"XOFF", "YOFF", "ZOFF", "XSCALE", "YSCALE", "ZSCALE", "ROT"}) {
    const auto it = f.parameters.find(base + name);
    if (it == f.parameters.end()) continue;
    char v[48];
    std::snprintf(v, sizeof v, "%s%s=%.6g", r.empty() ? "" : " ", (base + name).c_str(), it->second);
    r += v;
  }
  return r.empty() ? "the log has no CAL_MAG parameters" : r;
}

// vehicle_magnetometer.magnetometer_ga: the field the sensors module corrected with the calibration
// of the device's slot (src/modules/sensors/vehicle_magnetometer/VehicleMagnetometer.cpp, Run:
// Correct(sensor_mag) - _calibration_estimator_bias, averaged over each publication). The slot's
// calibration is taken off again (ulog_calibration.hpp), which gives sensor_mag's own field; the
// estimator's in-flight bias is not logged with it and stays in. Without device_id (PX4 before
// v1.11, whose drivers calibrated) the field is read as logged.
std::string read_vehicle_magnetometer(const ulog::File& f, const ulog::Subscription& s, const std::string& fname,
                                      const LogOptions& opt, Log& log, std::array<std::string, 3>& columns) {
  using ulog::Basic;
  const auto* ts = field(s, "timestamp", Basic::UInt64, 1, fname);
  const auto* sample = field(s, "timestamp_sample", Basic::UInt64, 1, fname, true);
  const auto* mag = field(s, "magnetometer_ga", Basic::Float, 3, fname);
  const auto* dev = field(s, "device_id", Basic::UInt32, 1, fname, true);
  const uint32_t id0 = device_id_of(s);
  const Px4MagCalibration cal = px4_mag_calibration(f.parameters, id0, fname);
  uint32_t changed = 0, beyond = 0;
  bool have_last = false;
  double last_t = -INFINITY;
  for (const auto& d : s.data) {
    const double t = ulog::value_at(d.payload(), sample ? *sample : *ts, 0) * 1e-6;
    if (t < last_t)
      throw InputError(fname + ":" + std::to_string(f.offset_of(d)) + ": vehicle_magnetometer time goes backwards (" +
                       format_number(t, "%.6f") + " s after " + format_number(last_t, "%.6f") + " s)");
    last_t = t;
    if (dev && ulog::value_at(d.payload(), *dev, 0) != double(id0)) { ++changed; continue; }  // another sensor selected
    const Eigen::Vector3d m = vec3(d.payload(), *mag);
    const Eigen::Vector3d raw = dev && id0 ? px4_uncorrect(cal, m) : m;
    // sensor_mag holds floats: a field beyond them is no sensor's (a calibration that cannot be undone)
    if (!(raw.allFinite() && raw.cwiseAbs().maxCoeff() <= FLT_MAX)) { ++beyond; continue; }
    add_mag(log, opt, t, raw, f.offset_of(d), nullptr, have_last);
  }
  for (int i = 0; i < 3; ++i) columns[i] = "vehicle_magnetometer.magnetometer_ga[" + std::to_string(i) + "]";
  log.mag_instance = s.multi_id;
  if (id0) log.mag_device_id = id0;
  std::string note = fname + ": magnetometer: vehicle_magnetometer instance " + std::to_string(s.multi_id) +
                     (id0 ? ", device_id " + hex_id(id0) : "") + " (magnetometer_ga in gauss; this log has no sensor_mag), " +
                     std::to_string(log.mag.size()) + " samples; ";
  if (dev && id0)
    note += "the firmware's calibration un-applied (" + cal.describe +
            "): raw = SCALE^-1 ROT^T field + OFF (calibration::Magnetometer::Correct); the in-flight bias "
            "estimate the sensors module also subtracts is not logged here and stays in";
  else
    note += "already calibrated by the firmware (no device_id to find its CAL_MAGn slot): a calibration from it "
            "goes on top of the firmware's";
  log.notes.push_back(note);
  if (changed)
    log.warnings.push_back(fname + ": vehicle_magnetometer switched to another sensor in " + std::to_string(changed) +
                           " messages (device_id other than " + hex_id(id0) + "); those are left out");
  if (beyond)
    log.notes.push_back(fname + ": " + std::to_string(beyond) +
                        " vehicle_magnetometer messages whose field is not finite once un-applied were dropped");
  if (cal.power_compensated)
    log.warnings.push_back(fname + ": CAL_MAG_COMP_TYP with non-zero CAL_MAG" + std::to_string(cal.slot) +
                           "_*COMP: the firmware's power compensation is NOT un-applied (the log's throttle or "
                           "current is not read for it)");
  return "vehicle_magnetometer";
}

// Returns the check_log column names of the magnetometer axes, and a description for messages.
std::string read_mag(const ulog::File& f, const std::string& fname, const LogOptions& opt, Log& log,
                     std::array<std::string, 3>& columns) {
  using ulog::Basic;
  Eigen::Vector3d last = Eigen::Vector3d::Zero();
  bool have_last = false;
  if (const ulog::Subscription* s = pick(f, "sensor_mag", opt.mag_instance, fname)) {
    const auto* ts = field(*s, "timestamp", Basic::UInt64, 1, fname);
    const auto* sample = field(*s, "timestamp_sample", Basic::UInt64, 1, fname, true);
    const ulog::FieldRef* xyz[3] = {field(*s, "x", Basic::Float, 1, fname), field(*s, "y", Basic::Float, 1, fname),
                                    field(*s, "z", Basic::Float, 1, fname)};
    const auto* dev = field(*s, "device_id", Basic::UInt32, 1, fname, true);
    double last_t = -INFINITY;
    reserve_huge(log.mag, s->data.size(), true);
    MappedPayloads window(s->data, opt.mapped_file);
    for (const auto& d : s->data) {
      window(d);
      const std::string_view p = d.payload();
      const double t = ulog::value_at(p, sample ? *sample : *ts, 0) * 1e-6;
      if (t < last_t)
        throw InputError(fname + ":" + std::to_string(f.offset_of(d)) + ": sensor_mag time goes backwards (" +
                         format_number(t, "%.6f") + " s after " + format_number(last_t, "%.6f") + " s)");
      last_t = t;
      const Eigen::Vector3d m(ulog::value_at(p, *xyz[0], 0), ulog::value_at(p, *xyz[1], 0), ulog::value_at(p, *xyz[2], 0));
      if (m.allFinite()) add_mag(log, opt, t, m, f.offset_of(d), nullptr, have_last);
    }
    const std::string inst = "sensor_mag instance " + std::to_string(s->multi_id);
    for (int i = 0; i < 3; ++i) columns[i] = std::string("sensor_mag.") + "xyz"[i];
    log.mag_instance = s->multi_id;
    for (const auto& sub : f.subscriptions)
      if (sub.name == "sensor_mag" && std::find(log.mag_instances.begin(), log.mag_instances.end(), sub.multi_id) == log.mag_instances.end())
        log.mag_instances.push_back(sub.multi_id);
    if (dev && !s->data.empty()) log.mag_device_id = static_cast<std::uint32_t>(ulog::value_at(s->data[0].payload(), *dev, 0));
    char id[32] = "";
    if (dev && !s->data.empty()) std::snprintf(id, sizeof id, ", device_id 0x%X", unsigned(ulog::value_at(s->data[0].payload(), *dev, 0)));
    log.notes.push_back(fname + ": magnetometer: " + inst + id + " (x, y, z in gauss, " +
                        (sample ? "timestamp_sample" : "timestamp") + "), " + std::to_string(log.mag.size()) +
                        " samples; instances in the log: " + instances_of(f, "sensor_mag"));
    return inst;
  }
  if (const ulog::Subscription* s = pick(f, "vehicle_magnetometer", opt.mag_instance, fname))
    return read_vehicle_magnetometer(f, *s, fname, opt, log, columns);
  const ulog::Subscription* s = pick(f, "sensor_combined", -1, fname);
  const auto* mag = s ? field(*s, "magnetometer_ga", Basic::Float, 3, fname, true) : nullptr;
  if (!mag)
    throw DegenerateData(fname + ": no magnetometer stream: neither sensor_mag, vehicle_magnetometer nor "
                         "sensor_combined.magnetometer_ga is logged" + unreadable(f, "sensor_mag") +
                         unreadable(f, "vehicle_magnetometer"));
  const auto* ts = field(*s, "timestamp", Basic::UInt64, 1, fname);
  const auto* rel = field(*s, "magnetometer_timestamp_relative", Basic::Int32, 1, fname, true);
  for (const auto& d : s->data) {
    const double r = rel ? ulog::value_at(d.payload(), *rel, 0) : 0;
    const Eigen::Vector3d m = vec3(d.payload(), *mag);
    if (r == kRelativeTimestampInvalid || !m.allFinite()) continue;
    add_mag(log, opt, (ulog::value_at(d.payload(), *ts, 0) + r) * 1e-6, m, f.offset_of(d), &last, have_last);
  }
  for (int i = 0; i < 3; ++i) columns[i] = "sensor_combined.magnetometer_ga[" + std::to_string(i) + "]";
  log.notes.push_back(fname + ": magnetometer: sensor_combined.magnetometer_ga (this log has no sensor_mag), " +
                         std::to_string(log.mag.size()) + " distinct samples (" + std::to_string(log.held_mag_rows) +
                         " repeats of a held value dropped); it is already calibrated by the firmware (" +
                         applied_mag_calibration(f) + "), so a calibration from it applies to that field, not the raw "
                         "one: its export goes on top of these parameters, it does not replace them");
  return "sensor_combined.magnetometer_ga";
}

void warn_dropouts(const ulog::File& f, const std::string& fname, Log& log) {
  if (f.dropouts.empty()) return;
  double total = 0;
  std::string list;
  for (size_t i = 0; i < f.dropouts.size(); ++i) {
    total += f.dropouts[i].duration;
    if (i < 5)
      list += (i ? ", " : "") + format_number(f.dropouts[i].duration * 1e3, "%.0f") + " ms at " +
              format_number(f.dropouts[i].t, "%.3f") + " s";
  }
  log.notes.push_back(fname + ": " + std::to_string(f.dropouts.size()) + " logging dropout(s), " +
                         format_number(total, "%.3f") + " s in all (messages lost): " + list +
                         (f.dropouts.size() > 5 ? ", ..." : ""));
}

// What to set to log the magnetometer faster, for the rate warning and any refusal of a slow log.
std::string rate_advice(const ulog::File& f) {
  const auto p = f.parameters.find("SDLOG_PROFILE");
  const std::string now =
      p != f.parameters.end() ? " (this log: SDLOG_PROFILE = " + format_number(p->second, "%.0f") + ")" : "";
  return ". PX4 logs sensor_mag at 1 Hz by default: set the SDLOG_PROFILE bit 6 (sensor comparison, 10 Hz) or, "
         "where the firmware has it, bit 11 (high rate sensors, 100 Hz)" + now + ", reboot and record again";
}

/// read_imu, then read_mag: the magnetometer's samples and notes into `log` after the IMU's, and the
/// IMU's error first, as when they ran in turn. A long log reads them side by side (each into its
/// own fields); a short one in turn, the IMU's message views (8 B each) freed before the
/// magnetometer's samples are built, unless read_mag falls back to
/// sensor_combined.magnetometer_ga (no sensor_mag, no vehicle_magnetometer topic).
ImuRead read_imu_and_magnetometer(ulog::File& f, const std::string& fname, const LogOptions& opt, Log& log,
                                  std::array<std::string, 3>& mag_cols, std::string& source) {
  ImuRead imu;
  Log mag_part;
  std::exception_ptr imu_error, mag_error;
  const auto imu_reading = [&] {
    try {
      imu = read_imu(f, fname, opt, log);
    } catch (...) {
      imu_error = std::current_exception();
    }
  };
  const auto mag_reading = [&] {
    try {
      source = read_mag(f, fname, opt, mag_part, mag_cols);
    } catch (...) {
      mag_error = std::current_exception();
    }
  };
  const auto has_topic = [&f](const char* topic) {
    return std::any_of(f.subscriptions.begin(), f.subscriptions.end(), [topic](const ulog::Subscription& s) { return s.name == topic; });
  };
  const bool mag_topic = has_topic("sensor_mag") || has_topic("vehicle_magnetometer");
  const auto free_imu_views = [&] {
    if (mag_topic)
      for (ulog::Subscription& s : f.subscriptions)
        if (s.name == "sensor_combined") std::vector<ulog::DataMessage>().swap(s.data);
  };
  const bool long_log = std::any_of(f.subscriptions.begin(), f.subscriptions.end(), [](const ulog::Subscription& s) {
    return s.name == "sensor_combined" && s.data.size() >= kSideBySideSamples;
  });
  if (long_log) {
    run_in_parallel(imu_reading, mag_reading);
  } else {
    imu_reading();
    if (!imu_error) free_imu_views(), mag_reading();
  }
  if (imu_error) std::rethrow_exception(imu_error);
  if (mag_error) std::rethrow_exception(mag_error);
  if (long_log) free_imu_views();
  log.mag = std::move(mag_part.mag);
  log.held_mag_rows = mag_part.held_mag_rows;
  log.mag_instance = mag_part.mag_instance;
  log.mag_instances = std::move(mag_part.mag_instances);
  log.mag_device_id = mag_part.mag_device_id;
  log.notes.insert(log.notes.end(), mag_part.notes.begin(), mag_part.notes.end());
  log.warnings.insert(log.warnings.end(), mag_part.warnings.begin(), mag_part.warnings.end());
  return imu;
}

}  // namespace

bool is_ulog(std::string_view bytes) { return bytes.size() >= 7 && std::memcmp(bytes.data(), "ULog\x01\x12\x35", 7) == 0; }

Log parse_ulog(std::string_view bytes, const std::string& name, const LogOptions& opt) {
  detail::validate_options(opt);
  std::string fname;  // one line whatever the path
  for (char c : name) fname += (static_cast<unsigned char>(c) < 0x20) ? '?' : c;
  ulog::File f = ulog::read(bytes, fname, opt.mapped_file);
  Log log;
  log.path = name;
  log.gyro_axes = opt.gyro_axes;
  log.notes = f.notes;
  // FRD body axes (PX4 msg/SensorCombined.msg): x points forward.
  log.reading = reading_of(opt, GyroUnits::RadPerSec, AccelUnits::MetersPerSec2, "+x");
  log.firmware = "px4";
  log.parameters = f.parameters;
  if (f.version > 1) log.warnings.push_back(fname + ": ULog version " + std::to_string(f.version) + " (this reader knows 1); read anyway");
  std::array<std::string, 3> mag_cols;
  std::string source;
  const ImuRead imu = read_imu_and_magnetometer(f, fname, opt, log, mag_cols, source);
  log.field_units = resolve_mag_units(opt.mag_units, "gauss", fname);  // msg/SensorMag.msg, and sensor_combined.magnetometer_ga
  log.source = "ulog " + source;
  warn_dropouts(f, fname, log);
  read_ulog_extra_streams(f, fname, log);
  if (log.imu.empty() && log.fc_attitude.size() < 2)
    throw DegenerateData(fname + ": no sensor_combined data: the log has no IMU stream to read, nor vehicle_attitude" +
                         unreadable(f, "sensor_combined"));
  if (log.imu.empty())
    log.notes.push_back(fname + ": no sensor_combined data: the flight controller's attitude (vehicle_attitude) stands in for the gyro");
  const auto rot = f.parameters.find("SENS_BOARD_ROT");
  if (source != "sensor_combined.magnetometer_ga" && rot != f.parameters.end() && rot->second != 0)
    log.notes.push_back(fname + ": SENS_BOARD_ROT = " + format_number(rot->second, "%.0f") +
                           ": the magnetometer is read in its sensor frame, "
                           "sensor_combined in the body frame (PX4 msg/SensorMag.msg, SensorCombined.msg): S takes the "
                           "rotation between them in, so apply it to sensor_mag as logged");
  log.data_rows = static_cast<int>(std::min<size_t>(log.imu.size() + log.mag.size(), INT_MAX));
  try {
    detail::check_firmware_streams(log, fname, source, opt, rate_advice(f));
  } catch (const DegenerateData& e) {
    if (!opt.keep_degenerate) throw;
    log.refusal = e.what();
    return log;
  }

  detail::CheckContext ctx{fname, GyroUnits::RadPerSec, AccelUnits::MetersPerSec2, {}, opt.allow_saturation, imu.outside > 0};
  for (int i = 0; i < 3; ++i) {
    ctx.columns[i] = "sensor_combined.gyro_rad[" + std::to_string(opt.gyro_axes.source[i]) + "]";
    ctx.columns[3 + i] = "sensor_combined.accelerometer_m_s2[" + std::to_string(opt.accel_axes.source[i]) + "]";
    ctx.columns[6 + i] = mag_cols[opt.mag_axes.source[i]];
  }
  detail::check_log(log, imu.readings_are_imu ? nullptr : &imu.readings, ctx);
  return log;
}

}  // namespace ironcal::app
