// From DataFlash messages to the Log of log.hpp. Frames and units, checked in ArduPilot (see
// docs/logs.md "ArduPilot DataFlash"): IMU GyrX..Z (rad/s) and AccX..Z (m/s²) are in the FRD body
// frame; at rest level the accelerometer reads (0, 0, -g): the simulator builds it so,
// accel_body = dcm.transposed() * (accel_earth + Vector3f(0, 0, -GRAVITY_MSS)) (libraries/SITL
// SIM_*.cpp update()), and AP_InertialSensor_HIL starts with _accel = (0, 0, -GRAVITY_MSS); the
// sample logs read a median AccZ of -9.85 and -9.64 m/s². Up is -z, so that is +g on the up axis:
// specific force as ironcal means it, no flip. MAG MagX..Z is compass.get_field(), milligauss,
// AFTER AP_Compass_Backend::correct_field (offsets, SCALE, the DIA/ODI matrix, the motor offset:
// io/ardupilot_compass.hpp); this reader takes all of it off again, since S applies to the field
// the sensor gave.
#include "io/dataflash.hpp"

#include "io/ardupilot_compass.hpp"
#include "io/dataflash_aux.hpp"
#include "io/dataflash_reader.hpp"
#include "io/text.hpp"
#include "util/errors.hpp"
#include "util/memory.hpp"

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstring>

namespace ironcal::app {

namespace {

namespace df = dataflash;

// One sensor's messages: IMU, IMU2, .. (old layout) or one value of the instance column I.
struct SensorStream {
  const df::Format* fmt = nullptr;
  int instance = 0;  // 0-based: IMU = 0, IMU2 = 1, or the value of I
  std::string label;
  std::vector<const df::Message*> msgs;
};

// Why no stream of `base` could be read, where its FMT was inconsistent: InputError naming it.
void refuse_skipped(const df::File& f, const std::string& base, const std::string& fname) {
  for (const auto& [type, s] : f.skipped)
    if (s.name.rfind(base, 0) == 0 && s.name.size() <= base.size() + 1)
      throw InputError(fname + ":" + std::to_string(s.offset) + ": " + s.name + " (type " + std::to_string(type) +
                       ") cannot be read: " + s.why);
}

std::vector<SensorStream> streams(const df::File& f, const std::string& base, const std::string& fname) {
  std::vector<SensorStream> out;
  for (int k = 0; k < 9; ++k) {
    const df::Format* fmt = df::find(f, k ? base + std::to_string(k + 1) : base);
    const auto it = fmt ? f.messages.find(fmt->type) : f.messages.end();
    if (it == f.messages.end()) continue;
    const df::Column* inst = df::column(*fmt, "I");
    for (const auto& m : it->second) {
      const double v = inst ? df::value(m, *inst) : k;
      if (!(v >= 0 && v <= 255))  // ArduPilot logs instances as uint8
        throw InputError(fname + ":" + std::to_string(m.offset) + ": " + fmt->name +
                         " instance I = " + format_number(v, "%.6g") + " is not an instance number (0 to 255)");
      const int i = static_cast<int>(v);
      auto s =
          std::find_if(out.begin(), out.end(), [&](const SensorStream& x) { return x.fmt == fmt && x.instance == i; });
      if (s == out.end()) {
        out.push_back({fmt, i, inst ? fmt->name + " I=" + std::to_string(i) : fmt->name, {}});
        s = out.end() - 1;
      }
      s->msgs.push_back(&m);
    }
  }
  if (out.empty()) refuse_skipped(f, base, fname);
  return out;
}

std::string list(const std::vector<SensorStream>& ss) {
  std::string out;
  for (const auto& s : ss) out += (out.empty() ? "" : ", ") + s.label + " (" + std::to_string(s.msgs.size()) + ")";
  return out;
}

const df::Column& need(const df::Format& fmt, const std::string& col, const std::string& fname) {
  const df::Column* c = df::column(fmt, col);
  if (!c) throw InputError(fname + ":" + std::to_string(fmt.offset) + ": " + fmt.name + " has no column " + col);
  return *c;
}

// TimeUS (µs) or, in old logs, TimeMS (ms).
struct Clock {
  const df::Column* col;
  double scale;
};
Clock clock_of(const df::Format& fmt, const std::string& fname) {
  if (const df::Column* c = df::column(fmt, "TimeUS")) return {c, 1e-6};
  if (const df::Column* c = df::column(fmt, "TimeMS")) return {c, 1e-3};
  throw InputError(fname + ":" + std::to_string(fmt.offset) + ": " + fmt.name + " has neither TimeUS nor TimeMS");
}

Eigen::Vector3d vec3(const df::Message& m, const df::Column* const c[3]) {
  return {df::value(m, *c[0]), df::value(m, *c[1]), df::value(m, *c[2])};
}

std::array<const df::Column*, 3> xyz(const df::Format& fmt, const std::string& stem, const std::string& fname,
                                     bool optional = false) {
  std::array<const df::Column*, 3> c{};
  for (int i = 0; i < 3; ++i) {
    const std::string n = stem + "XYZ"[i];
    c[i] = optional ? df::column(fmt, n) : &need(fmt, n, fname);
  }
  return c[0] && c[1] && c[2] ? c : std::array<const df::Column*, 3>{};
}

size_t read_imu(const df::File& f, const std::string& fname, const LogOptions& opt, Log& log) {
  const auto ss = streams(f, "IMU", fname);
  const auto best = std::max_element(ss.begin(), ss.end(), [](auto& a, auto& b) { return a.msgs.size() < b.msgs.size(); });
  if (best == ss.end() || best->msgs.empty()) return 0;  // parse_dataflash: the log's attitude may stand in
  const df::Format& fm = *best->fmt;
  const Clock clk = clock_of(fm, fname);
  const auto gyr = xyz(fm, "Gyr", fname), acc = xyz(fm, "Acc", fname);
  const double sign = opt.accel_sign == AccelSign::Gravity ? -1.0 : 1.0;
  double last_t = -INFINITY;
  size_t outside = 0, nonfinite = 0;
  reserve_huge(log.imu, best->msgs.size(), true);  // sized once: growing it copies and faults in fresh pages
  for (const df::Message* m : best->msgs) {
    const double t = df::value(*m, *clk.col) * clk.scale;
    if (t < last_t)
      throw InputError(fname + ":" + std::to_string(m->offset) + ": " + fm.name + " time goes backwards (" +
                       format_number(t, "%.6f") + " s after " + format_number(last_t, "%.6f") + " s)");
    last_t = t;
    const Eigen::Vector3d g = vec3(*m, gyr.data()), a = vec3(*m, acc.data());
    if (!g.allFinite() || !a.allFinite()) { ++nonfinite; continue; }
    if (!opt.keeps(t)) { ++outside; continue; }
    log.imu.push_back({t, opt.gyro_axes.apply(g), opt.accel_axes.apply(a) * sign, line_of_offset(m->offset)});
  }
  const double t0 = log.imu.empty() ? 0 : log.imu.front().t, t1 = log.imu.empty() ? 0 : log.imu.back().t;
  log.notes.push_back(fname + ": IMU: " + best->label + ", " + std::to_string(log.imu.size()) + " samples, " +
                         format_number(mean_rate_hz(log.imu.size(), t0, t1)) + " Hz (GyrX..Z rad/s, AccX..Z m/s², " +
                         (clk.scale == 1e-3 ? "TimeMS" : "TimeUS") + "); streams in the log: " + list(ss));
  if (nonfinite) log.notes.push_back(fname + ": " + std::to_string(nonfinite) + " IMU messages with a non-finite value were dropped");
  return outside;
}

double param(const df::File& f, const std::string& n, double dflt) {
  const auto it = f.parameters.find(n);
  return it == f.parameters.end() ? dflt : it->second;
}

// The parameter set of MAG instance i (ardupilot_state_index).
int state_index(const df::File& f, int priority) { return ardupilot_state_index(f.parameters, priority); }

// ArduCopter before 3.5 added the motor offset before the DIA/ODI matrix (ardupilot_compass.hpp);
// its MAG message logs TimeMS or a firmware text "V3.x".
bool motor_after_iron(const df::File& f, const Clock& clk) {
  if (clk.scale == 1e-3) return false;
  for (const auto& t : f.texts) {
    int major = 0, minor = 0;
    const size_t v = t.find(" V");
    if (v != std::string::npos && std::sscanf(t.c_str() + v + 2, "%d.%d", &major, &minor) == 2 &&
        (t.find("Copter") != std::string::npos || t.find("Plane") != std::string::npos || t.find("Rover") != std::string::npos))
      return major > 3 || (major == 3 && minor >= 5);
  }
  return true;
}

struct Unapply {
  ArduPilotCompass cal;
  std::array<const df::Column*, 3> ofs{}, mot{};
  std::array<bool, 3> have_param{};
  double ofs_min[3] = {INFINITY, INFINITY, INFINITY}, ofs_max[3] = {-INFINITY, -INFINITY, -INFINITY};
  double mot_max = 0;
  size_t param_used = 0;
  std::string soft_params;  // the DIA/ODI/SCALE values that are not the identity
};

// The offset correct_field added on one axis: the logged one (int16, cut toward zero), or the
// parameter's exact value where it rounds to the logged one.
double offset_of(Unapply& u, const df::Message& m, int i) {
  const double p = u.cal.offsets[i];
  if (!u.ofs[0]) return p;
  const double logged = df::value(m, *u.ofs[i]);
  if (u.have_param[i] && std::trunc(p) == logged) { ++u.param_used; return p; }
  return logged;
}

Eigen::Vector3d raw_field(Unapply& u, const df::Message& m, const Eigen::Vector3d& logged) {
  ArduPilotCompass c = u.cal;
  Eigen::Vector3d mot = Eigen::Vector3d::Zero();
  for (int i = 0; i < 3; ++i) {
    c.offsets[i] = offset_of(u, m, i);
    if (u.mot[0]) mot[i] = df::value(m, *u.mot[i]);
    u.ofs_min[i] = std::min(u.ofs_min[i], c.offsets[i]);
    u.ofs_max[i] = std::max(u.ofs_max[i], c.offsets[i]);
    u.mot_max = std::max(u.mot_max, std::abs(mot[i]));
  }
  return ardupilot_uncorrect_field(c, logged, mot);
}

std::string describe(const Unapply& u, const std::string& sfx) {
  std::string r;
  for (int i = 0; i < 3; ++i)
    r += (i ? ", " : "") + (u.ofs_min[i] == u.ofs_max[i]
                                ? format_number(u.ofs_min[i], "%.6g")
                                : format_number(u.ofs_min[i], "%.6g") + ".." + format_number(u.ofs_max[i], "%.6g"));
  std::string src = u.ofs[0] ? "the logged OfsX..Z" : "COMPASS_OFS" + sfx + "_X..Z (the message logs no offsets)";
  if (u.ofs[0] && u.param_used) src += " (COMPASS_OFS" + sfx + "_* where it rounds to them)";
  std::string w = "un-applied the firmware's calibration: offsets (" + src + ": " + r + " mG)";
  if (!u.soft_params.empty()) w += ", soft iron" + u.soft_params;
  if (u.mot[0])
    w += ", motor compensation (the logged " + u.mot[0]->name.substr(0, u.mot[0]->name.size() - 1) + "X..Z, up to " +
         format_number(u.mot_max, "%.6g") + " mG)";
  w += u.cal.motor_after_iron ? ": raw = IRON^-1 (logged - motor) / SCALE - offsets"
                              : ": raw = IRON^-1 logged - offsets - motor (ArduCopter < 3.5 order)";
  return w + " (AP_Compass_Backend::correct_field)";
}

Unapply plan_unapply(const df::File& f, const df::Format& fm, int priority, const Clock& clk, const std::string& fname,
                     Log& log) {
  Unapply u;
  u.ofs = xyz(fm, "Ofs", fname, true);
  u.mot = xyz(fm, "MOfs", fname, true);
  if (!u.mot[0]) u.mot = xyz(fm, "MO", fname, true);
  const int s = state_index(f, priority);
  u.cal = ardupilot_compass(f.parameters, s, motor_after_iron(f, clk));
  const char* axes[3] = {"X", "Y", "Z"};
  for (int i = 0; i < 3; ++i) u.have_param[i] = f.parameters.count(ardupilot_compass_param("OFS", s, axes[i])) > 0;
  if (has_soft_iron(u.cal)) {
    for (const char* n : {"DIA", "ODI"})
      for (const char* a : {"X", "Y", "Z"})
        if (const auto it = f.parameters.find(ardupilot_compass_param(n, s, a)); it != f.parameters.end())
          u.soft_params += " " + it->first + "=" + format_number(it->second, "%.6g");
    if (u.cal.scale != 1)
      u.soft_params += " " + ardupilot_compass_param("SCALE", s, "") + "=" + format_number(u.cal.scale, "%.6g");
  }
  if (std::abs(u.cal.iron.determinant()) < 1e-3)
    throw InputError(fname + ": PARM: the COMPASS DIA/ODI matrix of compass " + std::to_string(s + 1) + " is singular (" +
                     u.soft_params + " ): the raw field cannot be recovered from MAG");
  const std::string sfx = s ? std::to_string(s + 1) : "";
  bool mot_param = false;
  for (const char* a : {"_X", "_Y", "_Z"}) mot_param |= param(f, "COMPASS_MOT" + sfx + a, 0) != 0;
  if (!u.mot[0] && param(f, "COMPASS_MOTCT", 0) != 0 && mot_param)
    log.warnings.push_back(fname + ": MAG: COMPASS_MOTCT = " + format_number(param(f, "COMPASS_MOTCT", 0), "%.0f") +
                           " with non-zero COMPASS_MOT" + sfx +
                           "_*, but the message logs no motor offsets: the motor compensation is NOT un-applied");
  return u;
}

// What LOG_BITMASK says of a log without MAG messages: the compass bit of the vehicle's logging
// mask (MASK_LOG_COMPASS: ArduCopter/defines.h 1<<13, ArduPlane/defines.h 1<<10, Rover/defines.h
// 1<<11, the same from Copter 3.1 on), clear or set. Empty where the vehicle or the mask is unknown.
std::string compass_logging_advice(const df::File& f, const std::string& firmware) {
  const auto mask = f.parameters.find("LOG_BITMASK");
  if (mask == f.parameters.end() || !(mask->second >= 0) || mask->second >= 4294967296.0) return "";
  int bit = -1;
  std::string vehicle;
  for (const auto& [name, b] : {std::pair<const char*, int>{"Copter", 13}, {"Plane", 10}, {"Rover", 11}})
    if (firmware.find(name) != std::string::npos) bit = b, vehicle = name;
  if (bit < 0) return "";
  const auto bits = static_cast<uint32_t>(mask->second);
  const std::string which = " (bit " + std::to_string(bit) + ", MASK_LOG_COMPASS of Ardu" + vehicle + ")";
  if (bits & (uint32_t(1) << bit))
    return ": LOG_BITMASK = " + format_number(mask->second, "%.0f") + " logs the compass" + which +
           ", yet no MAG message was written: check that the compass is detected, and record again";
  return ": LOG_BITMASK = " + format_number(mask->second, "%.0f") + " leaves the compass out" + which +
         ": set that bit, and record again";
}

// Returns the check_log column names of the magnetometer axes.
std::array<std::string, 3> read_mag(const df::File& f, const std::string& fname, const LogOptions& opt, Log& log) {
  const auto ss = streams(f, "MAG", fname);
  for (const auto& x : ss) log.mag_instances.push_back(x.instance);
  const SensorStream* s = nullptr;
  for (const auto& x : ss)
    if (opt.mag_instance >= 0 ? x.instance == opt.mag_instance : (!s || x.msgs.size() > s->msgs.size())) s = &x;
  if (opt.mag_instance >= 0 && !s && !ss.empty())
    throw InputError(fname + ": --mag " + std::to_string(opt.mag_instance) + ": the MAG streams are " + list(ss));
  if (!s || s->msgs.empty())
    throw DegenerateData(fname + ": no MAG messages: the log has no magnetometer stream to read" +
                         compass_logging_advice(f, log.firmware_version));
  const df::Format& fm = *s->fmt;
  const Clock clk = clock_of(fm, fname);
  const auto mag = xyz(fm, "Mag", fname);
  const df::Column* health = df::column(fm, "Health");
  Unapply u = plan_unapply(f, fm, s->instance, clk, fname, log);
  const int si = state_index(f, s->instance);
  const std::string sfx = si ? std::to_string(si + 1) : "";
  size_t zero = 0, unhealthy = 0;
  double last_t = -INFINITY;
  reserve_huge(log.mag, s->msgs.size(), true);
  for (const df::Message* m : s->msgs) {
    const double t = df::value(*m, *clk.col) * clk.scale;
    if (t < last_t)
      throw InputError(fname + ":" + std::to_string(m->offset) + ": " + fm.name + " time goes backwards (" +
                       format_number(t, "%.6f") + " s after " + format_number(last_t, "%.6f") + " s)");
    last_t = t;
    const Eigen::Vector3d logged = vec3(*m, mag.data());
    if (health && df::value(*m, *health) == 0) { ++unhealthy; continue; }
    if (logged.isZero(0)) { ++zero; continue; }  // int16 (0, 0, 0): the compass gave nothing
    if (!opt.keeps(t)) continue;
    log.mag.push_back({t, opt.mag_axes.apply(raw_field(u, *m, logged)), line_of_offset(m->offset)});
  }
  if (zero == s->msgs.size())
    throw DegenerateData(fname + ": every one of the " + std::to_string(zero) + " " + s->label +
                         " messages reads (0, 0, 0) mG: the compass gave no data in this log (COMPASS_USE" + sfx +
                         " = " + format_number(param(f, "COMPASS_USE" + sfx, NAN), "%.0f") +
                         "); record again with the compass working");
  log.field_units = resolve_mag_units(opt.mag_units, "mGauss", fname);  // MAG.MagX..Z: int16 milligauss
  log.source = "dataflash " + s->label;
  log.mag_instance = s->instance;
  const double t0 = log.mag.empty() ? 0 : log.mag.front().t, t1 = log.mag.empty() ? 0 : log.mag.back().t;
  log.notes.push_back(fname + ": magnetometer: " + s->label + " (MagX..Z in milligauss), " +
                      std::to_string(log.mag.size()) + " samples, " +
                      format_number(mean_rate_hz(log.mag.size(), t0, t1)) + " Hz on average; streams in the log: " + list(ss));
  log.notes.push_back(fname + ": MAG: " + describe(u, sfx));
  if (zero) log.notes.push_back(fname + ": " + std::to_string(zero) + " MAG messages reading (0, 0, 0) were dropped (no compass data)");
  if (unhealthy) log.notes.push_back(fname + ": " + std::to_string(unhealthy) + " MAG messages marked unhealthy (Health = 0) were dropped");
  for (const auto& [n, v] : f.parameter_changes)
    if (n.rfind("COMPASS_", 0) == 0)
      log.warnings.push_back(fname + ": PARM " + n + " changes during the log (to " + format_number(v, "%.6g") +
                             "); the first value is used");
  std::array<std::string, 3> cols;
  for (int i = 0; i < 3; ++i) cols[i] = fm.name + "." + mag[i]->name;
  return cols;
}

// PX4's sdlog2 (.px4log) frames its messages as DataFlash does but writes no FMT of FMT and its
// own types (src/modules/sdlog2/sdlog2_messages.h: TIME "StartTime", VER "Arch,FwGit", IMU
// "AccX,..,GyroX,..,MagX,.." without a time column).
void refuse_sdlog2(const df::File& f, const std::string& fname) {
  const df::Format* time = df::find(f, "TIME");
  const df::Format* ver = df::find(f, "VER");
  const df::Format* hit = time && df::column(*time, "StartTime") ? time : ver && df::column(*ver, "FwGit") ? ver : nullptr;
  if (!hit) return;
  throw InputError(fname + ":" + std::to_string(hit->offset) + ": a PX4 sdlog2 log (.px4log: FMT of " + hit->name +
                   " with " + (hit == time ? "StartTime" : "FwGit") +
                   "), which ironcal does not read: PX4 logs ULog (.ulg) from v1.5 on; record one, or convert this "
                   "log to a log CSV");
}

// What to set to log MAG faster, for the rate warning and any refusal of a slow log. The vehicles
// read the compass at 10 Hz (ArduCopter update_batt_compass, ArduPlane and Rover update_compass,
// in their scheduler tables) and Compass::read writes MAG at each read (AP_Compass.cpp); MAG is a
// streaming message (AP_Compass/LogStructure.h), so the logger's limits LOG_FILE_RATEMAX,
// LOG_BLK_RATEMAX, LOG_MAV_RATEMAX and, disarmed, LOG_DARM_RATEMAX (Hz, 0 none; AP_Logger.cpp)
// thin it.
std::string rate_advice(const df::File& f) {
  std::string limits;
  for (const char* n : {"LOG_FILE_RATEMAX", "LOG_BLK_RATEMAX", "LOG_MAV_RATEMAX", "LOG_DARM_RATEMAX"})
    if (const auto it = f.parameters.find(n); it != f.parameters.end() && it->second > 0 && it->second < 10)
      limits += (limits.empty() ? "" : ", ") + std::string(n) + " = " + format_number(it->second, "%.6g");
  const std::string now = limits.empty() ? " (this log sets none of them below 10 Hz: its MAG messages were lost)"
                                         : " (this log: " + limits + ")";
  return ". ArduPilot logs MAG at the 10 Hz it reads the compass unless the logger's rate limit is lower: set "
         "LOG_FILE_RATEMAX (LOG_BLK_RATEMAX on a flash chip, LOG_DARM_RATEMAX while disarmed) to 0 or at least 10" +
         now + ", and record again";
}

}  // namespace

bool is_dataflash(std::string_view b) {
  return b.size() >= 3 && static_cast<unsigned char>(b[0]) == df::kHead1 && static_cast<unsigned char>(b[1]) == df::kHead2 &&
         static_cast<uint8_t>(b[2]) == df::kFmtType;
}

Log parse_dataflash(std::string_view bytes, const std::string& name, const LogOptions& opt) {
  detail::validate_options(opt);
  std::string fname;  // one line whatever the path
  for (char c : name) fname += (static_cast<unsigned char>(c) < 0x20) ? '?' : c;
  const df::File f = df::read(bytes, fname);
  Log log;
  log.path = name;
  log.gyro_axes = opt.gyro_axes;
  refuse_sdlog2(f, fname);
  log.notes = f.notes;
  // FRD body axes (ArduPilot AP_AHRS): x points forward.
  log.reading = reading_of(opt, GyroUnits::RadPerSec, AccelUnits::MetersPerSec2, "+x");
  log.firmware = "ardupilot";
  log.parameters = f.parameters;
  for (const auto& t : f.texts)
    if (t.find("Copter") != std::string::npos || t.find("Plane") != std::string::npos || t.find("Rover") != std::string::npos) {
      log.notes.push_back(fname + ": firmware: " + t);
      if (log.firmware_version.empty()) log.firmware_version = t;
    }
  const size_t outside = read_imu(f, fname, opt, log);
  read_dataflash_extra_streams(f, fname, log);
  if (log.imu.empty() && log.fc_attitude.size() < 2)
    throw DegenerateData(fname + ": no IMU messages: the log has no IMU stream to read, nor an attitude estimate (XKQ, NKQ, ATT)");
  if (log.imu.empty())
    log.notes.push_back(fname + ": no IMU messages: the flight controller's attitude stands in for the gyro");
  std::array<std::string, 3> mag_cols;
  try {
    mag_cols = read_mag(f, fname, opt, log);
    log.data_rows = static_cast<int>(std::min<size_t>(log.imu.size() + log.mag.size(), INT_MAX));
    detail::check_firmware_streams(log, fname, "MAG", opt, rate_advice(f));
  } catch (const DegenerateData& e) {
    if (!opt.keep_degenerate) throw;
    log.refusal = e.what();
    return log;
  }

  detail::CheckContext ctx{fname, GyroUnits::RadPerSec, AccelUnits::MetersPerSec2, {}, opt.allow_saturation, outside > 0};
  for (int i = 0; i < 3; ++i) {
    ctx.columns[i] = std::string("IMU.Gyr") + "XYZ"[opt.gyro_axes.source[i]];
    ctx.columns[3 + i] = std::string("IMU.Acc") + "XYZ"[opt.accel_axes.source[i]];
    ctx.columns[6 + i] = mag_cols[opt.mag_axes.source[i]];
  }
  detail::check_log(log, nullptr, ctx);
  return log;
}

}  // namespace ironcal::app
