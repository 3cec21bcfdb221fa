// ArduPilot DataFlash reader: a synthetic log written here (exact values, the un-applied offsets,
// every truncation, bad formats, the diagnoses of a log at rest and of a dead compass). The real
// ArduCopter logs, which may not be shipped, are read by tests/shared (make check-shared).
#include "io/ardupilot_compass.hpp"
#include "io/dataflash.hpp"
#include "io/dataflash_reader.hpp"
#include "io/dataflash_write.hpp"
#include "io/log_csv.hpp"
#include "util/errors.hpp"

#include <gtest/gtest.h>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sys/wait.h>

using namespace ironcal::app;

namespace {

// A minimal DataFlash writer (little-endian host, as the machines that run these tests).
struct Writer {
  std::string b;
  std::vector<size_t> starts;  // offset of every message
  template <class T> void put(T v) {
    char c[sizeof(T)];
    std::memcpy(c, &v, sizeof v);
    b.append(c, sizeof v);
  }
  void text(const std::string& s, size_t n) {
    std::string t = s;
    t.resize(n, '\0');
    b += t;
  }
  void head(uint8_t type) {
    starts.push_back(b.size());
    b += "\xA3\x95";
    b.push_back(static_cast<char>(type));
  }
  void fmt(uint8_t type, uint8_t len, const std::string& name, const std::string& format, const std::string& cols) {
    head(128);
    put<uint8_t>(type);
    put<uint8_t>(len);
    text(name, 4);
    text(format, 16);
    text(cols, 64);
  }
  void parm(const std::string& n, float v) {
    head(129);
    text(n, 16);
    put<float>(v);
  }
};

constexpr int kImu = 200, kMag = 40;  // 4 s at 50 Hz and 10 Hz
constexpr int16_t kOfs[3] = {12, -34, 56};  // as logged: COMPASS_OFS_X = 12.5 cut toward zero
constexpr float kOfsParam[3] = {12.5f, -34.f, 56.f};

Eigen::Vector3d gyro_at(int k) { return {0.1 * std::sin(0.1 * k), -0.2 + 0.01 * (k % 7), 0.3 * std::cos(0.05 * k)}; }
Eigen::Vector3d accel_at(int k) { return {0.1 + 0.01 * (k % 5), 0.2 - 0.02 * (k % 3), -9.8 + 0.05 * std::sin(0.2 * k)}; }
std::array<int16_t, 3> logged_mag(int j) {
  return {static_cast<int16_t>(200 + std::lround(100 * std::sin(0.3 * j))), static_cast<int16_t>(-100 + std::lround(100 * std::cos(0.3 * j))),
          static_cast<int16_t>(400 + j)};
}
std::array<int16_t, 3> motor_ofs(int j) { return {static_cast<int16_t>(j % 3), 2, -3}; }

// FMT (of FMT itself), PARM, IMU (TimeMS), MAG with OfsX.. and MOfsX.., in time order.
Writer synthetic(bool with_dia = false) {
  Writer w;
  w.fmt(128, 89, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns");
  w.fmt(129, 23, "PARM", "Nf", "Name,Value");
  w.fmt(131, 31, "IMU", "Iffffff", "TimeMS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ");
  w.fmt(132, 25, "MAG", "Ihhhhhhhhh", "TimeMS,MagX,MagY,MagZ,OfsX,OfsY,OfsZ,MOfsX,MOfsY,MOfsZ");
  w.parm("COMPASS_OFS_X", kOfsParam[0]);
  w.parm("COMPASS_OFS_Y", kOfsParam[1]);
  w.parm("COMPASS_OFS_Z", kOfsParam[2]);
  if (with_dia) w.parm("COMPASS_DIA_X", 1.05f);
  for (int k = 0; k < kImu; ++k) {
    w.head(131);
    w.put<uint32_t>(1000 + 20 * k);
    const Eigen::Vector3d g = gyro_at(k), a = accel_at(k);
    for (int i = 0; i < 3; ++i) w.put<float>(static_cast<float>(g[i]));
    for (int i = 0; i < 3; ++i) w.put<float>(static_cast<float>(a[i]));
    if (k % 5 == 4) {
      const int j = k / 5;
      w.head(132);
      w.put<uint32_t>(1000 + 20 * k + 3);
      for (int16_t v : logged_mag(j)) w.put<int16_t>(v);
      for (int16_t v : kOfs) w.put<int16_t>(v);
      for (int16_t v : motor_ofs(j)) w.put<int16_t>(v);
    }
  }
  return w;
}

bool has(const std::vector<std::string>& lines, const std::string& part) {
  return std::any_of(lines.begin(), lines.end(), [&](const std::string& w) { return w.find(part) != std::string::npos; });
}
// A warning or a note (what was read and how).
bool mentions(const Log& log, const std::string& part) { return has(log.warnings, part) || has(log.notes, part); }

std::string input_error(const std::string& bytes) {
  try {
    parse_dataflash(bytes, "bad.bin", LogOptions{});
  } catch (const InputError& e) {
    return e.what();
  }
  return "(no InputError)";
}

}  // namespace

TEST(DataFlash, RecognisedByContent) {
  const Writer w = synthetic();
  EXPECT_TRUE(is_dataflash(w.b));
  EXPECT_FALSE(is_dataflash("t,gx,gy,gz\n"));
  EXPECT_FALSE(is_dataflash(std::string("\xA3\x95\x81", 3)));  // a header, but not of an FMT
  const std::string path = testing::TempDir() + "ironcal_df_synthetic.bin";
  std::ofstream(path, std::ios::binary) << w.b;
  const Log log = read_log(path, LogOptions{});
  EXPECT_EQ(log.imu.size(), size_t(kImu));
  EXPECT_EQ(log.mag.size(), size_t(kMag));
  std::filesystem::remove(path);
}

TEST(DataFlash, SyntheticExactValuesAndUnappliedOffsets) {
  const Writer w = synthetic();
  const Log log = parse_dataflash(w.b, "synthetic.bin", LogOptions{});
  EXPECT_EQ(log.field_units, "mGauss");
  EXPECT_EQ(log.source.rfind("dataflash MAG", 0), 0u) << log.source;
  ASSERT_EQ(log.imu.size(), size_t(kImu));
  ASSERT_EQ(log.mag.size(), size_t(kMag));
  for (int k = 0; k < kImu; ++k) {
    EXPECT_DOUBLE_EQ(log.imu[k].t, (1000 + 20 * k) * 1e-3);
    for (int i = 0; i < 3; ++i) {
      EXPECT_EQ(log.imu[k].gyro[i], double(static_cast<float>(gyro_at(k)[i])));
      // FRD, (0, 0, -g) at rest: already specific force, no flip.
      EXPECT_EQ(log.imu[k].accel[i], double(static_cast<float>(accel_at(k)[i])));
    }
  }
  for (int j = 0; j < kMag; ++j) {
    EXPECT_DOUBLE_EQ(log.mag[j].t, (1000 + 20 * (5 * j + 4) + 3) * 1e-3);
    for (int i = 0; i < 3; ++i)  // raw = logged - offsets (the parameter's 12.5, not the logged 12) - motor offsets
      EXPECT_DOUBLE_EQ(log.mag[j].mag[i], logged_mag(j)[i] - double(kOfsParam[i]) - motor_ofs(j)[i]) << j << "," << i;
    EXPECT_EQ(log.mag[j].line, static_cast<int>(w.starts[4 + 3 + 5 * j + 4 + j + 1]));
  }
  EXPECT_TRUE(mentions(log, "un-applied the firmware's calibration: offsets"));
  EXPECT_TRUE(mentions(log, "motor compensation"));
}

// TimeMS layout: ArduCopter < 3.5, whose correct_field added the motor offset before the matrix.
TEST(DataFlash, OldLayoutSoftIronIsUnappliedInTheOldOrder) {
  const Writer w = synthetic(true);
  const Log log = parse_dataflash(w.b, "synthetic.bin", LogOptions{});
  ASSERT_EQ(log.mag.size(), size_t(kMag));
  for (int j : {0, 7, kMag - 1}) {
    const Eigen::Vector3d logged(logged_mag(j)[0], logged_mag(j)[1], logged_mag(j)[2]);
    const Eigen::Vector3d ofs(kOfsParam[0], kOfsParam[1], kOfsParam[2]), mot(motor_ofs(j)[0], motor_ofs(j)[1], motor_ofs(j)[2]);
    const Eigen::Vector3d expect = Eigen::Vector3d(logged.x() / double(1.05f), logged.y(), logged.z()) - ofs - mot;
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(log.mag[j].mag[i], expect[i], 1e-9) << j << "," << i;
  }
  EXPECT_TRUE(mentions(log, "soft iron COMPASS_DIA_X=1.05"));
  EXPECT_TRUE(mentions(log, "ArduCopter < 3.5 order"));
}

namespace {

// Current layout (TimeUS, I) logged from a known raw field through the firmware's correct_field
// with a full prior calibration, values cut to int16 as Write_Compass_instance does.
struct PriorCalLog {
  Writer w;
  std::vector<Eigen::Vector3d> raw;
};
PriorCalLog prior_cal_log(bool reorder_priority) {
  ParamMap p = {{"COMPASS_OFS_X", -40.5}, {"COMPASS_OFS_Y", 25.25}, {"COMPASS_OFS_Z", 101},
                {"COMPASS_DIA_X", 1.08},  {"COMPASS_DIA_Y", 0.95},  {"COMPASS_DIA_Z", 1.02},
                {"COMPASS_ODI_X", 0.03},  {"COMPASS_ODI_Y", -0.05}, {"COMPASS_ODI_Z", 0.02},
                {"COMPASS_SCALE", 1.1},   {"COMPASS_MOT_X", 0.5},   {"COMPASS_MOT_Y", -1},
                {"COMPASS_MOT_Z", 2},     {"COMPASS_MOTCT", 2}};
  for (auto& [n, v] : p) v = double(static_cast<float>(v));  // PARM holds floats
  const ArduPilotCompass cal = ardupilot_compass(p, 0);
  PriorCalLog out;
  Writer& w = out.w;
  w.fmt(128, 89, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns");
  w.fmt(129, 23, "PARM", "Nf", "Name,Value");
  w.fmt(131, 3 + 8 + 1 + 24, "IMU", "QBffffff", "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ");
  w.fmt(132, 3 + 8 + 1 + 18 + 1 + 4, "MAG", "QBhhhhhhhhhBI", "TimeUS,I,MagX,MagY,MagZ,OfsX,OfsY,OfsZ,MOX,MOY,MOZ,Health,S");
  const auto second_set = [](std::string n) {  // COMPASS_OFS_X -> COMPASS_OFS2_X, COMPASS_SCALE -> COMPASS_SCALE2
    if (n == "COMPASS_MOTCT") return n;
    const size_t u = n.find('_', 8);
    return u == std::string::npos ? n + "2" : n.insert(u, "2");
  };
  for (const auto& [n, v] : p) w.parm(reorder_priority ? second_set(n) : n, float(v));
  if (reorder_priority) {  // priority 1 is the device whose parameters are COMPASS_*2
    w.parm("COMPASS_DEV_ID", 111.f);
    w.parm("COMPASS_DEV_ID2", 222.f);
    w.parm("COMPASS_PRIO1_ID", 222.f);
  }
  for (int k = 0; k < kImu; ++k) {
    w.head(131);
    w.put<uint64_t>(1'000'000 + 20'000 * uint64_t(k));
    w.put<uint8_t>(0);
    for (int i = 0; i < 6; ++i) w.put<float>(i < 3 ? static_cast<float>(gyro_at(k)[i]) : static_cast<float>(accel_at(k)[i - 3]));
    if (k % 5 != 4) continue;
    const int j = k / 5;
    const double amps = 5 + j % 11;
    const Eigen::Vector3d raw(300 * std::sin(0.3 * j), 300 * std::cos(0.3 * j), -350 + 3 * j);
    const Eigen::Vector3d mot = amps * Eigen::Vector3d(p.at("COMPASS_MOT_X"), p.at("COMPASS_MOT_Y"), p.at("COMPASS_MOT_Z"));
    const Eigen::Vector3d logged = ardupilot_correct_field(cal, raw, mot);
    out.raw.push_back(raw);
    w.head(132);
    w.put<uint64_t>(1'000'000 + 20'000 * uint64_t(k) + 300);
    w.put<uint8_t>(0);
    for (int i = 0; i < 3; ++i) w.put<int16_t>(static_cast<int16_t>(logged[i]));
    for (int i = 0; i < 3; ++i) w.put<int16_t>(static_cast<int16_t>(cal.offsets[i]));
    for (int i = 0; i < 3; ++i) w.put<int16_t>(static_cast<int16_t>(mot[i]));
    w.put<uint8_t>(1);
    w.put<uint32_t>(0);
  }
  return out;
}

}  // namespace

// The raw field comes back within what the int16 cuts of MagX.. and MOX.. leave (1 mG each,
// through IRON^-1 / SCALE).
TEST(DataFlash, FullPriorCalibrationIsUnapplied) {
  for (bool reorder : {false, true}) {
    const PriorCalLog l = prior_cal_log(reorder);
    const Log log = parse_dataflash(l.w.b, "prior.bin", LogOptions{});
    ASSERT_EQ(log.mag.size(), l.raw.size());
    double worst = 0;
    for (size_t j = 0; j < l.raw.size(); ++j) worst = std::max(worst, (log.mag[j].mag - l.raw[j]).cwiseAbs().maxCoeff());
    EXPECT_LT(worst, 2.0) << "reorder " << reorder;
    EXPECT_GT(worst, 0.01) << "the int16 cut should show";
    EXPECT_TRUE(mentions(log, reorder ? "soft iron COMPASS_DIA2_X=1.08" : "soft iron COMPASS_DIA_X=1.08"));
    EXPECT_TRUE(mentions(log, "COMPASS_SCALE"));
    EXPECT_TRUE(mentions(log, "raw = IRON^-1 (logged - motor) / SCALE - offsets"));
  }
}

TEST(DataFlash, SingularPriorMatrixIsAnInputError) {
  Writer w = synthetic();
  for (const char* n : {"COMPASS_DIA_X", "COMPASS_DIA_Y", "COMPASS_DIA_Z", "COMPASS_ODI_X", "COMPASS_ODI_Y", "COMPASS_ODI_Z"})
    w.parm(n, 1.f);  // every entry 1: rank 1
  EXPECT_NE(input_error(w.b).find("singular"), std::string::npos) << input_error(w.b);
}

// The firmware's formula against a hand computation of correct_field (current order).
TEST(DataFlash, CorrectFieldByHand) {
  const ParamMap p = {{"COMPASS_OFS_X", 10}, {"COMPASS_DIA_X", 2}, {"COMPASS_DIA_Y", 1}, {"COMPASS_DIA_Z", 1},
                      {"COMPASS_ODI_X", 0.5}, {"COMPASS_SCALE", 1.2}};
  const ArduPilotCompass c = ardupilot_compass(p, 0);
  // (raw + ofs) = (11, 2, 3); ×1.2 = (13.2, 2.4, 3.6); matrix rows (2, .5, 0), (.5, 1, 0), (0, 0, 1)
  const Eigen::Vector3d got = ardupilot_correct_field(c, {1, 2, 3}, {0, 0, 1});
  EXPECT_NEAR(got.x(), 2 * 13.2 + 0.5 * 2.4, 1e-12);
  EXPECT_NEAR(got.y(), 0.5 * 13.2 + 2.4, 1e-12);
  EXPECT_NEAR(got.z(), 3.6 + 1, 1e-12);
  EXPECT_EQ(ardupilot_compass({{"COMPASS_SCALE", 2.0}}, 0).scale, 1.0);  // outside have_scale_factor's range
  EXPECT_TRUE(ardupilot_uncorrect_field(c, got, {0, 0, 1}).isApprox(Eigen::Vector3d(1, 2, 3), 1e-12));
}

TEST(DataFlash, EveryTruncationIsAnErrorOrDropsTheCutMessage) {
  const Writer w = synthetic();
  for (size_t cut = 0; cut < w.b.size(); ++cut) {
    const std::string part = w.b.substr(0, cut);
    const bool boundary = std::binary_search(w.starts.begin(), w.starts.end(), cut);
    try {
      const Log log = parse_dataflash(part, "cut.bin", LogOptions{});
      EXPECT_EQ(mentions(log, "cut off by the end of the file"), !boundary) << cut;
      EXPECT_LE(log.imu.size(), size_t(kImu));
    } catch (const InputError& e) {
      const std::string m = e.what();
      EXPECT_EQ(m.rfind("cut.bin", 0), 0u) << m;
      EXPECT_EQ(m.find('\n'), std::string::npos) << m;
    } catch (const DegenerateData& e) {  // cut before enough IMU or MAG messages: a diagnosis of what is left
      const std::string m = e.what();
      EXPECT_TRUE(m.find("no IMU messages") != std::string::npos || m.find("no MAG messages") != std::string::npos ||
                  m.find("in the log; need at least 10") != std::string::npos)
          << cut << ": " << m;
      EXPECT_EQ(m.find('\n'), std::string::npos) << m;
    }
  }
  const std::string cut = w.b.substr(0, w.b.size() - 7);  // into the last message, a MAG
  const Log log = parse_dataflash(cut, "cut.bin", LogOptions{});
  EXPECT_EQ(log.imu.size(), size_t(kImu));
  EXPECT_EQ(log.mag.size(), size_t(kMag - 1));
  EXPECT_TRUE(mentions(log, "cut.bin:" + std::to_string(w.starts.back()) + ": a MAG message cut off"));
}

namespace {

// What the calibration does not need and cannot be read is skipped with one note naming its type,
// offset and count; the IMU and MAG around it read as before.
void expect_reads_with_note(const std::string& bytes, const std::string& note) {
  const Log log = parse_dataflash(bytes, "bad.bin", LogOptions{});
  EXPECT_EQ(log.imu.size(), size_t(kImu));
  EXPECT_EQ(log.mag.size(), size_t(kMag));
  EXPECT_TRUE(has(log.notes, note)) << note << "\n" << (log.notes.empty() ? "" : log.notes.front());
  EXPECT_FALSE(has(log.warnings, note)) << "a note, not a warning: " << note;
}

// Writer::b with `extra` (whole messages) inserted after the k-th message.
std::string inserted(const Writer& w, size_t k, const std::string& extra) {
  std::string b = w.b;
  b.insert(w.starts[k], extra);
  return b;
}

}  // namespace

TEST(DataFlash, UnknownFormatCharacterSkipsTheType) {
  Writer w = synthetic();
  const size_t at = w.b.size();
  w.fmt(140, 3 + 4 + 4, "XYZ", "Ix", "TimeMS,Foo");
  expect_reads_with_note(w.b, "bad.bin:" + std::to_string(at) + ": type 140 (XYZ) skipped: unknown format character 'x'");
  Writer imu;  // where the calibration needs the type, it is refused naming it
  imu.fmt(128, 89, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns");
  imu.fmt(131, 3 + 4 + 4, "IMU", "Ix", "TimeMS,GyrX");
  const std::string e = input_error(imu.b);
  EXPECT_NE(e.find("bad.bin:89: IMU (type 131) cannot be read: unknown format character 'x'"), std::string::npos) << e;
}

// Copter 3.4 wrote BAR3 with an FMT length that disagrees with its format (33 for 29 bytes); its
// messages are framed by the FMT's length, as the firmware wrote them, and skipped.
TEST(DataFlash, TypeWhoseLengthDisagreesWithItsFormatIsSkipped) {
  Writer w = synthetic();
  Writer bar;
  bar.fmt(141, 33, "BAR3", "QffcfI", "TimeUS,Alt,Press,Temp,CRt,SMS");  // 3 + 26 = 29 bytes
  const std::string fmt = bar.b;
  for (int k = 0; k < 2; ++k) {
    bar.head(141);
    bar.b += std::string(30, '\x11');
  }
  const std::string with = inserted(w, 6, bar.b);
  expect_reads_with_note(with, "bad.bin:" + std::to_string(w.starts[6]) +
                                   ": type 141 (BAR3) skipped: its FMT gives length 33 but its format \"QffcfI\" needs 29; 2 "
                                   "of its messages left out");
  expect_reads_with_note(inserted(w, 6, fmt), "(BAR3) skipped: its FMT gives length 33");  // a type with no messages
  expect_reads_with_note(inserted(w, 6, fmt), "; 0 of its messages left out");
}

TEST(DataFlash, BytesThatAreNoMessageAreSteppedOver) {
  const Writer w = synthetic();
  {  // a broken header in the middle: that message is lost, the rest read
    std::string b = w.b;
    const size_t at = w.starts[50];
    b[at] = 'x';
    const Log log = parse_dataflash(b, "bad.bin", LogOptions{});
    EXPECT_EQ(log.imu.size() + log.mag.size(), size_t(kImu + kMag - 1));
    EXPECT_TRUE(has(log.notes, "bad.bin:" + std::to_string(at) + ": no message header (0x78 0x95 instead of 0xA3 0x95): "));
    EXPECT_TRUE(has(log.notes, "bytes in 1 run(s) that are no message skipped"));
  }
  {  // a type with no FMT, and garbage, between two messages
    std::string junk("\xA3\x95\xC8\x01\x02\x03\x04 garbage \xA3", 18);
    expect_reads_with_note(inserted(w, 20, junk), "bad.bin:" + std::to_string(w.starts[20]) +
                                                      ": a message of type 200, which no FMT before it defines: 18 bytes");
  }
  {  // column names that do not match the format
    Writer two = synthetic();
    two.fmt(142, 3 + 8, "TWO", "If", "TimeMS");
    expect_reads_with_note(two.b, "type 142 (TWO) skipped: 2 format characters but 1 column names");
  }
  {  // a second FMT that redefines a type
    Writer re = synthetic();
    re.fmt(140, 3 + 4, "ONE", "I", "TimeMS");
    re.fmt(140, 3 + 8, "ONE", "II", "TimeMS,V");
    expect_reads_with_note(re.b, "type 140 (ONE) skipped: a second FMT redefines it");
  }
}

// ArduCopter 3.1 and before: the FMT of FMT names four columns for its five format characters
// (libraries/DataFlash/DataFlash.h LOG_COMMON_STRUCTURES).
TEST(DataFlash, CopterThreeOneFmtOfFmtWithFourColumnNames) {
  Writer w = synthetic();
  Writer old;
  old.fmt(128, 89, "FMT", "BBnNZ", "Type,Length,Name,Format");
  std::string b = old.b + w.b.substr(w.starts[1]);
  const Log log = parse_dataflash(b, "old.bin", LogOptions{});
  EXPECT_EQ(log.imu.size(), size_t(kImu));
  EXPECT_EQ(log.mag.size(), size_t(kMag));
  const dataflash::File f = dataflash::read(b, "old.bin");
  EXPECT_TRUE(f.skipped.empty());
  EXPECT_EQ(f.formats.at(128).columns.back().name, "Columns");
  Writer broken;  // an FMT of FMT of another layout leaves nothing to read
  broken.fmt(128, 90, "FMT", "BBnNZB", "Type,Length,Name,Format,Columns,X");
  EXPECT_NE(input_error(broken.b + w.b.substr(w.starts[1])).find("bad.bin:0: FMT redefines the FMT message itself"),
            std::string::npos);
}

// PX4's sdlog2 writes DataFlash framing without an FMT of FMT (src/modules/sdlog2/sdlog2_messages.h).
TEST(DataFlash, Sdlog2LogIsRefusedNamingTheFormat) {
  Writer w;
  w.fmt(0x80 + 1, 3 + 8, "TIME", "Q", "StartTime");
  w.fmt(0x80 + 2, 3 + 16 + 64, "VER", "NZ", "Arch,FwGit");
  w.fmt(3, 3 + 36, "IMU", "fffffffff", "AccX,AccY,AccZ,GyroX,GyroY,GyroZ,MagX,MagY,MagZ");
  w.head(0x81);
  w.put<uint64_t>(1000);
  ASSERT_TRUE(is_dataflash(w.b));
  const std::string e = input_error(w.b);
  EXPECT_NE(e.find("bad.bin:0: a PX4 sdlog2 log (.px4log"), std::string::npos) << e;
  EXPECT_EQ(e.find('\n'), std::string::npos);
}

// The fuzzer's finding: an instance column of a wide type holding 3.27e9 (ArduPilot logs uint8).
TEST(DataFlash, InstanceOutOfRangeIsAnInputError) {
  Writer w;
  w.fmt(128, 89, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns");
  w.fmt(131, 3 + 8 + 8, "IMU", "QQ", "TimeUS,I");
  w.head(131);
  w.put<uint64_t>(1000);
  w.put<uint64_t>(3'270'000'000ull);
  const std::string e = input_error(w.b);
  EXPECT_NE(e.find("IMU instance I = 3.27e+09 is not an instance number (0 to 255)"), std::string::npos) << e;
}

TEST(DataFlash, FormatCharacterSizesAndScaling) {
  namespace df = dataflash;
  const std::pair<char, size_t> sizes[] = {{'a', 64}, {'b', 1}, {'B', 1}, {'h', 2}, {'H', 2}, {'i', 4}, {'I', 4},
                                           {'f', 4},  {'d', 8}, {'n', 4}, {'N', 16}, {'Z', 64}, {'c', 2}, {'C', 2},
                                           {'e', 4},  {'E', 4}, {'L', 4}, {'M', 1}, {'q', 8}, {'Q', 8}};
  for (const auto& [c, n] : sizes) EXPECT_EQ(df::char_size(c), n) << c;
  EXPECT_EQ(df::char_size('x'), 0u);
  Writer w;
  w.fmt(128, 89, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns");
  w.fmt(150, 3 + 2 + 2 + 4 + 4 + 4 + 1 + 8, "SCL", "cCeELbq", "A,B,C,D,E,F,G");
  w.head(150);
  w.put<int16_t>(-1234);
  w.put<uint16_t>(65000);
  w.put<int32_t>(-123456);
  w.put<uint32_t>(4000000000u);
  w.put<int32_t>(-351332423);
  w.put<int8_t>(-5);
  w.put<int64_t>(-(int64_t(1) << 40));
  const df::File f = df::read(w.b, "s.bin");
  const df::Format* fm = df::find(f, "SCL");
  ASSERT_NE(fm, nullptr);
  const df::Message& m = f.messages.at(150).at(0);
  const double want[] = {-12.34, 650.00, -1234.56, 40000000.00, -35.1332423, -5, -1099511627776.0};
  for (size_t i = 0; i < fm->columns.size(); ++i) EXPECT_NEAR(df::value(m, fm->columns[i]), want[i], 1e-9 * std::abs(want[i])) << i;
}

// Current layout: TimeUS, an instance column I, MAG with MOX.. and Health; two compasses.
TEST(DataFlash, NewLayoutInstancesAndHealth) {
  Writer w;
  w.fmt(128, 89, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns");
  w.fmt(129, 23, "PARM", "Nf", "Name,Value");
  w.fmt(131, 3 + 8 + 1 + 24, "IMU", "QBffffff", "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ");
  w.fmt(132, 3 + 8 + 1 + 18 + 1 + 4, "MAG", "QBhhhhhhhhhBI", "TimeUS,I,MagX,MagY,MagZ,OfsX,OfsY,OfsZ,MOX,MOY,MOZ,Health,S");
  w.parm("COMPASS_OFS2_X", 7.f);
  for (int k = 0; k < kImu; ++k) {
    for (uint8_t inst = 0; inst < 2; ++inst) {
      w.head(131);
      w.put<uint64_t>(2'000'000 + 20'000 * uint64_t(k));
      w.put<uint8_t>(inst);
      const Eigen::Vector3d g = gyro_at(k), a = accel_at(k);
      for (int i = 0; i < 3; ++i) w.put<float>(static_cast<float>(g[i]));
      for (int i = 0; i < 3; ++i) w.put<float>(static_cast<float>(a[i]));
    }
    if (k % 5 != 4) continue;
    const int j = k / 5;
    for (uint8_t inst = 0; inst < (j < 20 ? 1 : 2); ++inst) {  // instance 1 from j = 20 on
      w.head(132);
      w.put<uint64_t>(2'000'000 + 20'000 * uint64_t(k) + 500);
      w.put<uint8_t>(inst);
      for (int16_t v : logged_mag(j)) w.put<int16_t>(v + 10 * inst);
      for (int16_t v : {int16_t(inst ? 7 : 1), int16_t(2), int16_t(3)}) w.put<int16_t>(v);
      for (int16_t v : {int16_t(4), int16_t(5), int16_t(6)}) w.put<int16_t>(v);
      w.put<uint8_t>(j == 24 ? 0 : 1);  // one unhealthy message per instance
      w.put<uint32_t>(0);
    }
  }
  const Log log = parse_dataflash(w.b, "new.bin", LogOptions{});
  EXPECT_EQ(log.imu.size(), size_t(kImu));
  EXPECT_DOUBLE_EQ(log.imu[1].t, 2.02);
  ASSERT_EQ(log.mag.size(), size_t(kMag - 1));  // instance 0, the unhealthy one dropped
  EXPECT_DOUBLE_EQ(log.mag[0].mag[0], logged_mag(0)[0] - 1 - 4);
  EXPECT_DOUBLE_EQ(log.mag[0].mag[2], logged_mag(0)[2] - 3 - 6);
  EXPECT_TRUE(mentions(log, "1 MAG messages marked unhealthy (Health = 0) were dropped"));
  EXPECT_TRUE(mentions(log, "MAG I=0 (40), MAG I=1 (20)"));
  LogOptions second;
  second.mag_instance = 1;
  const Log log1 = parse_dataflash(w.b, "new.bin", second);
  ASSERT_EQ(log1.mag.size(), size_t(kMag / 2 - 1));
  EXPECT_DOUBLE_EQ(log1.mag[0].mag[0], logged_mag(20)[0] + 10 - 7 - 4);  // COMPASS_OFS2_X = 7 = logged
  EXPECT_TRUE(mentions(log1, "COMPASS_OFS2_*"));
  second.mag_instance = 2;
  EXPECT_THROW(parse_dataflash(w.b, "new.bin", second), InputError);
}


namespace {

// The old layout of synthetic() for `seconds` at rest on the ground (FRD: accel (0, 0, -g)), the
// gyro at its noise floor, MAG at 10 Hz with a few mG of noise, or all (0, 0, 0) as a compass
// that gave no data logs it.
std::string at_rest(int seconds, bool dead_compass) {
  Writer w;
  w.fmt(128, 89, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns");
  w.fmt(129, 23, "PARM", "Nf", "Name,Value");
  w.fmt(131, 31, "IMU", "Iffffff", "TimeMS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ");
  w.fmt(132, 25, "MAG", "Ihhhhhhhhh", "TimeMS,MagX,MagY,MagZ,OfsX,OfsY,OfsZ,MOfsX,MOfsY,MOfsZ");
  w.parm("COMPASS_USE", 1.f);
  for (int k = 0; k < 50 * seconds; ++k) {
    w.head(131);
    w.put<uint32_t>(1000 + 20 * k);
    for (int i = 0; i < 3; ++i) w.put<float>(static_cast<float>(1e-4 * std::sin(0.7 * k + i)));
    for (float a : {0.02f * float(k % 3), -0.01f * float(k % 2), -9.81f}) w.put<float>(a);
    if (k % 5 != 4) continue;
    w.head(132);
    w.put<uint32_t>(1000 + 20 * k + 3);
    const int j = k / 5;
    const std::array<int16_t, 3> m = {int16_t(210 + j % 4), int16_t(-35 + j % 3), int16_t(420 - j % 5)};
    for (int16_t v : m) w.put<int16_t>(dead_compass ? 0 : v);
    for (int i = 0; i < 6; ++i) w.put<int16_t>(0);
  }
  return w.b;
}

std::string slurp_file(const std::string& p) {
  std::ifstream in(p);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

}  // namespace

TEST(DataFlash, DeadCompassIsDegenerateData) {
  try {
    parse_dataflash(at_rest(60, true), "dead.bin", LogOptions{});
    ADD_FAILURE() << "expected DegenerateData";
  } catch (const DegenerateData& e) {
    EXPECT_NE(std::string(e.what()).find("dead.bin: every one of the 600 MAG messages reads (0, 0, 0) mG"), std::string::npos)
        << e.what();
  }
}

// The CLI on a log at rest and on a dead compass: a diagnosis (exit 3) and no output file; `info`
// describes the log, the refusal included, and exits 0.
TEST(DataFlash, CalibrateAtRestOrWithADeadCompassIsADiagnosis) {
  const std::pair<bool, const char*> cases[] = {{false, ": no rotation (0\xC2\xB0 of turn"},
                                                {true, ": every one of the 600 MAG messages reads (0, 0, 0) mG"}};
  for (const auto& [dead, want] : cases) {
    const std::string path = ::testing::TempDir() + (dead ? "ironcal_df_dead.bin" : "ironcal_df_rest.bin");
    { std::ofstream(path, std::ios::binary) << at_rest(60, dead); }
    const std::string out = ::testing::TempDir() + "ironcal_df_cal.json", err = ::testing::TempDir() + "ironcal_df.err";
    const int raw = std::system((std::string(IRONCAL_CLI) + " calibrate " + path + " -o " + out + " 2>" + err + " >/dev/null").c_str());
    ASSERT_TRUE(WIFEXITED(raw));
    EXPECT_EQ(WEXITSTATUS(raw), 3) << path;
    const std::string text = slurp_file(err);
    EXPECT_NE(text.find("cannot calibrate: " + path + want), std::string::npos) << text;
    EXPECT_FALSE(std::filesystem::exists(out));
    const int info = std::system((std::string(IRONCAL_CLI) + " info " + path + " >" + err + " 2>&1").c_str());
    ASSERT_TRUE(WIFEXITED(info));
    EXPECT_EQ(WEXITSTATUS(info), 0) << path;
    const std::string described = slurp_file(err);
    EXPECT_NE(described.find("calibrate will stop"), std::string::npos) << described;
    std::filesystem::remove(err);
    std::filesystem::remove(path);
  }
}

namespace {

// The old layout of synthetic(): IMU at 50 Hz and MAG every `mag_every`-th IMU message, in pieces
// of `seconds` each, the second starting `gap_s` after the first ends.
std::string pieces(double seconds1, int mag_every1, double gap_s, double seconds2, int mag_every2) {
  Writer w;
  w.fmt(128, 89, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns");
  w.fmt(131, 31, "IMU", "Iffffff", "TimeMS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ");
  w.fmt(132, 25, "MAG", "Ihhhhhhhhh", "TimeMS,MagX,MagY,MagZ,OfsX,OfsY,OfsZ,MOfsX,MOfsY,MOfsZ");
  int k = 0;
  const auto piece = [&](double t0_ms, double seconds, int mag_every) {
    for (int i = 0; i < int(50 * seconds); ++i, ++k) {
      const auto t = static_cast<uint32_t>(t0_ms + 20 * i);
      w.head(131);
      w.put<uint32_t>(t);
      const Eigen::Vector3d g = gyro_at(k), a = accel_at(k);
      for (int j = 0; j < 3; ++j) w.put<float>(static_cast<float>(g[j]));
      for (int j = 0; j < 3; ++j) w.put<float>(static_cast<float>(a[j]));
      if (i % mag_every) continue;
      w.head(132);
      w.put<uint32_t>(t + 3);
      for (int16_t v : logged_mag(k)) w.put<int16_t>(v);
      for (int j = 0; j < 6; ++j) w.put<int16_t>(0);
    }
  };
  piece(1000, seconds1, mag_every1);
  piece(1000 + 1000 * (seconds1 + gap_s), seconds2, mag_every2);
  return w.b;
}

}  // namespace

// The rate within the pieces: a 10 Hz MAG with one 628 s gap is 10 Hz, the gap reported.
TEST(DataFlash, RateByTheMedianIntervalWithTheGapReported) {
  const Log log = parse_dataflash(pieces(4, 5, 628, 4, 5), "gap.bin", LogOptions{});
  EXPECT_EQ(log.mag.size(), 80u);
  EXPECT_TRUE(has(log.notes, "gap.bin: magnetometer rate: 10 Hz (80 samples over 636 s; 1 gap(s) left out: 628 s at 4.9 s)"))
      << (log.notes.empty() ? "" : log.notes.back());
  std::vector<double> t;
  for (const MagSample& m : log.mag) t.push_back(m.t);
  const StreamRate r = stream_rate(t);
  EXPECT_NEAR(r.hz, 10, 1e-6);
  ASSERT_EQ(r.gaps.size(), 1u);
  EXPECT_NEAR(r.gaps[0].to - r.gaps[0].from, 628.1, 1e-6);
  EXPECT_EQ(stream_rate({1.0}).hz, 0);
  // Bursts (5 samples 2 ms apart every 0.1 s) are about 52 Hz, not the 500 Hz of the median interval.
  std::vector<double> bursts;
  for (int k = 0; k < 100; ++k) bursts.push_back(0.1 * (k / 5) + 0.002 * (k % 5));
  EXPECT_NEAR(stream_rate(bursts).hz, 99.0 / (0.1 * 19 + 0.008), 1e-9);
}

// calibrate --from/--to reads the whole log (for the attitude) but judges the rate in the window:
// 200 samples at 1 Hz and 100 at 10 Hz are 1.42 Hz, the last 10 s alone 10 Hz. A slow
// magnetometer is read with a warning, not refused: the calibration judges what it determines.
TEST(DataFlash, RateIsJudgedInsideTheCheckWindow) {
  const std::string b = pieces(200, 50, 0, 10, 5);  // MAG at 1 Hz for 200 s, then at 10 Hz
  const Log slow = parse_dataflash(b, "slow.bin", LogOptions{});
  const std::string rate = "the magnetometer (MAG) is logged at 1.42 Hz (300 samples over 210 s)";
  EXPECT_EQ(slow.slow_magnetometer.rfind(rate, 0), 0u) << slow.slow_magnetometer;
  EXPECT_TRUE(has(slow.warnings, "slow.bin: " + rate));
  LogOptions opt;
  opt.check_window = TimeWindow{201.5, 1e9};
  const Log log = parse_dataflash(b, "slow.bin", opt);
  EXPECT_EQ(log.mag.size(), 200u + 100u);  // read whole
  EXPECT_TRUE(has(log.notes, "magnetometer rate between --from and --to: 10 Hz")) << log.notes.back();
  EXPECT_EQ(log.slow_magnetometer, "");
}

// A slow MAG gets ArduPilot's advice: MAG is a streaming message, thinned by the logger's rate
// limits; the log's own limit below 10 Hz is named.
TEST(DataFlash, SlowMagnetometerNamesTheLoggersRateLimit) {
  const Log slow = parse_dataflash(pieces(200, 50, 0, 10, 50), "slow.bin", LogOptions{});  // MAG at 1 Hz
  EXPECT_NE(slow.slow_magnetometer.find("set LOG_FILE_RATEMAX"), std::string::npos) << slow.slow_magnetometer;
  EXPECT_NE(slow.slow_magnetometer.find("sets none of them below 10 Hz"), std::string::npos) << slow.slow_magnetometer;
  DataflashWriteOptions d;
  d.parameters = {{"LOG_FILE_RATEMAX", 1}, {"LOG_DARM_RATEMAX", 0}, {"LOG_BLK_RATEMAX", 25}};
  const Log limited = parse_dataflash(format_dataflash(slow, d), "limited.bin", LogOptions{});
  EXPECT_NE(limited.slow_magnetometer.find("(this log: LOG_FILE_RATEMAX = 1)"), std::string::npos) << limited.slow_magnetometer;
  EXPECT_TRUE(std::any_of(limited.warnings.begin(), limited.warnings.end(),
                          [](const std::string& w) { return w.find("LOG_FILE_RATEMAX = 1)") != std::string::npos; }));
  // At 10 Hz there is no advice.
  EXPECT_EQ(parse_dataflash(pieces(20, 5, 0, 10, 5), "fast.bin", LogOptions{}).slow_magnetometer, "");
}

// The fuzzer's finding: a TimeUS the reader accepts (here 1.81e19 µs) that the writer's uint64
// range check refused with std::logic_error. Reader and writer now agree on the whole range.
TEST(DataFlash, EveryTimeTheReaderAcceptsIsWrittenAgain) {
  Writer w;
  w.fmt(128, 89, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns");
  w.fmt(131, 3 + 8 + 24, "IMU", "Qffffff", "TimeUS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ");
  w.fmt(132, 3 + 8 + 6, "MAG", "Qhhh", "TimeUS,MagX,MagY,MagZ");
  const uint64_t t0 = 18'100'000'000'000'000'000ull;
  for (int k = 0; k < kImu; ++k) {
    w.head(131);
    w.put<uint64_t>(t0 + 20'480 * uint64_t(k));  // multiples of the doubles' 2048 µs spacing there
    for (int i = 0; i < 6; ++i) w.put<float>(static_cast<float>(i < 3 ? gyro_at(k)[i] : accel_at(k)[i - 3]));
    if (k % 5) continue;
    w.head(132);
    w.put<uint64_t>(t0 + 20'480 * uint64_t(k) + 2048);
    for (int16_t v : logged_mag(k)) w.put<int16_t>(v);
  }
  const Log log = parse_dataflash(w.b, "late.bin", LogOptions{});
  ASSERT_EQ(log.imu.size(), size_t(kImu));
  std::string again;
  EXPECT_NO_THROW(again = format_dataflash(log, DataflashWriteOptions{}));
  LogOptions lenient;
  lenient.allow_saturation = true;
  EXPECT_EQ(parse_dataflash(again, "again.bin", lenient).imu.size(), size_t(kImu));
}

// The old layout of a second compass: its own type MAG2 (ArduCopter 3.x), chosen by --mag 1.
TEST(DataFlash, SecondCompassAsItsOwnType) {
  const Writer w = synthetic();
  Writer two;
  two.fmt(133, 25, "MAG2", "Ihhhhhhhhh", "TimeMS,MagX,MagY,MagZ,OfsX,OfsY,OfsZ,MOfsX,MOfsY,MOfsZ");
  std::string b = w.b.substr(0, w.starts[4]) + two.b;
  for (size_t k = 4; k < w.starts.size(); ++k) {
    const size_t end = k + 1 < w.starts.size() ? w.starts[k + 1] : w.b.size();
    const std::string m = w.b.substr(w.starts[k], end - w.starts[k]);
    b += m;
    if (static_cast<uint8_t>(m[2]) != 132) continue;
    std::string second = m;
    second[2] = static_cast<char>(133);
    second[3 + 4] = static_cast<char>(second[3 + 4] + 1);  // another MagX
    b += second;
  }
  LogOptions opt;
  opt.mag_instance = 1;
  const Log log = parse_dataflash(b, "two.bin", opt);
  ASSERT_EQ(log.mag.size(), size_t(kMag));
  EXPECT_EQ(log.mag_instance, 1);
  EXPECT_EQ(log.source, "dataflash MAG2");
  EXPECT_TRUE(has(log.notes, "streams in the log: MAG (40), MAG2 (40)"));
  const Log first = parse_dataflash(b, "two.bin", LogOptions{});
  EXPECT_EQ(first.source, "dataflash MAG");
}

// A valid log too short to calibrate (a log cut at a message boundary after 3 MAG messages, like
// the 80 KB fixtures other tools keep) and one without MAG messages: each a diagnosis of its data
// (DegenerateData, exit 3), never bad input; `info` describes the short one and exits 0.
TEST(DataFlash, TooFewOrNoMagnetometerSamplesIsADiagnosis) {
  const Writer full = synthetic();
  size_t mags = 0, cut = full.b.size(), no_mag_end = 0;
  std::string no_mag;
  for (size_t i = 0; i < full.starts.size(); ++i) {
    const size_t from = full.starts[i], to = i + 1 < full.starts.size() ? full.starts[i + 1] : full.b.size();
    const bool is_mag = static_cast<uint8_t>(full.b[from + 2]) == 132;
    if (is_mag && ++mags == 4 && cut == full.b.size()) cut = from;
    if (!is_mag) no_mag += full.b.substr(from, to - from);
    no_mag_end = to;
  }
  ASSERT_EQ(no_mag_end, full.b.size());
  const std::pair<std::string, std::string> cases[] = {
      {full.b.substr(0, cut), ": only 3 distinct magnetometer samples in the log; need at least 10: record longer"},
      {no_mag, ": no MAG messages: the log has no magnetometer stream to read"}};
  // Without MAG messages, the vehicle's logging mask says whether the compass was left out.
  const auto with_mask = [&](float mask) {
    Writer w;
    w.fmt(140, 67, "MSG", "Z", "Message");
    w.head(140);
    w.text("ArduCopter V3.1.3 (92cdd2a3)", 64);
    w.parm("LOG_BITMASK", mask);
    return no_mag + w.b;
  };
  const std::pair<std::string, std::string> masks[] = {
      {with_mask(958), ": LOG_BITMASK = 958 leaves the compass out (bit 13, MASK_LOG_COMPASS of ArduCopter): set that bit"},
      {with_mask(958 + 8192), ": LOG_BITMASK = 9150 logs the compass (bit 13, MASK_LOG_COMPASS of ArduCopter), yet no MAG"}};
  for (const auto& [bytes, want] : masks) {
    try {
      parse_dataflash(bytes, "short.bin", LogOptions{});
      ADD_FAILURE() << "expected DegenerateData: " << want;
    } catch (const DegenerateData& e) {
      EXPECT_NE(std::string(e.what()).find("no MAG messages: the log has no magnetometer stream to read" + want), std::string::npos)
          << e.what();
    }
  }
  for (const auto& [bytes, want] : cases) {
    try {
      parse_dataflash(bytes, "short.bin", LogOptions{});
      ADD_FAILURE() << "expected DegenerateData: " << want;
    } catch (const DegenerateData& e) {
      EXPECT_NE(std::string(e.what()).find("short.bin" + want), std::string::npos) << e.what();
    }
  }
  const std::string path = ::testing::TempDir() + "ironcal_df_short.bin", err = ::testing::TempDir() + "ironcal_df_short.err";
  const std::string out = ::testing::TempDir() + "ironcal_df_short.json";
  { std::ofstream(path, std::ios::binary) << cases[0].first; }
  const int raw = std::system((std::string(IRONCAL_CLI) + " calibrate " + path + " -o " + out + " 2>" + err + " >/dev/null").c_str());
  ASSERT_TRUE(WIFEXITED(raw));
  EXPECT_EQ(WEXITSTATUS(raw), 3);
  EXPECT_FALSE(std::filesystem::exists(out));
  const int info = std::system((std::string(IRONCAL_CLI) + " info " + path + " >" + err + " 2>&1").c_str());
  ASSERT_TRUE(WIFEXITED(info));
  EXPECT_EQ(WEXITSTATUS(info), 0);
  const std::string described = slurp_file(err);
  EXPECT_NE(described.find("magnetometer: 3 samples"), std::string::npos) << described;
  EXPECT_NE(described.find("calibrate will stop"), std::string::npos) << described;
  std::filesystem::remove(err);
  std::filesystem::remove(path);
}
