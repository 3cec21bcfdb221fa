// The formats below are what PX4 v1.16.2 writes: its message definitions (msg/SensorCombined.msg,
// msg/SensorMag.msg, msg/BatteryStatus.msg, msg/SensorGps.msg at tag v1.16.2, as mirrored in
// PX4/px4_msgs) turned into uORB structs by Tools/msg/px_generate_uorb_topic_helper.py: fields
// stably sorted by element size, largest first, then uint8_t _padding bytes up to a multiple of 8
// (add_padding_bytes). The logger writes each 'D' message without that trailing padding
// (src/modules/logger/logger.cpp: msg_size = header + o_size_no_padding), and writes the start of
// a file as header + flag bits, version info, formats, parameters, then subscriptions
// (Logger::start_log_file). The same rules reproduce the 'F' messages of a PX4 v1.13 log
// (pyulog's sample_logging_tagged_and_default_params.ulg) byte for byte.
#include "io/ulog_write.hpp"

#include "io/log_write.hpp"
#include "io/ulog_reader.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <stdexcept>

namespace ironcal::app {

namespace {

constexpr char kSensorCombined[] =
    "sensor_combined:uint64_t timestamp;float[3] gyro_rad;uint32_t gyro_integral_dt;"
    "int32_t accelerometer_timestamp_relative;float[3] accelerometer_m_s2;uint32_t accelerometer_integral_dt;"
    "uint8_t accelerometer_clipping;uint8_t gyro_clipping;uint8_t accel_calibration_count;uint8_t gyro_calibration_count;";
constexpr char kSensorMag[] =
    "sensor_mag:uint64_t timestamp;uint64_t timestamp_sample;uint32_t device_id;float x;float y;float z;"
    "float temperature;uint32_t error_count;";
constexpr char kBatteryStatus[] =
    "battery_status:uint64_t timestamp;float voltage_v;float current_a;float current_average_a;float discharged_mah;"
    "float remaining;float scale;float time_remaining_s;float temperature;float[14] voltage_cell_v;"
    "float max_cell_voltage_delta;float full_charge_capacity_wh;float remaining_capacity_wh;float nominal_voltage;"
    "float internal_resistance_estimate;float ocv_estimate;float ocv_estimate_filtered;float volt_based_soc_estimate;"
    "float voltage_prediction;float prediction_error;float estimation_covariance_norm;uint16_t capacity;"
    "uint16_t cycle_count;uint16_t average_time_to_empty;uint16_t serial_number;uint16_t manufacture_date;"
    "uint16_t state_of_health;uint16_t max_error;uint16_t interface_error;uint16_t faults;"
    "uint16_t over_discharge_count;bool connected;uint8_t cell_count;uint8_t source;uint8_t priority;uint8_t id;"
    "bool is_powering_off;bool is_required;uint8_t warning;";
constexpr char kSensorGps[] =
    "sensor_gps:uint64_t timestamp;uint64_t timestamp_sample;double latitude_deg;double longitude_deg;"
    "double altitude_msl_m;double altitude_ellipsoid_m;uint64_t time_utc_usec;uint32_t device_id;"
    "float s_variance_m_s;float c_variance_rad;float eph;float epv;float hdop;float vdop;int32_t noise_per_ms;"
    "int32_t jamming_indicator;float vel_m_s;float vel_n_m_s;float vel_e_m_s;float vel_d_m_s;float cog_rad;"
    "int32_t timestamp_time_relative;float heading;float heading_offset;float heading_accuracy;"
    "float rtcm_injection_rate;uint16_t automatic_gain_control;uint8_t fix_type;uint8_t jamming_state;"
    "uint8_t spoofing_state;bool vel_ned_valid;uint8_t satellites_used;uint8_t selected_rtcm_instance;"
    "bool rtcm_crc_failed;uint8_t rtcm_msg_used;uint8_t[2] _padding0;";
// msg/VehicleAttitude.msg: q (Hamilton w, x, y, z) FRD body → NED; the logger pads to 8 bytes.
constexpr char kVehicleAttitude[] =
    "vehicle_attitude:uint64_t timestamp;uint64_t timestamp_sample;float[4] q;float[4] delta_q_reset;"
    "uint8_t quat_reset_counter;uint8_t[7] _padding0;";

constexpr uint32_t kVersionRelease = 0x011002FF;  // v1.16.2 release (spec: 0xAABBCCTT, TT 255 = release)
constexpr int32_t kSdlogProfile = 1 | (1 << 11);  // default set + high rate sensors (sensor_mag every 10 ms)
constexpr uint32_t kGpsDeviceId = 0x00AD0001;
constexpr int kBatteryCells = 4;                  // a 4S pack: 16.8 V full
constexpr double kBatteryResistance = 0.02;       // Ω, pack: the voltage sags with the current
constexpr double kBatteryCapacityMah = 5000;

// A topic's payload layout, from its format string: where each field sits.
class Topic {
 public:
  explicit Topic(const std::string& format) : format_(format) {
    std::string rest = format.substr(format.find(':') + 1);
    size_t at = 0;
    while (!rest.empty()) {
      const std::string item = rest.substr(0, rest.find(';'));
      rest = rest.substr(item.size() + 1);
      const size_t sp = item.find(' '), br = item.find('[');
      const std::string type = item.substr(0, std::min(sp, br));
      const size_t count = br < sp ? std::stoul(item.substr(br + 1)) : 1;
      const ulog::Basic basic = ulog::basic_of(type);
      const std::string name = item.substr(sp + 1);
      fields_[name] = {basic, at, count};
      at += ulog::basic_size(basic) * count;
      if (name.rfind("_padding", 0) != 0) size_no_padding_ = at;
    }
  }
  const std::string& format() const { return format_; }
  std::string name() const { return format_.substr(0, format_.find(':')); }
  /// Payload size the logger writes: without the trailing padding.
  size_t size_no_padding() const { return size_no_padding_; }
  const ulog::FieldRef& field(const std::string& name) const { return fields_.at(name); }

 private:
  std::string format_;
  std::map<std::string, ulog::FieldRef> fields_;
  size_t size_no_padding_ = 0;
};

// One message of a topic, zero where not set.
class Payload {
 public:
  explicit Payload(const Topic& t) : topic_(t), bytes_(t.size_no_padding(), '\0') {}
  /// Stores `v` as field `name`[index]; the C++ type must have the field's size.
  template <class T> Payload& set(const std::string& name, T v, size_t index = 0) {
    const ulog::FieldRef& f = topic_.field(name);
    if (sizeof(T) != ulog::basic_size(f.basic) || index >= f.count)
      throw std::logic_error("ulog_write: " + name + " is not a " + std::to_string(sizeof(T)) + "-byte field");
    std::memcpy(&bytes_[f.offset + index * sizeof(T)], &v, sizeof v);
    return *this;
  }
  const std::string& bytes() const { return bytes_; }

 private:
  const Topic& topic_;
  std::string bytes_;
};

std::string message(char type, const std::string& body) {
  std::string m;
  put_le<uint16_t>(m, static_cast<uint16_t>(body.size()));
  m.push_back(type);
  return m + body;
}

std::string info(const std::string& name, const std::string& value) {
  const std::string key = "char[" + std::to_string(value.size()) + "] " + name;
  return message('I', std::string(1, static_cast<char>(key.size())) + key + value);
}
template <class T> std::string info_number(const std::string& type, const std::string& name, T value) {
  const std::string key = type + " " + name;
  std::string body = std::string(1, static_cast<char>(key.size())) + key;
  put_le<T>(body, value);
  return message('I', body);
}

std::string data(uint16_t msg_id, const std::string& payload) {
  std::string body;
  put_le<uint16_t>(body, msg_id);
  return message('D', body + payload);
}

std::string header(uint64_t start_us) {
  std::string h("ULog\x01\x12\x35", 7);
  h.push_back(1);  // file format version
  put_le<uint64_t>(h, start_us);
  return h + message('B', std::string(40, '\0'));  // no compat/incompat flags, nothing appended
}

std::string parameters(const UlogWriteOptions& opt, size_t mags) {
  std::map<std::string, int32_t> ints{{"SDLOG_PROFILE", kSdlogProfile}, {"SENS_BOARD_ROT", 0},
                                      {"CAL_MAG0_ID", static_cast<int32_t>(opt.mag_device_id)}};
  for (size_t i = 1; i < mags; ++i)
    ints["CAL_MAG" + std::to_string(i) + "_ID"] = static_cast<int32_t>(opt.extra_magnetometers[i - 1].device_id);
  for (const auto& [k, v] : opt.int_parameters) ints[k] = v;
  std::string out;
  const auto param = [&out](const std::string& key, auto value) {
    std::string body = std::string(1, static_cast<char>(key.size())) + key;
    put_le(body, value);
    out += message('P', body);
  };
  for (const auto& [k, v] : ints) param("int32_t " + k, v);
  for (const auto& [k, v] : opt.float_parameters) param("float " + k, v);
  return out;
}

std::string imu_payload(const Topic& t, const ImuSample& s, uint32_t dt_us) {
  Payload p(t);
  p.set<uint64_t>("timestamp", to_microseconds(s.t));
  for (int i = 0; i < 3; ++i) {
    p.set<float>("gyro_rad", static_cast<float>(s.gyro(i)), i);
    p.set<float>("accelerometer_m_s2", static_cast<float>(s.accel(i)), i);
  }
  p.set<uint32_t>("gyro_integral_dt", dt_us);
  p.set<uint32_t>("accelerometer_integral_dt", dt_us);  // accelerometer_timestamp_relative 0: same time
  return p.bytes();
}

std::string mag_payload(const Topic& t, const MagSample& s, uint32_t device_id, double to_gauss) {
  Payload p(t);
  const uint64_t us = to_microseconds(s.t);
  p.set<uint64_t>("timestamp", us);
  p.set<uint64_t>("timestamp_sample", us);
  p.set<uint32_t>("device_id", device_id);
  for (int i = 0; i < 3; ++i) p.set<float>(std::string(1, "xyz"[i]), static_cast<float>(s.mag(i) * to_gauss));
  p.set<float>("temperature", NAN);
  return p.bytes();
}

std::string battery_payload(const Topic& t, const CurrentSample& s, double discharged_mah) {
  Payload p(t);
  const double full = 4.2 * kBatteryCells, volts = full - kBatteryResistance * s.amps;
  p.set<uint64_t>("timestamp", to_microseconds(s.t));
  p.set<float>("voltage_v", static_cast<float>(volts));
  p.set<float>("current_a", static_cast<float>(s.amps));
  p.set<float>("current_average_a", static_cast<float>(s.amps));
  p.set<float>("discharged_mah", static_cast<float>(discharged_mah));
  p.set<float>("remaining", static_cast<float>(1 - discharged_mah / kBatteryCapacityMah));
  p.set<float>("scale", 1.f);
  p.set<float>("time_remaining_s", NAN);
  p.set<float>("temperature", NAN);
  for (int c = 0; c < kBatteryCells; ++c) p.set<float>("voltage_cell_v", static_cast<float>(volts / kBatteryCells), c);
  p.set<uint16_t>("capacity", static_cast<uint16_t>(kBatteryCapacityMah));
  p.set<uint8_t>("connected", 1);
  p.set<uint8_t>("cell_count", kBatteryCells);
  p.set<uint8_t>("id", 1);
  return p.bytes();
}

std::string gps_payload(const Topic& t, const PositionFix& s) {
  Payload p(t);
  const uint64_t us = to_microseconds(s.t);
  p.set<uint64_t>("timestamp", us);
  p.set<uint64_t>("timestamp_sample", us);
  p.set<uint32_t>("device_id", kGpsDeviceId);
  p.set<double>("latitude_deg", s.lat_rad * 180 / M_PI);
  p.set<double>("longitude_deg", s.lon_rad * 180 / M_PI);
  p.set<double>("altitude_msl_m", s.alt_m);  // the geoid height is not modelled: MSL = ellipsoid
  p.set<double>("altitude_ellipsoid_m", s.alt_m);
  if (std::isfinite(s.unix_s) && s.unix_s > 0) p.set<uint64_t>("time_utc_usec", to_microseconds(s.unix_s));
  for (const char* f : {"eph", "hdop"}) p.set<float>(f, 0.8f);
  for (const char* f : {"epv", "vdop"}) p.set<float>(f, 1.2f);
  p.set<float>("s_variance_m_s", 0.2f);
  for (const char* f : {"cog_rad", "heading", "heading_offset"}) p.set<float>(f, NAN);
  p.set<uint8_t>("fix_type", 3);  // FIX_TYPE_3D
  p.set<uint8_t>("vel_ned_valid", 1);
  p.set<uint8_t>("satellites_used", 14);
  return p.bytes();
}

std::string attitude_payload(const Topic& t, const TruthSample& a) {
  // The inverse of ned_to_navigation (conventions.hpp), which ulog_aux's reader applies.
  const double h = std::sqrt(0.5);
  const Eigen::Quaterniond q = (Eigen::Quaterniond(0, h, h, 0).conjugate() * a.q_b2t).normalized();
  Payload p(t);
  const uint64_t us = to_microseconds(a.t);
  p.set<uint64_t>("timestamp", us);
  p.set<uint64_t>("timestamp_sample", us);
  const double c[4] = {q.w(), q.x(), q.y(), q.z()};
  for (size_t i = 0; i < 4; ++i) p.set<float>("q", static_cast<float>(c[i]), i);
  return p.bytes();
}

}  // namespace

std::string format_ulog(const Log& log, const UlogWriteOptions& opt) {
  const double to_gauss = field_factor(log, FieldUnits::Gauss);
  const Topic combined(kSensorCombined), mag(kSensorMag), battery(kBatteryStatus), gps(kSensorGps), attitude(kVehicleAttitude);
  std::vector<const std::vector<MagSample>*> mags{&log.mag};
  std::vector<uint32_t> ids{opt.mag_device_id};
  for (const UlogMagInstance& m : opt.extra_magnetometers) mags.push_back(&m.samples), ids.push_back(m.device_id);

  const uint64_t start = log.imu.empty() ? 0 : to_microseconds(log.imu.front().t);
  std::string out = header(start) + info("ver_sw", opt.ver_sw) + info_number<uint32_t>("uint32_t", "ver_sw_release", kVersionRelease) +
                    info("ver_hw", opt.ver_hw) + info("sys_name", "PX4") + info("sys_os_name", "Linux") +
                    info_number<int32_t>("int32_t", "time_ref_utc", 0);
  std::vector<const Topic*> topics{&combined, &mag};
  if (!log.current.empty()) topics.push_back(&battery);
  if (!log.position.empty()) topics.push_back(&gps);
  if (!log.fc_attitude.empty()) topics.push_back(&attitude);
  for (const Topic* t : topics) out += message('F', t->format());
  out += parameters(opt, mags.size());

  // Subscriptions, msg_id counting from 0 in their order (spec 'A'); then the data, merged in time.
  std::vector<Stream> streams;
  uint16_t id = 0;
  const auto subscribe = [&](const Topic& t, int multi_id) {
    std::string body(1, static_cast<char>(multi_id));
    put_le<uint16_t>(body, id);
    out += message('A', body + t.name());
    return id++;
  };
  const double mean_dt_us = log.imu.size() > 1 ? (log.imu.back().t - log.imu.front().t) / (log.imu.size() - 1) * 1e6 : 0;
  const auto dt_us = static_cast<uint32_t>(std::clamp(std::round(mean_dt_us), 0.0, 4294967295.0));
  const uint16_t imu_id = subscribe(combined, 0);
  streams.push_back({log.imu.size(), [&](size_t i) { return to_microseconds(log.imu[i].t); },
                     [&, imu_id](size_t i) { return data(imu_id, imu_payload(combined, log.imu[i], dt_us)); }});
  for (size_t m = 0; m < mags.size(); ++m) {
    const uint16_t mid = subscribe(mag, static_cast<int>(m));
    const std::vector<MagSample>& s = *mags[m];
    streams.push_back({s.size(), [&s](size_t i) { return to_microseconds(s[i].t); },
                       [&, mid, m](size_t i) { return data(mid, mag_payload(mag, s[i], ids[m], to_gauss)); }});
  }
  std::vector<double> discharged(log.current.size(), 0);  // mAh, trapezoids
  for (size_t i = 1; i < log.current.size(); ++i)
    discharged[i] = discharged[i - 1] + 0.5 * (log.current[i].amps + log.current[i - 1].amps) *
                                            (log.current[i].t - log.current[i - 1].t) / 3.6;
  if (!log.current.empty()) {
    const uint16_t bid = subscribe(battery, 0);
    streams.push_back({log.current.size(), [&](size_t i) { return to_microseconds(log.current[i].t); },
                       [&, bid](size_t i) { return data(bid, battery_payload(battery, log.current[i], discharged[i])); }});
  }
  if (!log.position.empty()) {
    const uint16_t gid = subscribe(gps, 0);
    streams.push_back({log.position.size(), [&](size_t i) { return to_microseconds(log.position[i].t); },
                       [&, gid](size_t i) { return data(gid, gps_payload(gps, log.position[i])); }});
  }
  if (!log.fc_attitude.empty()) {
    const uint16_t aid = subscribe(attitude, 0);
    streams.push_back({log.fc_attitude.size(), [&](size_t i) { return to_microseconds(log.fc_attitude[i].t); },
                       [&, aid](size_t i) { return data(aid, attitude_payload(attitude, log.fc_attitude[i])); }});
  }
  return out + merge_in_time(streams);
}

}  // namespace ironcal::app
