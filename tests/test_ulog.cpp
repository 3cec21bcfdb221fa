// PX4 ULog reader: a synthetic log written here (exact values, every truncation, flag bits,
// appended data, inconsistent messages) and pyulog's sample logs shipped in tests/data/ulog.
#include "io/files.hpp"
#include "io/log_csv.hpp"
#include "io/ulog.hpp"
#include "io/ulog_reader.hpp"
#include "util/errors.hpp"

#include "fc_attitude_check.hpp"

#include <gtest/gtest.h>
#include <Eigen/Geometry>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sys/wait.h>

using namespace ironcal::app;

namespace {

// A minimal ULog writer (little-endian host, as the machines that run these tests).
struct Writer {
  std::string b;
  std::vector<size_t> imu_offsets, mag_offsets;
  template <class T> static void put(std::string& s, T v) {
    char c[sizeof(T)];
    std::memcpy(c, &v, sizeof v);
    s.append(c, sizeof v);
  }
  void msg(char type, const std::string& body) {
    put<uint16_t>(b, static_cast<uint16_t>(body.size()));
    b.push_back(type);
    b += body;
  }
  static std::string key(uint8_t prefix_len_byte_first, const std::string& k) {
    return std::string(1, static_cast<char>(prefix_len_byte_first)) + k;
  }
};

constexpr int kImu = 40, kMag = 12, kMag1 = 3, kInvalidAccelAt = 7, kDropoutAfter = 20;
constexpr uint64_t kT0 = 5'000'000;  // µs

float gyro_of(int k, int i) { return i == 0 ? 0.01f * k : i == 1 ? -0.02f * k : 0.005f; }
float accel_of(int k, int i) { return i == 0 ? 0.1f : i == 1 ? -0.2f : -9.8f + 0.01f * k; }
float mag_of(int k, int i) { return i == 0 ? 0.2f + 0.01f * k : i == 1 ? -0.1f * k : 0.4f - 0.003f * k * k; }

// Header, flag bits, formats (a nested one, arrays, a mid and a trailing _padding), info,
// parameters, subscriptions, data, strings, sync, dropout, an unknown message, a removal.
Writer synthetic(uint8_t incompat0 = 0) {
  Writer w;
  w.b.append("ULog\x01\x12\x35", 7);
  w.b.push_back(1);
  Writer::put<uint64_t>(w.b, 123456);
  std::string flags(40, '\0');
  flags[8] = static_cast<char>(incompat0);
  w.msg('B', flags);
  w.msg('F', "err_t:uint32_t error_count;int16_t[2] pair;");
  w.msg('F', "sensor_combined:uint64_t timestamp;float[3] gyro_rad;uint32_t gyro_integral_dt;"
             "int32_t accelerometer_timestamp_relative;float[3] accelerometer_m_s2;"
             "uint32_t accelerometer_integral_dt;uint8_t accelerometer_clipping;uint8_t[3] _padding0;");
  w.msg('F', "sensor_mag:uint64_t timestamp;uint64_t timestamp_sample;uint32_t device_id;float x;float y;float z;"
             "err_t extra;uint8_t[2] _padding0;bool is_external;char[3] tag;");
  const std::string hw = "char[4] ver_hw";
  w.msg('I', Writer::key(static_cast<uint8_t>(hw.size()), hw) + "TEST");
  const auto param = [&](char type, const std::string& k, int32_t i, float f, bool is_float, bool with_default_byte) {
    std::string body = with_default_byte ? std::string(1, '\x01') : "";
    body += Writer::key(static_cast<uint8_t>(k.size()), k);
    if (is_float) Writer::put<float>(body, f);
    else Writer::put<int32_t>(body, i);
    w.msg(type, body);
  };
  param('P', "int32_t SDLOG_PROFILE", 64, 0, false, false);
  param('P', "float CAL_MAG0_XOFF", 0, 0.25f, true, false);
  param('Q', "int32_t SDLOG_PROFILE", 1, 0, false, true);
  const auto subscribe = [&](uint8_t multi, uint16_t id, const std::string& name) {
    std::string body(1, static_cast<char>(multi));
    Writer::put<uint16_t>(body, id);
    w.msg('A', body + name);
  };
  subscribe(0, 0, "sensor_combined");
  subscribe(0, 1, "sensor_mag");
  subscribe(1, 2, "sensor_mag");
  std::string log_msg(1, '6');
  Writer::put<uint64_t>(log_msg, kT0);
  w.msg('L', log_msg + "hello");
  const auto imu = [&](int k) {
    std::string body;
    Writer::put<uint16_t>(body, 0);
    Writer::put<uint64_t>(body, kT0 + uint64_t(k) * 10'000);
    for (int i = 0; i < 3; ++i) Writer::put<float>(body, gyro_of(k, i));
    Writer::put<uint32_t>(body, 10'000);
    Writer::put<int32_t>(body, k == kInvalidAccelAt ? 2147483647 : 100);
    for (int i = 0; i < 3; ++i) Writer::put<float>(body, accel_of(k, i));
    Writer::put<uint32_t>(body, 10'000);
    body.push_back('\0');  // trailing _padding0 left out, as PX4 does
    w.imu_offsets.push_back(w.b.size());
    w.msg('D', body);
  };
  const auto mag = [&](int k, uint16_t id) {
    std::string body;
    Writer::put<uint16_t>(body, id);
    Writer::put<uint64_t>(body, kT0 + uint64_t(k) * 30'000);
    Writer::put<uint64_t>(body, kT0 + uint64_t(k) * 30'000 - 500);
    Writer::put<uint32_t>(body, 0x90022u + id);
    for (int i = 0; i < 3; ++i) Writer::put<float>(body, mag_of(k, i) * (id == 1 ? 1.f : -1.f));
    body += std::string(8 + 2, '\x7F');  // err_t and the mid _padding
    body += std::string("\x01" "abc", 4);
    if (id == 1) w.mag_offsets.push_back(w.b.size());
    w.msg('D', body);
  };
  for (int k = 0, m = 0; k < kImu; ++k) {
    imu(k);
    if (k % 3 == 0 && m < kMag) {  // the magnetometer at the time of every third IMU sample
      if (m < kMag1) mag(m, 2);
      mag(m++, 1);
    }
    if (k == kDropoutAfter) {
      std::string d;
      Writer::put<uint16_t>(d, 30);
      w.msg('O', d);
      w.msg('S', std::string("\x2F\x73\x13\x20\x25\x0C\xBB\x12", 8));
      w.msg('Z', "unknown type");
    }
    if (k == 10) {
      std::string r;
      Writer::put<uint16_t>(r, 2);
      w.msg('R', r);
      std::string tagged(1, '4');
      Writer::put<uint16_t>(tagged, 7);
      Writer::put<uint64_t>(tagged, kT0);
      w.msg('C', tagged + "tagged");
    }
  }
  return w;
}

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }
bool has(const std::vector<std::string>& lines, const std::string& part) {
  for (const auto& w : lines)
    if (contains(w, part)) return true;
  return false;
}
// A warning or a note (what was read and how).
bool mentions(const Log& log, const std::string& part) { return has(log.warnings, part) || has(log.notes, part); }

}  // namespace

TEST(Ulog, SyntheticLogParsesWithExactValues) {
  const Writer w = synthetic();
  ASSERT_TRUE(is_ulog(w.b));
  EXPECT_FALSE(is_ulog("t,gx,gy,gz\n"));
  const Log log = parse_ulog(w.b, "t.ulg", LogOptions{});
  EXPECT_EQ(log.field_units, "gauss");
  EXPECT_EQ(log.source.rfind("ulog sensor_mag", 0), 0u) << log.source;
  ASSERT_EQ(log.imu.size(), size_t(kImu));
  for (int k = 0; k < kImu; ++k) {
    const ImuSample& s = log.imu[k];
    EXPECT_DOUBLE_EQ(s.t, double(kT0 + uint64_t(k) * 10'000) * 1e-6);
    EXPECT_EQ(s.line, int(w.imu_offsets[k]));
    const int a = k == kInvalidAccelAt ? k - 1 : k;  // invalid accelerometer: the previous reading
    for (int i = 0; i < 3; ++i) {
      EXPECT_EQ(s.gyro[i], double(gyro_of(k, i)));
      EXPECT_EQ(s.accel[i], double(accel_of(a, i)));
    }
  }
  ASSERT_EQ(log.mag.size(), size_t(kMag));  // instance 0 has the most samples
  for (int k = 0; k < kMag; ++k) {
    EXPECT_DOUBLE_EQ(log.mag[k].t, double(kT0 + uint64_t(k) * 30'000 - 500) * 1e-6);  // timestamp_sample
    EXPECT_EQ(log.mag[k].line, int(w.mag_offsets[k]));
    for (int i = 0; i < 3; ++i) EXPECT_EQ(log.mag[k].mag[i], double(mag_of(k, i)));
  }
  EXPECT_TRUE(mentions(log, "sensor_mag instance 0, device_id 0x90023"));
  EXPECT_TRUE(mentions(log, "instances in the log: 0 device_id 0x90023 (12 samples), 1 device_id 0x90024 (3 samples)"));
  EXPECT_TRUE(mentions(log, "1 logging dropout(s), 0.030 s in all (messages lost): 30 ms at 5.200 s"));
  EXPECT_TRUE(mentions(log, "1 sensor_combined messages mark the accelerometer invalid"));
}

TEST(Ulog, SyntheticLogMessagesAndLayout) {
  const Writer w = synthetic();
  const ulog::File f = ulog::read(w.b, "t.ulg");
  EXPECT_EQ(f.version, 1);
  EXPECT_EQ(f.start_us, 123456u);
  EXPECT_EQ(f.parameters.at("SDLOG_PROFILE"), 64);
  EXPECT_EQ(f.parameters.at("CAL_MAG0_XOFF"), 0.25);
  EXPECT_EQ(f.default_parameters.at("SDLOG_PROFILE"), 1);
  EXPECT_EQ(f.info.at("ver_hw"), "TEST");
  EXPECT_EQ(f.logged_strings, 2u);
  EXPECT_EQ(f.sync_messages, 1u);
  EXPECT_EQ(f.unknown_messages, 1u);
  ASSERT_EQ(f.subscriptions.size(), 3u);
  const ulog::Subscription& imu = f.subscriptions[0];
  EXPECT_EQ(imu.size, 8u + 12 + 4 + 4 + 12 + 4 + 1 + 3);
  EXPECT_EQ(imu.min_size, imu.size - 3);  // the trailing _padding0 may be left out
  EXPECT_EQ(imu.fields.count("_padding0"), 0u);
  EXPECT_EQ(imu.fields.at("accelerometer_m_s2").offset, 28u);
  const ulog::Subscription& mag = f.subscriptions[1];
  EXPECT_EQ(mag.size, 8u + 8 + 4 + 12 + 8 + 2 + 1 + 3);  // err_t nested: 4 + 2·2
  EXPECT_EQ(mag.fields.at("is_external").offset, 8u + 8 + 4 + 12 + 8 + 2);
  EXPECT_EQ(f.subscriptions[2].data.size(), size_t(kMag1));
}

// A file whose data messages exceed what the reader counts before the parse (8 MB): the vectors
// are sized from those first bytes, scaled to the file. A topic whose share of the bytes grows after
// them, and one that first appears after them, outgrow the estimate and just grow: every message
// is read, in order.
TEST(Ulog, SizingFromTheFirstBytesReadsEveryMessageOfALargeFile) {
  Writer w;
  w.b.append("ULog\x01\x12\x35", 7);
  w.b.push_back(1);
  Writer::put<uint64_t>(w.b, 0);
  const char* topics[] = {"a_t", "b_t", "c_t"};
  w.msg('F', "a_t:uint64_t timestamp;uint32_t k;");
  w.msg('F', "b_t:uint64_t timestamp;uint32_t k;");
  w.msg('F', "c_t:uint64_t timestamp;uint32_t k;uint8_t[92] pad;");
  for (uint16_t id = 0; id < 3; ++id) {
    std::string body(1, '\0');
    Writer::put<uint16_t>(body, id);
    w.msg('A', body + topics[id]);
  }
  uint32_t count[3] = {0, 0, 0};
  const auto data = [&](uint16_t id, uint64_t t) {
    std::string body;
    Writer::put<uint16_t>(body, id);
    Writer::put<uint64_t>(body, t);
    Writer::put<uint32_t>(body, count[id]++);
    if (id == 2) body.append(92, '\0');
    w.msg('D', body);
  };
  constexpr uint32_t kFirst = 200'000, kSecond = 400'000;  // 24 MB of a and c, then 12 MB of a and b
  for (uint32_t i = 0; i < kFirst; ++i) data(0, i), data(2, i);
  for (uint32_t i = 0; i < kSecond; ++i) data(0, kFirst + i), data(1, kFirst + i);
  ASSERT_GT(w.b.size(), size_t(32) << 20);
  const ulog::File f = ulog::read(w.b, "big.ulg");
  ASSERT_EQ(f.subscriptions.size(), 3u);
  for (size_t s = 0; s < 3; ++s) {
    ASSERT_EQ(f.subscriptions[s].data.size(), size_t(count[s])) << s;
    for (size_t i = 0; i < count[s]; i += 997) {
      uint32_t k = 0;
      std::memcpy(&k, f.subscriptions[s].data[i].payload().data() + 8, sizeof k);
      ASSERT_EQ(k, i) << s;
    }
  }
  EXPECT_TRUE(f.notes.empty());
}

TEST(Ulog, EveryTruncationIsAnErrorWithOffsetOrDiscardsTheCutMessage) {
  const Writer w = synthetic();
  // Message starts, to know which message each cut falls in.
  std::vector<size_t> starts;
  for (size_t p = 16; p < w.b.size(); p += 3 + (uint8_t(w.b[p]) | uint8_t(w.b[p + 1]) << 8)) starts.push_back(p);
  for (size_t n = 0; n < w.b.size(); ++n) {
    const std::string_view cut(w.b.data(), n);
    if (n < 16) {
      try {
        ulog::read(cut, "t.ulg");
        ADD_FAILURE() << "no error at " << n;
      } catch (const InputError& e) {
        EXPECT_TRUE(contains(e.what(), "t.ulg:" + std::to_string(n < 7 ? 0 : n) + ": ")) << e.what();
      }
      continue;
    }
    // The spec: a log that ends inside a message is read up to it, the cut message discarded.
    const ulog::File f = ulog::read(cut, "t.ulg");
    const auto last = std::upper_bound(starts.begin(), starts.end(), n) - 1;
    const bool at_boundary = *last == n || n == 16;
    if (n > 16 && !at_boundary) {
      ASSERT_FALSE(f.notes.empty()) << n;
      EXPECT_TRUE(contains(f.notes.back(), "t.ulg:" + std::to_string(*last) + ": a message cut off by the end of the file"))
          << f.notes.back();
    } else {
      EXPECT_TRUE(f.notes.empty()) << n;
    }
    size_t complete_imu = 0;
    for (size_t off : w.imu_offsets) complete_imu += off < *last || (at_boundary && off < n);
    const size_t got = f.subscriptions.empty() ? 0 : f.subscriptions[0].data.size();
    EXPECT_EQ(got, complete_imu) << n;
    try {  // the whole reader: a clean message (a diagnosis where the cut leaves too little) or a Log, never a crash
      parse_ulog(cut, "t.ulg", LogOptions{});
    } catch (const InputError& e) {
      EXPECT_EQ(std::string(e.what()).rfind("t.ulg", 0), 0u) << e.what();
    } catch (const DegenerateData& e) {
      EXPECT_EQ(std::string(e.what()).rfind("t.ulg", 0), 0u) << e.what();
    }
  }
}

TEST(Ulog, UnknownIncompatibleFlagBitIsRefused) {
  for (const uint8_t bits : {uint8_t(0x02), uint8_t(0x80)}) {
    try {
      parse_ulog(synthetic(bits).b, "t.ulg", LogOptions{});
      ADD_FAILURE() << "accepted incompat_flags[0] = " << int(bits);
    } catch (const InputError& e) {
      EXPECT_TRUE(contains(e.what(), "t.ulg:16: unknown incompatible flag bits")) << e.what();
    }
  }
  Writer w = synthetic();
  w.b[16 + 3 + 8 + 5] = 1;  // incompat_flags[5]
  EXPECT_THROW(ulog::read(w.b, "t.ulg"), InputError);
}

TEST(Ulog, AppendedDataAfterACutMessageIsRead) {
  Writer w = synthetic(1);
  const size_t before = w.b.size();
  const size_t last = w.imu_offsets.back();
  const std::string extra = w.b.substr(last, 3 + (uint8_t(w.b[last]) | uint8_t(w.b[last + 1]) << 8));  // the last IMU message
  w.b += extra.substr(0, 10);                                   // a message cut in the middle
  const uint64_t appended = w.b.size();
  std::memcpy(&w.b[16 + 3 + 16], &appended, 8);
  std::string again = extra;
  const uint64_t t = kT0 + uint64_t(kImu) * 10'000;
  std::memcpy(&again[3 + 2], &t, 8);  // a later timestamp
  w.b += again;
  const ulog::File f = ulog::read(w.b, "t.ulg");
  ASSERT_EQ(f.appended_offsets, std::vector<size_t>{size_t(appended)});
  EXPECT_EQ(f.subscriptions[0].data.size(), size_t(kImu) + 1);
  EXPECT_TRUE(contains(f.notes.back(), "t.ulg:" + std::to_string(before) + ": a message cut off by the appended data at " +
                                              std::to_string(appended)))
      << f.notes.back();
  const uint64_t beyond = w.b.size() + 1;
  std::memcpy(&w.b[16 + 3 + 16], &beyond, 8);  // an offset beyond the file is left out with a note
  const ulog::File g = ulog::read(w.b, "t.ulg");
  EXPECT_TRUE(g.appended_offsets.empty());
  EXPECT_TRUE(has(g.notes, "t.ulg:16: appended-data offset " + std::to_string(beyond) + " is outside the file's data"));
}

namespace {

// The spec's parser requirements: what cannot be parsed is skipped, one note per kind and topic
// naming its first offset, and the IMU and magnetometer around it read as before.
void expect_reads_with_note(const std::string& bytes, const std::string& note) {
  const Log log = parse_ulog(bytes, "t.ulg", LogOptions{});
  EXPECT_EQ(log.imu.size(), size_t(kImu));
  EXPECT_EQ(log.mag.size(), size_t(kMag));
  EXPECT_TRUE(has(log.notes, note)) << note;
  EXPECT_FALSE(has(log.warnings, note)) << "a note, not a warning: " << note;
}

std::string subscription(uint8_t multi, uint16_t id, const std::string& name) {
  std::string body(1, static_cast<char>(multi));
  Writer::put<uint16_t>(body, id);
  return body + name;
}

// `w`'s bytes with `extra` (whole messages) inserted before its k-th IMU message.
std::string inserted(const Writer& w, int k, const std::string& extra) {
  std::string b = w.b;
  b.insert(w.imu_offsets[k], extra);
  return b;
}

std::string message(char type, const std::string& body) {
  Writer m;
  m.msg(type, body);
  return m.b;
}

}  // namespace

TEST(Ulog, UnparsableMessagesAreSkippedWithANote) {
  const Writer w = synthetic();
  {  // a 'D' message of a msg_id no 'A' subscribed
    std::string b = w.b;
    b[w.imu_offsets[3] + 3] = 9;
    const Log log = parse_ulog(b, "t.ulg", LogOptions{});
    EXPECT_EQ(log.imu.size(), size_t(kImu - 1));
    EXPECT_TRUE(has(log.notes, "t.ulg:" + std::to_string(w.imu_offsets[3]) +
                                   ": 'D' message for msg_id 9, which no 'A' message subscribed; skipped"));
  }
  {  // one actuator_armed message of the wrong size among right ones
    std::string extra = message('F', "actuator_armed:uint64_t timestamp;bool armed;uint8_t[7] _padding0;") +
                        message('A', subscription(0, 20, "actuator_armed"));
    std::string d;
    Writer::put<uint16_t>(d, 20);
    Writer::put<uint64_t>(d, kT0);
    extra += message('D', d + "\x01");
    extra += message('D', d + std::string(12, 'x'));  // 20 bytes: more than the 16 of the format
    extra += message('D', d + "\x01");
    const std::string b = inserted(w, 5, extra);
    expect_reads_with_note(b, "'D' message of actuator_armed instance 0 with 20 bytes; its format needs 9-16; skipped");
    const ulog::File f = ulog::read(b, "t.ulg");
    EXPECT_EQ(f.subscriptions.back().data.size(), 2u);  // the right ones are kept
  }
  {  // a garbled format: it, its subscription and their data are skipped
    std::string extra = message('F', "broken_t:uint64_t timestamp;float[x] v;") + message('A', subscription(0, 21, "broken_t"));
    std::string d;
    Writer::put<uint16_t>(d, 21);
    extra += message('D', d + std::string(12, '\0')) + message('D', d + std::string(12, '\0'));
    const std::string b = inserted(w, 5, extra);
    expect_reads_with_note(b, "format \"broken_t\": field \"float[x] v\" has a bad array length; skipped");
    expect_reads_with_note(b, "subscription to \"broken_t\" (msg_id 21): type \"broken_t\" is unreadable");
    expect_reads_with_note(b, "'D' messages of the skipped subscription to broken_t; skipped (2 such messages)");
  }
  {  // a subscription to a format whose nested type is not defined
    const std::string extra = message('F', "bad_t:missing_t inner;") + message('A', subscription(0, 5, "bad_t"));
    expect_reads_with_note(inserted(w, 5, extra), "type \"missing_t\" is neither basic nor defined");
  }
  {  // a short 'D' message, a sync message without its magic, a parameter of another type
    const std::string extra = message('D', std::string("\0\0\1\2", 4)) + message('S', std::string(8, 'x'));
    expect_reads_with_note(inserted(w, 5, extra), "'D' message of sensor_combined instance 0 with 2 bytes");
    expect_reads_with_note(inserted(w, 5, extra), "'S' sync message without the sync magic; skipped");
  }
}

// A log that carries the magnetometer only as vehicle_magnetometer: the sensors module's
// calibration::Magnetometer::Correct, rotation · (scale · (raw − offset)), is taken off again with
// the CAL_MAGn_* of the slot that holds its device id.
TEST(Ulog, VehicleMagnetometerHasTheFirmwareCalibrationUnapplied) {
  Writer w;
  w.b.append("ULog\x01\x12\x35", 7);
  w.b.push_back(1);
  Writer::put<uint64_t>(w.b, 0);
  w.msg('B', std::string(40, '\0'));
  w.msg('F', "sensor_combined:uint64_t timestamp;float[3] gyro_rad;float[3] accelerometer_m_s2;");
  w.msg('F', "vehicle_magnetometer:uint64_t timestamp;uint64_t timestamp_sample;uint32_t device_id;"
             "float[3] magnetometer_ga;uint8_t calibration_count;uint8_t[3] _padding0;");
  const uint32_t dev = 0x60A09;
  const auto param = [&](const std::string& name, float v, bool is_int) {
    const std::string k = (is_int ? "int32_t " : "float ") + name;
    std::string body(1, static_cast<char>(k.size()));
    body += k;
    if (is_int) Writer::put<int32_t>(body, static_cast<int32_t>(v));
    else Writer::put<float>(body, v);
    w.msg('P', body);
  };
  param("CAL_MAG0_ID", 123, true);  // another device
  param("CAL_MAG1_ID", float(dev), true);
  param("CAL_MAG1_ROT", 2, true);  // external, ROTATION_YAW_90
  const float off[3] = {0.05f, -0.12f, 0.3f}, sc[3] = {1.1f, 0.95f, 1.02f}, od[3] = {0.03f, -0.02f, 0.01f};
  for (int i = 0; i < 3; ++i) {
    param(std::string("CAL_MAG1_") + "XYZ"[i] + "OFF", off[i], false);
    param(std::string("CAL_MAG1_") + "XYZ"[i] + "SCALE", sc[i], false);
    param(std::string("CAL_MAG1_") + "XYZ"[i] + "ODIAG", od[i], false);
  }
  w.msg('A', subscription(0, 0, "sensor_combined"));
  w.msg('A', subscription(0, 1, "vehicle_magnetometer"));
  Eigen::Matrix3d scale;
  scale << sc[0], od[0], od[1], od[0], sc[1], od[2], od[1], od[2], sc[2];
  const Eigen::Matrix3d yaw90 = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  std::vector<Eigen::Vector3d> raw;
  for (int k = 0; k < 200; ++k) {
    std::string d;
    Writer::put<uint16_t>(d, 0);
    Writer::put<uint64_t>(d, kT0 + uint64_t(k) * 10'000);
    for (int i = 0; i < 3; ++i) Writer::put<float>(d, gyro_of(k, i));
    for (int i = 0; i < 3; ++i) Writer::put<float>(d, accel_of(k, i));
    w.msg('D', d);
    if (k % 5) continue;
    const Eigen::Vector3d r(0.2 * std::sin(0.1 * k), 0.25 * std::cos(0.1 * k), -0.4 + 0.001 * k);
    const Eigen::Vector3d corrected = yaw90 * (scale * (r - Eigen::Vector3d(off[0], off[1], off[2])));
    raw.push_back(r);
    std::string m;
    Writer::put<uint16_t>(m, 1);
    Writer::put<uint64_t>(m, kT0 + uint64_t(k) * 10'000 + 800);
    Writer::put<uint64_t>(m, kT0 + uint64_t(k) * 10'000 + 300);
    Writer::put<uint32_t>(m, dev);
    for (int i = 0; i < 3; ++i) Writer::put<float>(m, static_cast<float>(corrected[i]));
    m.push_back('\1');
    w.msg('D', m);
  }
  const Log log = parse_ulog(w.b, "vm.ulg", LogOptions{});
  EXPECT_EQ(log.source, "ulog vehicle_magnetometer");
  ASSERT_EQ(log.mag.size(), raw.size());
  EXPECT_EQ(log.mag_device_id, std::optional<uint32_t>(dev));
  double worst = 0;
  for (size_t j = 0; j < raw.size(); ++j) worst = std::max(worst, (log.mag[j].mag - raw[j]).cwiseAbs().maxCoeff());
  EXPECT_LT(worst, 1e-6);  // float rounding of the logged field only
  EXPECT_DOUBLE_EQ(log.mag[1].t, double(kT0 + 50'000 + 300) * 1e-6);  // timestamp_sample
  EXPECT_TRUE(has(log.notes, "vm.ulg: magnetometer: vehicle_magnetometer instance 0, device_id 0x60A09"));
  EXPECT_TRUE(has(log.notes, "the firmware's calibration un-applied (CAL_MAG1_XOFF..ZOFF = (0.05, -0.12, 0.3) G"));
  EXPECT_TRUE(has(log.notes, "rotation CAL_MAG1_ROT = 2 (external)"));
}

TEST(Ulog, ReadLogRecognisesUlogByContentAndMagInstance) {
  const std::string path = ::testing::TempDir() + "ironcal_synthetic.csv";  // the name does not matter
  {
    std::ofstream out(path, std::ios::binary);
    out << synthetic().b;
  }
  EXPECT_EQ(read_log(path, LogOptions{}).imu.size(), size_t(kImu));
  LogOptions second;
  second.mag_instance = 1;
  try {
    read_log(path, second);
    ADD_FAILURE() << "instance 1 has too few samples";
  } catch (const DegenerateData& e) {  // a valid log whose data are too few: exit 3
    EXPECT_TRUE(contains(e.what(), "only 3 distinct magnetometer samples")) << e.what();
  }
  second.mag_instance = 4;
  EXPECT_THROW(read_log(path, second), InputError);
  std::filesystem::remove(path);
}

// --- pyulog's sample logs (BSD-3-Clause) ---

// Shipped in tests/data/ulog (BSD-3-Clause, its LICENSE; tests/data/README.md): the two small ones
// whole, the two large ones as excerpts (their first bytes, cut at a message boundary):
// sample_excerpt.ulg is sample.ulg's 112.6–122.0 s, the rest and the one shake of that log;
// sample_logging_tagged_excerpt.ulg ends with the log's first tagged message.
#define ULOG_SAMPLE(var, file) const std::string var = std::string(IRONCAL_SOURCE_DIR) + "/tests/data/ulog/" + file

TEST(UlogReal, OldLogUsesCalibratedMagnetometerGa) {
  ULOG_SAMPLE(path, "sample_excerpt.ulg");
  const Log log = read_log(path, LogOptions{});
  EXPECT_GT(log.imu.size(), 2250u);  // 9.4 s of sensor_combined: 2325 messages
  EXPECT_LT(log.imu.size(), 2400u);
  const double imu_hz = (log.imu.size() - 1) / (log.imu.back().t - log.imu.front().t);
  EXPECT_NEAR(imu_hz, 248, 5);
  EXPECT_GT(log.mag.size(), 750u);  // ~87 Hz of distinct values: 820
  EXPECT_TRUE(mentions(log, "sensor_combined.magnetometer_ga (this log has no sensor_mag)"));
  EXPECT_TRUE(mentions(log, "already calibrated by the firmware"));
  // What was applied, from the log's parameters (CAL_MAG_PRIME's slot).
  EXPECT_TRUE(mentions(log, "CAL_MAG0_XOFF=0.0282473 CAL_MAG0_YOFF=-0.200208 CAL_MAG0_ZOFF=-0.136905 CAL_MAG0_XSCALE=1"));
  EXPECT_TRUE(mentions(log, "3 logging dropout(s)"));
  // At rest on the ground the accelerometer reads about -g on z (FRD): specific force, up = -z.
  EXPECT_LT(log.imu.front().accel.z(), -9.0);
}

// vehicle_attitude read as the attitude of --attitude log: at rest and in flight, the specific
// force it carries to the navigation frame points up with the length of g.
TEST(UlogReal, FlightControllerAttitudeCarriesGravityUp) {
  ULOG_SAMPLE(path, "sample_excerpt.ulg");
  const Log log = read_log(path, LogOptions{});
  ASSERT_GT(log.fc_attitude.size(), 800u);  // vehicle_attitude at ~94 Hz: 878
  const Eigen::Vector3d mean = ironcal::test::mean_specific_force_in_navigation(log);
  EXPECT_NEAR(mean.z(), 9.7, 0.2);
  EXPECT_LT(mean.head<2>().norm(), 0.1);
}

// A 1 Hz magnetometer is judged by what its samples determine; 6 samples are too few even to read
// (a diagnosis, exit 3, not bad input), and the refusal says how to log it faster.
TEST(UlogReal, SmallLogRefusesTheOneHertzMagnetometer) {
  ULOG_SAMPLE(path, "sample_log_small.ulg");
  try {
    read_log(path, LogOptions{});
    ADD_FAILURE() << "6 magnetometer samples were read";
  } catch (const DegenerateData& e) {
    EXPECT_TRUE(contains(e.what(), "only 6 distinct magnetometer samples")) << e.what();
    EXPECT_TRUE(contains(e.what(), "sensor_mag instance 0) is logged at 1 Hz")) << e.what();
    EXPECT_TRUE(contains(e.what(), "SDLOG_PROFILE = 11")) << e.what();
  }
  LogOptions describe;  // as `info` reads it: the refusal kept, not thrown
  describe.keep_degenerate = true;
  const Log kept = read_log(path, describe);
  EXPECT_TRUE(contains(kept.refusal, "SDLOG_PROFILE")) << kept.refusal;
  EXPECT_GT(kept.imu.size(), 100u);
  const InputFile file(path);
  const ulog::File f = ulog::read(file.text(), path);
  int mag_instances = 0;
  for (const auto& s : f.subscriptions) mag_instances += s.name == "sensor_mag" && !s.data.empty();
  EXPECT_EQ(mag_instances, 2);
}

TEST(UlogReal, TaggedLogWithDefaultParameters) {
  ULOG_SAMPLE(path, "sample_logging_tagged_excerpt.ulg");
  const InputFile file(path);
  const ulog::File f = ulog::read(file.text(), path);
  EXPECT_GT(f.default_parameters.size(), 10u);
  EXPECT_EQ(f.logged_strings, 5u);  // 4 plain ('L') and the tagged one ('C') the excerpt ends with
  size_t mag = 0;
  for (const auto& s : f.subscriptions)
    if (s.name == "sensor_mag") {
      EXPECT_TRUE(s.fields.count("timestamp_sample"));
      mag += s.data.size();
    }
  EXPECT_EQ(mag, 6u);  // 3 s at 1 Hz, 2 instances
  EXPECT_THROW(read_log(path, LogOptions{}), DegenerateData);  // 1 Hz as well: 3 samples
}

TEST(UlogReal, AppendedLogParses) {
  ULOG_SAMPLE(path, "sample_appended_multiple.ulg");
  const Log log = read_log(path, LogOptions{});
  EXPECT_TRUE(mentions(log, "data appended at offset(s) "));
  EXPECT_GT(log.imu.size(), 2000u);
  const double imu_hz = (log.imu.size() - 1) / (log.imu.back().t - log.imu.front().t);
  EXPECT_NEAR(imu_hz, 247, 10);
  EXPECT_GT(log.mag.size(), 100u);
}

TEST(UlogReal, CalibrateOnTheOldLogIsADiagnosisNotACrash) {
  ULOG_SAMPLE(path, "sample_excerpt.ulg");
  const std::string out = ::testing::TempDir() + "ironcal_ulog_cal.json", err = ::testing::TempDir() + "ironcal_ulog.err";
  const std::string cmd = std::string(IRONCAL_CLI) + " calibrate " + path + " -o " + out + " 2>" + err + " >/dev/null";
  const int raw = std::system(cmd.c_str());
  ASSERT_TRUE(WIFEXITED(raw));
  EXPECT_EQ(WEXITSTATUS(raw), 3);
  std::ifstream in(err);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_TRUE(contains(text, "cannot calibrate: " + path + ": too little of a turn")) << text;
  EXPECT_FALSE(std::filesystem::exists(out));
  std::filesystem::remove(err);
}
