// Layouts of ArduPilot 4.5.5 (THISFIRMWARE "V4.5.5"), each the LOG_STRUCTURE entry's name,
// format, labels, units and multipliers: libraries/AP_Logger/LogStructure.h (FMT, PARM, MSG, UNIT,
// MULT, FMTU, MAG), libraries/AP_InertialSensor/LogStructure.h (IMU), libraries/AP_BattMonitor/
// LogStructure.h (BAT), libraries/AP_GPS/LogStructure.h (GPS). The values are filled as the
// writers there fill them: AP_InertialSensor::Write_IMU_instance, AP_Logger::Write_Compass_instance
// (LogFile.cpp: (int16_t) casts of get_field(), get_offsets(), get_motor_offsets()),
// AP_BattMonitor_Backend::Log_Write_BAT (temperature in centidegrees, consumed mAh),
// AP_GPS::Write_GPS (Location lat/lng in 1e-7 degrees, alt in cm, hdop × 100).
#include "io/dataflash_write.hpp"

#include "io/dataflash_reader.hpp"
#include "io/log_write.hpp"
#include "util/errors.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace ironcal::app {

namespace {

struct Layout {
  uint8_t type;
  const char *name, *format, *labels, *units, *mults;
};

// Type numbers come from the LogMessages enum and differ between builds (readers go by the FMT);
// FMT is always 128 and PARM is LOG_PARAMETER_MSG = 32.
constexpr Layout kFmt{128, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns", "-b---", "-----"};
constexpr Layout kParm{32, "PARM", "QNff", "TimeUS,Name,Value,Default", "s---", "F---"};
constexpr Layout kMsg{33, "MSG", "QZ", "TimeUS,Message", "s-", "F-"};
constexpr Layout kUnit{34, "UNIT", "QbZ", "TimeUS,Id,Label", "s--", "F--"};
constexpr Layout kMult{35, "MULT", "Qbd", "TimeUS,Id,Mult", "s--", "F--"};
constexpr Layout kFmtu{36, "FMTU", "QBNN", "TimeUS,FmtType,UnitIds,MultIds", "s---", "F---"};
constexpr Layout kImu{130, "IMU", "QBffffffIIfBBHH", "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,EG,EA,T,GH,AH,GHz,AHz",
                      "s#EEEooo--O--zz", "F-000000-----00"};
constexpr Layout kMag{37, "MAG", "QBhhhhhhhhhBI", "TimeUS,I,MagX,MagY,MagZ,OfsX,OfsY,OfsZ,MOX,MOY,MOZ,Health,S",
                      "s#GGGGGGGGG-s", "F-CCCCCCCCC-F"};
constexpr Layout kBat{38, "BAT", "QBfffffcfBBB", "TimeUS,Inst,Volt,VoltR,Curr,CurrTot,EnrgTot,Temp,Res,RemPct,H,SH",
                      "s#vvAaXOw%-%", "F-000C0?0000"};
// EKF3's attitude (libraries/AP_NavEKF3/LogStructure.h, log_XKQ): body → NED quaternion of core C.
constexpr Layout kXkq{40, "XKQ", "QBffff", "TimeUS,C,Q1,Q2,Q3,Q4", "s#----", "F-????"};
constexpr Layout kGps{39, "GPS", "QBBIHBcLLeffffB", "TimeUS,I,Status,GMS,GWk,NSats,HDop,Lat,Lng,Alt,Spd,GCrs,VZ,Yaw,U",
                      "s#-s-S-DUmnhnh-", "F--C-0BGGB000--"};

// The units and multipliers these layouts use (AP_Logger/LogStructure.h log_Units, log_Multipliers).
constexpr std::pair<char, const char*> kUnits[] = {{'-', ""},          {'#', "instance"}, {'s', "s"},       {'E', "rad/s"},
                                                   {'o', "m/s/s"},     {'O', "degC"},     {'z', "Hz"},      {'G', "Gauss"},
                                                   {'v', "V"},         {'A', "A"},        {'a', "Ah"},      {'X', "W.h"},
                                                   {'w', "Ohm"},       {'%', "%"},        {'S', "satellites"},
                                                   {'D', "deglatitude"}, {'U', "deglongitude"}, {'m', "m"},  {'n', "m/s"},
                                                   {'h', "degheading"}, {'b', "B"}};
constexpr std::pair<char, double> kMults[] = {{'-', 0}, {'?', 1}, {'0', 1e0}, {'B', 1e-2}, {'C', 1e-3}, {'F', 1e-6}, {'G', 1e-7}};

constexpr double kBatteryResistance = 0.02;  // Ω: a 4S pack sagging from 16.8 V with the current
constexpr double kBatteryFull = 16.8, kBatteryCapacityMah = 5000;

// One message of a layout, its columns given in order: numbers as the C type stores them (the
// scaled characters c, C, e, E, L take the stored integer), text for n, N, Z.
class Message {
 public:
  explicit Message(const Layout& l) : layout_(l) {
    body_ = "\xA3\x95";
    body_.push_back(static_cast<char>(l.type));
  }
  Message& operator<<(double v) {
    const char c = next();
    const auto whole = [&](double lo, double hi) {
      if (!std::isfinite(v))
        throw InputError(std::string(layout_.name) + ": a value that is not a finite number cannot be logged as " + c);
      if (!(v == std::trunc(v) && v >= lo && v <= hi))
        throw std::logic_error(std::string("dataflash_write: ") + layout_.name + " column " + c + " takes an integer in range");
      return v;
    };
    switch (c) {
      case 'b': put_le<int8_t>(body_, static_cast<int8_t>(whole(-128, 127))); break;
      case 'B': case 'M': put_le<uint8_t>(body_, static_cast<uint8_t>(whole(0, 255))); break;
      case 'h': case 'c': put_le<int16_t>(body_, static_cast<int16_t>(whole(-32768, 32767))); break;
      case 'H': case 'C': put_le<uint16_t>(body_, static_cast<uint16_t>(whole(0, 65535))); break;
      case 'i': case 'e': case 'L': put_le<int32_t>(body_, static_cast<int32_t>(whole(-2147483648.0, 2147483647.0))); break;
      case 'I': case 'E': put_le<uint32_t>(body_, static_cast<uint32_t>(whole(0, 4294967295.0))); break;
      case 'f': put_le<float>(body_, static_cast<float>(v)); break;
      case 'd': put_le<double>(body_, v); break;
      // The whole range of the C type, so that every time the reader accepts is written again: 2^63
      // and 2^64 themselves do not fit (the largest doubles below them do).
      case 'q': put_le<int64_t>(body_, static_cast<int64_t>(whole(-9223372036854775808.0, 9223372036854774784.0))); break;
      case 'Q': put_le<uint64_t>(body_, static_cast<uint64_t>(whole(0, 18446744073709549568.0))); break;
      default: throw std::logic_error(std::string("dataflash_write: ") + layout_.name + " column " + c + " is not a number");
    }
    return *this;
  }
  Message& operator<<(const std::string& s) {
    const char c = next();
    if (c != 'n' && c != 'N' && c != 'Z')
      throw std::logic_error(std::string("dataflash_write: ") + layout_.name + " column " + c + " is not text");
    put_text(body_, s, dataflash::char_size(c));
    return *this;
  }
  Message& operator<<(const char* s) { return *this << std::string(s); }
  std::string bytes() const {
    if (layout_.format[column_] != '\0') throw std::logic_error(std::string("dataflash_write: ") + layout_.name + " is missing columns");
    return body_;
  }

 private:
  char next() {
    const char c = layout_.format[column_];
    if (c == '\0') throw std::logic_error(std::string("dataflash_write: too many columns for ") + layout_.name);
    ++column_;
    return c;
  }
  Layout layout_;
  std::string body_;
  size_t column_ = 0;
};

size_t length_of(const Layout& l) {
  size_t n = dataflash::kHeaderBytes;
  for (const char* c = l.format; *c; ++c) n += dataflash::char_size(*c);
  return n;
}

double us(double t_s) { return static_cast<double>(to_microseconds(t_s)); }

// The int16_t casts of Write_Compass_instance cut toward zero; the range is clamped, where the
// firmware's cast would be undefined.
double int16_cut(double v) { return std::trunc(std::clamp(v, -32768.0, 32767.0)); }

std::string header_messages(const std::vector<Layout>& layouts, const ParamMap& params, const std::string& firmware,
                            double t0_us) {
  std::string out;
  for (const Layout& l : layouts)
    out += (Message(kFmt) << double(l.type) << double(length_of(l)) << l.name << l.format << l.labels).bytes();
  for (const auto& [name, value] : params)
    out += (Message(kParm) << t0_us << name << value << std::numeric_limits<double>::quiet_NaN()).bytes();
  for (const auto& [id, label] : kUnits) out += (Message(kUnit) << t0_us << double(id) << label).bytes();
  for (const auto& [id, mult] : kMults) out += (Message(kMult) << t0_us << double(id) << mult).bytes();
  for (const Layout& l : layouts) out += (Message(kFmtu) << t0_us << double(l.type) << l.units << l.mults).bytes();
  return out + (Message(kMsg) << t0_us << firmware).bytes();
}

std::string imu_message(const ImuSample& s, int instance, double rate_hz) {
  Message m(kImu);
  m << us(s.t) << double(instance);
  for (int i = 0; i < 3; ++i) m << s.gyro(i);
  for (int i = 0; i < 3; ++i) m << s.accel(i);
  const double hz = std::clamp(std::round(rate_hz), 0.0, 65535.0);
  m << 0.0 << 0.0 << 25.0 << 1.0 << 1.0 << hz << hz;  // EG EA T GH AH GHz AHz
  return m.bytes();
}

std::string mag_message(double t_s, int instance, const Eigen::Vector3d& field, const Eigen::Vector3d& offsets,
                        const Eigen::Vector3d& motor_offset) {
  Message m(kMag);
  m << us(t_s) << double(instance);
  for (int i = 0; i < 3; ++i) m << int16_cut(field(i));
  for (int i = 0; i < 3; ++i) m << int16_cut(offsets(i));
  for (int i = 0; i < 3; ++i) m << int16_cut(motor_offset(i));
  m << 1.0 << double(to_microseconds(t_s) & 0xFFFFFFFFu);  // Health, S: last_update_usec (uint32, wraps)
  return m.bytes();
}

std::string bat_message(const CurrentSample& s, double consumed_mah, double consumed_wh) {
  const double volts = kBatteryFull - kBatteryResistance * s.amps;
  const double left = std::clamp(std::round(100 * (1 - consumed_mah / kBatteryCapacityMah)), 0.0, 100.0);
  Message m(kBat);
  m << us(s.t) << 0.0 << volts << kBatteryFull << s.amps << consumed_mah << consumed_wh << 2500.0 << kBatteryResistance
    << left << 1.0 << 100.0;  // Temp 25.00 °C, RemPct, H, SH
  return m.bytes();
}

// Location's int32 fields (1e-7 degrees, cm), rounded.
double int32_of(double v) { return std::clamp(std::round(v), -2147483648.0, 2147483647.0); }

std::string gps_message(const PositionFix& p) {
  // GWk 0 and GMS 0 until the receiver knows the time, as AP_GPS logs them.
  const double gps_s = std::isfinite(p.unix_s) ? p.unix_s - dataflash::kGpsEpochUnixS + dataflash::kGpsLeapS : -1;
  const double week = gps_s > 0 && gps_s < 65536 * dataflash::kGpsWeekS ? std::floor(gps_s / dataflash::kGpsWeekS) : 0;
  const double week_ms = week > 0 ? std::round((gps_s - week * dataflash::kGpsWeekS) * 1e3) : 0;
  Message m(kGps);
  m << us(p.t) << 0.0 << 3.0 << std::min(week_ms, 604799999.0) << week << 14.0 << 80.0  // I, Status 3D fix, GMS, GWk, NSats, HDop
    << int32_of(p.lat_rad * 180 / M_PI * 1e7) << int32_of(p.lon_rad * 180 / M_PI * 1e7) << int32_of(p.alt_m * 100)
    << 0.0 << 0.0 << 0.0 << 0.0 << 1.0;  // Spd, GCrs, VZ, Yaw, U
  return m.bytes();
}

std::string xkq_message(const TruthSample& a) {
  // The inverse of ned_to_navigation (conventions.hpp): the reader's dataflash_aux read_attitude.
  const double h = std::sqrt(0.5);
  const Eigen::Quaterniond q = (Eigen::Quaterniond(0, h, h, 0).conjugate() * a.q_b2t).normalized();
  Message m(kXkq);
  m << us(a.t) << 0.0 << q.w() << q.x() << q.y() << q.z();
  return m.bytes();
}

ParamMap parameters(const Log& log, const DataflashWriteOptions& opt, size_t compasses) {
  ParamMap p{{"AHRS_ORIENTATION", 0}, {"COMPASS_ORIENT", 0}};
  for (size_t i = 0; i < compasses; ++i) {
    const ArduPilotCompass cal = i < opt.compass_cals.size() ? opt.compass_cals[i] : ArduPilotCompass{};
    for (const auto& [k, v] : ardupilot_compass_params(cal, static_cast<int>(i))) p[k] = v;
    p[ardupilot_compass_param("USE", static_cast<int>(i), "")] = 1;
  }
  p["COMPASS_MOTCT"] = opt.compass_cals.empty() ? 0 : static_cast<double>(opt.compass_cals[0].motor_type);
  if (!log.current.empty()) p["BATT_MONITOR"] = 4, p["BATT_CAPACITY"] = kBatteryCapacityMah;  // analog V and I
  for (const auto& [k, v] : opt.parameters) p[k] = v;
  return p;
}

double rate_of(const std::vector<ImuSample>& s) {
  return s.size() > 1 && s.back().t > s.front().t ? (s.size() - 1) / (s.back().t - s.front().t) : 0;
}

}  // namespace

std::string format_dataflash(const Log& log, const DataflashWriteOptions& opt) {
  const double to_mgauss = field_factor(log, FieldUnits::MilliGauss);
  if (!(opt.full_throttle_current_a > 0)) throw InputError("full_throttle_current_a must be positive");
  std::vector<const std::vector<ImuSample>*> imus{&log.imu};
  for (const auto& s : opt.extra_imus) imus.push_back(&s);
  std::vector<const std::vector<MagSample>*> mags{&log.mag};
  for (const auto& s : opt.extra_mags) mags.push_back(&s);
  const MotorCompensation motct = opt.compass_cals.empty() ? MotorCompensation::Disabled : opt.compass_cals[0].motor_type;

  std::vector<Layout> layouts{kFmt, kParm, kMsg, kUnit, kMult, kFmtu, kImu, kMag};
  if (!log.current.empty()) layouts.push_back(kBat);
  if (!log.position.empty()) layouts.push_back(kGps);
  if (!log.fc_attitude.empty()) layouts.push_back(kXkq);
  const double t0 = log.imu.empty() ? 0 : us(log.imu.front().t);
  std::string out = header_messages(layouts, parameters(log, opt, mags.size()), opt.firmware, t0);

  std::vector<Stream> streams;
  for (size_t k = 0; k < imus.size(); ++k) {
    const std::vector<ImuSample>& s = *imus[k];
    const double hz = rate_of(s);
    streams.push_back({s.size(), [&s](size_t i) { return to_microseconds(s[i].t); },
                       [&s, k, hz](size_t i) { return imu_message(s[i], static_cast<int>(k), hz); }});
  }
  std::vector<ArduPilotCompass> cals(mags.size());
  for (size_t k = 0; k < mags.size() && k < opt.compass_cals.size(); ++k) cals[k] = opt.compass_cals[k];
  for (ArduPilotCompass& c : cals) c.motor_type = motct;
  for (size_t k = 0; k < mags.size(); ++k) {
    const std::vector<MagSample>& s = *mags[k];
    streams.push_back({s.size(), [&s](size_t i) { return to_microseconds(s[i].t); }, [&, k](size_t i) {
                         const double amps = latest_current(log.current, s[i].t);
                         const double throttle = std::clamp(amps / opt.full_throttle_current_a, 0.0, 1.0);
                         const Eigen::Vector3d motor = ardupilot_motor_offset(cals[k], amps, throttle);
                         const Eigen::Vector3d field = ardupilot_correct_field(cals[k], s[i].mag * to_mgauss, motor);
                         return mag_message(s[i].t, static_cast<int>(k), field, cals[k].offsets, motor);
                       }});
  }
  std::vector<double> mah(log.current.size(), 0), wh(log.current.size(), 0);  // trapezoids
  for (size_t i = 1; i < log.current.size(); ++i) {
    const double dt = log.current[i].t - log.current[i - 1].t, amps = 0.5 * (log.current[i].amps + log.current[i - 1].amps);
    mah[i] = mah[i - 1] + amps * dt / 3.6;
    wh[i] = wh[i - 1] + amps * (kBatteryFull - kBatteryResistance * amps) * dt / 3600;
  }
  streams.push_back({log.current.size(), [&](size_t i) { return to_microseconds(log.current[i].t); },
                     [&](size_t i) { return bat_message(log.current[i], mah[i], wh[i]); }});
  streams.push_back({log.position.size(), [&](size_t i) { return to_microseconds(log.position[i].t); },
                     [&](size_t i) { return gps_message(log.position[i]); }});
  streams.push_back({log.fc_attitude.size(), [&](size_t i) { return to_microseconds(log.fc_attitude[i].t); },
                     [&](size_t i) { return xkq_message(log.fc_attitude[i]); }});
  return out + merge_in_time(streams);
}

}  // namespace ironcal::app
