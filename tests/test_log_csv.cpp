// Log CSV reader/writer: bad-input corpus (tests/data/bad), tolerated variants, unit/sign/axis
// conversions, multi-rate rows, round trip, the real excerpts of tests/data.
#include "io/log_csv.hpp"
#include "io/text.hpp"
#include "util/errors.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cctype>
#include <climits>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>

using namespace ironcal::app;
using ::testing::HasSubstr;

namespace {

const std::string kHeader = "t,gx,gy,gz,ax,ay,az,mx,my,mz";

// Row i of a clean 100 Hz log: every value distinct, rates and field plausible.
std::vector<std::string> clean_cells(int i) {
  char b[160];
  std::snprintf(b, sizeof b, "%.2f,%.4f,%.4f,%.4f,%.3f,%.3f,%.3f,%.2f,%.2f,%.2f", 0.01 * i, 0.01 * std::sin(i),
                0.02 * std::cos(i), 0.05 + 0.001 * i, 0.1 + 0.01 * std::sin(i), -0.2, 9.8 + 0.01 * std::cos(i),
                20 + std::sin(i), 5 + std::cos(i), -40 + 0.1 * i);
  std::vector<std::string> cells;
  std::string s = b;
  for (size_t pos = 0;;) {
    const size_t c = s.find(',', pos);
    cells.push_back(s.substr(pos, c - pos));
    if (c == std::string::npos) break;
    pos = c + 1;
  }
  return cells;
}
std::string join(const std::vector<std::string>& cells, const std::string& sep = ",") {
  std::string out;
  for (size_t i = 0; i < cells.size(); ++i) out += (i ? sep : "") + cells[i];
  return out;
}
std::string clean_csv(int n = 20, const std::string& eol = "\n") {
  std::string out = kHeader + eol;
  for (int i = 0; i < n; ++i) out += join(clean_cells(i)) + eol;
  return out;
}

Log parse(const std::string& text, const LogOptions& opt = {}) { return parse_log(text, "log.csv", opt); }
std::string error_of(const std::string& text, const LogOptions& opt = {}) {
  try {
    parse(text, opt);
  } catch (const InputError& e) {
    return e.what();
  }
  ADD_FAILURE() << "no InputError for:\n" << text.substr(0, 400);
  return {};
}

void expect_same_samples(const Log& a, const Log& b, bool same_lines = true) {
  ASSERT_EQ(a.imu.size(), b.imu.size());
  ASSERT_EQ(a.mag.size(), b.mag.size());
  ASSERT_EQ(a.truth.size(), b.truth.size());
  for (size_t i = 0; i < a.imu.size(); ++i) {
    EXPECT_EQ(a.imu[i].t, b.imu[i].t);
    EXPECT_EQ(a.imu[i].gyro, b.imu[i].gyro);
    EXPECT_EQ(a.imu[i].accel, b.imu[i].accel);
    if (same_lines) {
      EXPECT_EQ(a.imu[i].line, b.imu[i].line);
    }
  }
  for (size_t i = 0; i < a.mag.size(); ++i) {
    EXPECT_EQ(a.mag[i].t, b.mag[i].t);
    EXPECT_EQ(a.mag[i].mag, b.mag[i].mag);
  }
  for (size_t i = 0; i < a.truth.size(); ++i) {
    EXPECT_EQ(a.truth[i].t, b.truth[i].t);
    EXPECT_EQ(a.truth[i].q_b2t.coeffs(), b.truth[i].q_b2t.coeffs());
    EXPECT_EQ(a.truth[i].moving, b.truth[i].moving);
  }
}

template <class F>
std::string message_of(F f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "(no InputError)";
}

std::string data_path(const std::string& rel) { return std::string(IRONCAL_SOURCE_DIR) + "/tests/data/" + rel; }

}  // namespace

// ---- bad input: one fixture per class; the message names file, line and column -------------

struct BadCase {
  const char* file;
  const char* where;   // "FILE:LINE:COLUMN:" part after the directory
  const char* phrase;  // what the message must say
};

void PrintTo(const BadCase& c, std::ostream* os) { *os << c.file; }  // readable test names in ctest

class LogCsvBadInput : public ::testing::TestWithParam<BadCase> {};

TEST_P(LogCsvBadInput, ThrowsOneLineNamingTheSpot) {
  const BadCase& c = GetParam();
  const std::string path = std::string(IRONCAL_SOURCE_DIR) + "/tests/data/bad/" + c.file;
  try {
    read_log(path, {});
    FAIL() << "no error for " << c.file;
  } catch (const InputError& e) {
    const std::string msg = e.what();
    EXPECT_EQ(msg.rfind(path, 0), 0u) << msg;
    EXPECT_THAT(msg, HasSubstr(std::string("/") + c.where)) << msg;
    EXPECT_THAT(msg, HasSubstr(c.phrase)) << msg;
    EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
  }
}

INSTANTIATE_TEST_SUITE_P(
    LogCsvCorpus, LogCsvBadInput,
    ::testing::Values(BadCase{"empty.csv", "empty.csv: ", "empty file"},
                      BadCase{"blank_only.csv", "blank_only.csv: ", "no header"},
                      BadCase{"missing_columns.csv", "missing_columns.csv:1: ", "missing column(s) gy (header: \"time\""},
                      BadCase{"missing_columns.csv", "missing_columns.csv:1: ", "--columns"},
                      BadCase{"no_header.csv", "no_header.csv:1: ", "needs a header row"},
                      BadCase{"partial_ground_truth.csv", "partial_ground_truth.csv:1: ", "all four"},
                      BadCase{"not_a_number.csv", "not_a_number.csv:7:gy: ", "not a number: \"abc\""},
                      BadCase{"nan_cell.csv", "nan_cell.csv:5:mx: ", "not a finite number: \"nan\""},
                      BadCase{"inf_cell.csv", "inf_cell.csv:6:ax: ", "not a finite number: \"-inf\""},
                      BadCase{"huge_cell.csv", "huge_cell.csv:6:ax: ", "too large to be a reading: \"1e308\""},
                      BadCase{"time_backwards.csv", "time_backwards.csv:9:t: ", "time goes backwards"},
                      BadCase{"partial_group.csv", "partial_group.csv:6:gy: ", "partly filled group"},
                      BadCase{"empty_time.csv", "empty_time.csv:8:t: ", "empty time"},
                      BadCase{"moving_not_flag.csv", "moving_not_flag.csv:5:moving: ", "0 or 1"},
                      BadCase{"zero_quaternion.csv", "zero_quaternion.csv:11:gt_qw: ", "zero norm"},
                      BadCase{"nul_bytes.csv", "nul_bytes.csv:4: ", "not a text CSV (control byte 0x00"},
                      BadCase{"binary_garbage.csv", "binary_garbage.csv:1: ", "not a text CSV"},
                      BadCase{"utf16.csv", "utf16.csv: ", "UTF-16"},
                      BadCase{"too_few_imu.csv", "too_few_imu.csv: ", "only 6 IMU samples"},
                      BadCase{"too_few_mag.csv", "too_few_mag.csv: ", "only 4 distinct magnetometer samples"},
                      BadCase{"gyro_in_deg.csv", "gyro_in_deg.csv: ", "pass --gyro-units deg/s"},
                      BadCase{"accel_in_g.csv", "accel_in_g.csv: ", "pass --accel-units g"}),
    [](const auto& test) {
      std::string n = test.param.file;
      n = n.substr(0, n.find('.')) + std::to_string(test.index);
      for (char& ch : n) ch = std::isalnum(static_cast<unsigned char>(ch)) ? ch : '_';
      return n;
    });

TEST(LogCsvErrors, ColumnIsTheHeaderTextOfTheFile) {
  std::string text = "Time (s),Gyroscope X (deg/s),Gyroscope Y (deg/s),Gyroscope Z (deg/s),Accelerometer X (g),"
                     "Accelerometer Y (g),Accelerometer Z (g),Magnetometer X (uT),Magnetometer Y (uT),Magnetometer Z (uT)\n"
                     "0,1,2,3,0,0,1,20,5,-40\n0.01,1,x2,3,0,0,1,20,5,-40\n";
  EXPECT_THAT(error_of(text), HasSubstr("log.csv:3:Gyroscope Y (deg/s): not a number: \"x2\""));
}

TEST(LogCsvErrors, AccelInMetersWhenGIsGiven) {
  LogOptions opt;
  opt.accel_units = AccelUnits::G;
  EXPECT_THAT(error_of(clean_csv(), opt), HasSubstr("pass --accel-units m/s2"));
}

TEST(LogCsvErrors, ExplicitUnitsBeatTheHeader) {
  std::string text = clean_csv();
  text.replace(0, kHeader.size(), "t,gx (deg/s),gy (deg/s),gz (deg/s),ax,ay,az,mx,my,mz");
  LogOptions opt;
  opt.columns = parse_column_map("gx=gx (deg/s),gy=gy (deg/s),gz=gz (deg/s)");
  EXPECT_NEAR(parse(text, opt).imu[3].gyro.z(), 0.053 * M_PI / 180, 1e-15);  // inferred from header
  opt.gyro_units = GyroUnits::RadPerSec;
  EXPECT_DOUBLE_EQ(parse(text, opt).imu[3].gyro.z(), 0.053);
}

TEST(LogCsvErrors, HeaderProblems) {
  EXPECT_THAT(error_of("t,gx,gy,gz,ax,ay,az,mx,my,mz,gx\n0,1,1,1,0,0,9.8,1,1,1,2\n"),
              HasSubstr("log.csv:1: columns \"gx\" and \"gx\" both match gx"));
  LogOptions opt;
  opt.columns = {{"gx", "Gyro 1"}};
  EXPECT_THAT(error_of(clean_csv(), opt), HasSubstr("log.csv:1: --columns maps gx to \"Gyro 1\", which is not in the header"));
  EXPECT_THAT(error_of("\x01\x02garbage\xff,\xfe\n1,2\n"), HasSubstr("log.csv:1: the file is not a text CSV"));
  EXPECT_THAT(error_of("t,gx,gy,gz,ax,ay,az,mx,my,mz\n"), HasSubstr("log.csv: no data rows"));
  EXPECT_THAT(error_of("\n\nt;gx;gy;gz;ax;ay;az;mx;my;mz\n0;1;2;3;4;5;6;7;8;9\n"), HasSubstr("log.csv:3: the header has no commas"));
  EXPECT_THAT(error_of("Time (s),timestamp,gx,gy,gz,ax,ay,az,mx,my,mz\n"), HasSubstr("both match t"));
}

// A saturated gyro is not refused: the attitude chains are cut across its pinned samples.
TEST(LogCsvErrors, SaturatedGyroIsASpanNotAnError) {
  const Log log = read_log(std::string(IRONCAL_SOURCE_DIR) + "/tests/data/saturated_gyro.csv", {});
  ASSERT_EQ(log.gyro_saturated.size(), 1u);
  EXPECT_DOUBLE_EQ(log.gyro_saturated[0].from, 0.09);  // the neighbours bound the unknown rotation
  EXPECT_DOUBLE_EQ(log.gyro_saturated[0].to, 0.16);
  ASSERT_EQ(log.warnings.size(), 1u);
  EXPECT_THAT(log.warnings[0], HasSubstr("saturated_gyro.csv:12:gz: saturated: 6 consecutive"));
  EXPECT_THAT(log.warnings[0], HasSubstr("the attitude is cut there"));
}

TEST(LogCsvErrors, SaturationNeedsARunAtAFarExtreme) {
  const auto with_run = [](int len, const char* value, int col) {
    std::string out = kHeader + "\n";
    for (int i = 0; i < 30; ++i) {
      auto cells = clean_cells(i);
      if (i >= 10 && i < 10 + len) cells[col] = value;
      out += join(cells) + "\n";
    }
    return out;
  };
  EXPECT_NO_THROW(parse(with_run(4, "4.5", 1)));    // too short a run
  EXPECT_NO_THROW(parse(with_run(30, "0.25", 1)));  // a constant axis is not saturated
  EXPECT_THAT(error_of(with_run(5, "-3000", 8)), HasSubstr("log.csv:12:my: saturated: 5 consecutive"));
  LogOptions opt;
  opt.allow_saturation = true;
  const Log log = parse(with_run(5, "4.5", 4), opt);
  ASSERT_EQ(log.warnings.size(), 1u);
  EXPECT_THAT(log.warnings[0], HasSubstr("log.csv:12:ax: saturated"));
}

TEST(LogCsvErrors, NeverCrashesOnMutatedInput) {
  const std::string base = clean_csv(15);
  std::mt19937 rng(7);
  const char alphabet[] = ",\n\r\" .-+e0123456789naif\t\x00\x7f\xef\xbb\xbf";
  for (int iter = 0; iter < 3000; ++iter) {
    std::string s = base;
    const int edits = 1 + static_cast<int>(rng() % 8);
    for (int e = 0; e < edits && !s.empty(); ++e) {
      const size_t pos = rng() % s.size();
      const char c = alphabet[rng() % (sizeof alphabet - 1)];
      switch (rng() % 4) {
        case 0: s[pos] = c; break;
        case 1: s.insert(pos, 1, c); break;
        case 2: s.erase(pos, 1 + rng() % 20); break;
        default: s.resize(pos); break;
      }
    }
    try {
      const Log log = parse(s);
      EXPECT_GE(log.imu.size(), 10u);
    } catch (const InputError& e) {
      EXPECT_EQ(std::string(e.what()).find('\n'), std::string::npos);
    }
  }
}

// ---- tolerated variants give the clean samples ----------------------------------------------

TEST(LogCsvVariants, SameSamplesAsCleanText) {
  const std::string clean = clean_csv();
  const Log ref = parse(clean);
  ASSERT_EQ(ref.imu.size(), 20u);
  ASSERT_EQ(ref.mag.size(), 20u);
  expect_same_samples(ref, parse(clean_csv(20, "\r\n")));
  expect_same_samples(ref, parse("\xEF\xBB\xBF" + clean));
  expect_same_samples(ref, parse(clean_csv(20, "\r")));  // old Mac line ends
  expect_same_samples(ref, parse(clean_csv(20, ", \t\r\n")));  // trailing comma and whitespace
  std::string quoted = clean;
  quoted.replace(0, kHeader.size(), "\"t\", \"gx\",gy ,\tgz,ax,ay,az,mx,my,\"mz\"");
  expect_same_samples(ref, parse(quoted));

  // Cells around their numbers: blanks, quotes, a '+': the same numbers as the bare cells (which
  // the reader parses in place, the others through its general path).
  std::string decorated = kHeader + "\n";
  for (int i = 0; i < 20; ++i) {
    auto c = clean_cells(i);
    for (size_t k = 0; k < c.size(); ++k) {
      const int form = static_cast<int>((i + k) % 6);
      if (form == 1) c[k] = " " + c[k];
      if (form == 2) c[k] += "\t";
      if (form == 3) c[k] = "\"" + c[k] + "\"";
      if (form == 4 && c[k][0] != '-') c[k] = "+" + c[k];
    }
    decorated += join(c) + "\n";
  }
  expect_same_samples(ref, parse(decorated));

  // Reordered and extra columns; rows longer or shorter than the header.
  const std::vector<int> order = {9, 3, 0, 7, 1, 8, 5, 2, 4, 6};
  std::vector<std::string> names = {"t", "gx", "gy", "gz", "ax", "ay", "az", "mx", "my", "mz"}, hdr;
  for (int k : order) hdr.push_back(names[k]);
  hdr.insert(hdr.begin() + 4, "temperature");
  std::string shuffled = join(hdr) + ",note\n";
  for (int i = 0; i < 20; ++i) {
    auto c = clean_cells(i);
    std::vector<std::string> row;
    for (int k : order) row.push_back(c[k]);
    row.insert(row.begin() + 4, "21.5");
    shuffled += join(row) + (i % 2 ? ",hello,extra,cells\n" : "\n");
  }
  expect_same_samples(ref, parse(shuffled));

  // Blank and whitespace-only lines shift line numbers but not samples.
  std::string spaced = "\n" + kHeader + "\n\n";
  for (int i = 0; i < 20; ++i) spaced += join(clean_cells(i)) + (i % 3 ? "\n" : "\n   \n,,,\n");
  const Log sp = parse(spaced);
  expect_same_samples(ref, sp, false);
  EXPECT_EQ(sp.imu[0].line, 4);
  EXPECT_EQ(ref.imu[0].line, 2);
  EXPECT_EQ(sp.data_rows, 20);
}

TEST(LogCsvVariants, FewerCellsThanHeaderAreEmpty) {
  std::string text = kHeader + ",gt_qw,gt_qx,gt_qy,gt_qz,moving\n";
  for (int i = 0; i < 20; ++i) text += join(clean_cells(i)) + (i < 5 ? ",0,0,0,2,0\n" : "\n");
  const Log log = parse(text);
  EXPECT_TRUE(log.has_moving_column);
  ASSERT_EQ(log.truth.size(), 5u);
  EXPECT_EQ(log.truth[0].q_b2t.coeffs(), Eigen::Vector4d(0, 0, 1, 0));  // normalised (x,y,z,w)
  EXPECT_FALSE(log.truth[0].moving);
  EXPECT_EQ(log.imu.size(), 20u);
}

TEST(LogCsvVariants, ForeignHeaderRecognised) {
  std::string text = "Time (s),Gyroscope X (deg/s),Gyroscope Y (deg/s),Gyroscope Z (deg/s),Accelerometer X (g),"
                     "Accelerometer Y (g),Accelerometer Z (g),Magnetometer X (uT),Magnetometer Y (uT),Magnetometer Z (uT)\n";
  for (int i = 0; i < 12; ++i) text += std::to_string(i) + ",90,0,-180,0,0.5,1," + std::to_string(20 + i) + ",5,-40\n";
  const Log log = parse(text);
  EXPECT_NEAR(log.imu[0].gyro.x(), M_PI / 2, 1e-15);
  EXPECT_NEAR(log.imu[0].gyro.z(), -M_PI, 1e-15);
  EXPECT_NEAR(log.imu[0].accel.z(), 9.80665, 1e-15);
  EXPECT_NEAR(log.imu[0].accel.y(), 9.80665 / 2, 1e-15);
  EXPECT_EQ(log.field_units, "uT");  // from "Magnetometer X (uT)"
  EXPECT_EQ(parse(clean_csv()).field_units, "log");
}

// ---- conversions -----------------------------------------------------------------------------

TEST(LogCsvConversions, UnitsSignAxesAndTime) {
  std::string text = kHeader + "\n";
  for (int i = 0; i < 12; ++i) text += std::to_string(1000 * i) + ",10,-20,30,0.1,-0.2,-1," + std::to_string(20 + i) + ",5,-40\n";
  LogOptions opt;
  opt.gyro_units = GyroUnits::DegPerSec;
  opt.accel_units = AccelUnits::G;
  opt.accel_sign = AccelSign::Gravity;
  opt.time_units = TimeUnits::Milliseconds;
  opt.gyro_axes = parse_axis_map("-x,y,-z", "--gyro-axes");
  opt.accel_axes = parse_axis_map("y,x,z", "--accel-axes");
  opt.mag_axes = parse_axis_map("-y,x,z", "--mag-axes");
  const Log log = parse(text, opt);
  const double d = M_PI / 180, g = 9.80665;
  EXPECT_DOUBLE_EQ(log.imu[3].t, 3.0);
  EXPECT_TRUE(log.imu[3].gyro.isApprox(Eigen::Vector3d(-10 * d, -20 * d, -30 * d), 1e-15));
  EXPECT_TRUE(log.imu[3].accel.isApprox(Eigen::Vector3d(0.2 * g, -0.1 * g, g), 1e-15));
  EXPECT_EQ(log.mag[3].mag, Eigen::Vector3d(-5, 23, -40));
  opt.time_units = TimeUnits::Microseconds;
  EXPECT_DOUBLE_EQ(parse(text, opt).mag[3].t, 3e-3);
}

TEST(LogCsvConversions, TimeWindow) {
  LogOptions opt;
  opt.window = TimeWindow{0.05, 0.16};
  const Log log = parse(clean_csv(30), opt);
  ASSERT_EQ(log.imu.size(), 12u);
  EXPECT_DOUBLE_EQ(log.imu.front().t, 0.05);
  EXPECT_DOUBLE_EQ(log.imu.back().t, 0.16);
  opt.window->to = 0.1;
  EXPECT_THAT(error_of(clean_csv(30), opt), HasSubstr("only 6 IMU samples between --from and --to"));
}

TEST(LogCsvConversions, MultiRateRowsAndHeldMagnetometer) {
  std::string text = kHeader + "\n"
                     "0.00,0.1,0.2,0.3,,,,20,5,-40\n"  // gyro before any accel: dropped; mag sample
                     "0.01,0.1,0.2,0.3,,,,,,\n"        // dropped
                     "0.02,,,,0.1,0.2,9.8,,,\n"        // accel only: the "last accel"
                     "0.03,0.1,0.2,0.3,,,,20,5,-40\n"  // IMU with line 4's accel; mag held
                     "0.04,0.1,0.2,0.3,0.2,0.1,9.7,,,\n"
                     "0.05,,,,,,,21,5,-40\n";          // mag only
  for (int i = 6; i < 20; ++i) text += join(clean_cells(i)) + "\n";
  const Log log = parse(text);
  EXPECT_EQ(log.data_rows, 20);
  ASSERT_EQ(log.imu.size(), 2u + 14);
  EXPECT_EQ(log.imu[0].line, 5);
  EXPECT_EQ(log.imu[0].accel, Eigen::Vector3d(0.1, 0.2, 9.8));
  EXPECT_EQ(log.imu[1].accel, Eigen::Vector3d(0.2, 0.1, 9.7));
  EXPECT_EQ(log.held_mag_rows, 1);
  ASSERT_EQ(log.mag.size(), 2u + 14);
  EXPECT_EQ(log.mag[0].line, 2);
  EXPECT_EQ(log.mag[1].line, 7);
  EXPECT_TRUE(log.warnings.empty());  // what was read is a note, not something to act on
  ASSERT_EQ(log.notes.size(), 2u);
  EXPECT_THAT(log.notes[0], HasSubstr("1 magnetometer rows repeat"));
  EXPECT_THAT(log.notes[1], HasSubstr("2 gyro rows before the first accelerometer"));
}

// ---- option strings --------------------------------------------------------------------------

TEST(LogCsvOptions, ParsersAcceptAndRejectNamingTheFlag) {
  const AxisMap m = parse_axis_map(" -y, X ,+z", "--mag-axes");
  EXPECT_EQ(m.source, (std::array<int, 3>{1, 0, 2}));
  EXPECT_EQ(m.sign, (std::array<double, 3>{-1, 1, 1}));
  for (const char* bad : {"x,y", "x,x,z", "x,y,z,", "x,y,w", "--x,y,z", "", "x;y;z"})
    EXPECT_THAT(message_of([&] { parse_axis_map(bad, "--mag-axes"); }), HasSubstr("--mag-axes: bad axis map")) << bad;

  const auto cols = parse_column_map("t=\"Time (s)\", gx = \"Gyro, X\" ,gy=g2,mz=\"a \"\"b\"\"\"");
  EXPECT_EQ(cols, (std::map<std::string, std::string>{{"t", "Time (s)"}, {"gx", "Gyro, X"}, {"gy", "g2"}, {"mz", "a \"b\""}}));
  EXPECT_TRUE(parse_column_map("").empty());
  for (const char* bad : {"t", "t=", "foo=bar", "t=a,t=b", "t=\"open", "t=\"a\"b", "=x"})
    EXPECT_THAT(message_of([&] { parse_column_map(bad); }), HasSubstr("--columns: ")) << bad;

  EXPECT_EQ(parse_gyro_units("deg/s"), GyroUnits::DegPerSec);
  EXPECT_EQ(parse_gyro_units("rad/s"), GyroUnits::RadPerSec);
  EXPECT_EQ(parse_accel_units("g"), AccelUnits::G);
  EXPECT_EQ(parse_accel_units("m/s^2"), AccelUnits::MetersPerSec2);
  EXPECT_EQ(parse_time_units("us"), TimeUnits::Microseconds);
  EXPECT_EQ(parse_accel_sign("gravity"), AccelSign::Gravity);
  EXPECT_THAT(message_of([] { parse_gyro_units("rpm"); }), HasSubstr("--gyro-units: unknown unit \"rpm\""));
  EXPECT_THROW(parse_accel_units("G's"), InputError);
  EXPECT_THROW(parse_time_units("min"), InputError);
  EXPECT_THROW(parse_accel_sign("up"), InputError);

  LogOptions opt;  // options built in code are checked too
  opt.gyro_axes.source = {0, 0, 5};
  EXPECT_THAT(error_of(clean_csv(), opt), HasSubstr("--gyro-axes"));
  opt = {};
  opt.window = TimeWindow{2, 1};
  EXPECT_THAT(error_of(clean_csv(), opt), HasSubstr("--from/--to"));
}

// ---- writer ----------------------------------------------------------------------------------

TEST(LogCsvWriter, RoundTripIsExact) {
  std::mt19937 rng(3);
  std::normal_distribution<double> n(0, 1);
  Log log;
  log.has_moving_column = true;
  for (int i = 0; i < 200; ++i) {
    const double t = 0.001 * i + 1e-7 * n(rng);
    log.imu.push_back({t, Eigen::Vector3d(n(rng), n(rng), n(rng)) * 0.3, Eigen::Vector3d(n(rng), n(rng), 9.8 + n(rng)), 0});
    if (i % 3 == 0) log.mag.push_back({i % 2 ? t : t + 1e-4, Eigen::Vector3d(n(rng), n(rng), n(rng)) * 30, 0});
    if (i % 5 == 0) log.truth.push_back({t, Eigen::Quaterniond(Eigen::Vector4d(n(rng), n(rng), n(rng), n(rng)).normalized()), i % 2 == 0, 0});
  }
  const std::string csv = format_log_csv(log);
  EXPECT_EQ(csv.substr(0, csv.find('\n')), kHeader + ",gt_qw,gt_qx,gt_qy,gt_qz,moving");
  const Log back = parse(csv);
  expect_same_samples(log, back, false);
  EXPECT_TRUE(back.has_moving_column);
  EXPECT_EQ(format_log_csv(back), csv);

  const Log plain = parse(clean_csv());
  const std::string plain_csv = format_log_csv(plain);
  EXPECT_EQ(plain_csv.substr(0, plain_csv.find('\n') + 1), kHeader + "\n");
  expect_same_samples(plain, parse(plain_csv));
}

// ---- real logs: the excerpts of tests/data (its README) ------------------------------------

TEST(LogCsvRealFiles, Broad) {
  const std::string path = data_path("broad01_excerpt.csv");
  const Log log = read_log(path, {});
  EXPECT_EQ(log.data_rows, 5000);
  EXPECT_EQ(log.imu.size(), 5000u);
  EXPECT_EQ(log.held_mag_rows, 3);  // every 4th row: few repeats are left
  EXPECT_EQ(log.mag.size(), 5000u - 3);
  EXPECT_EQ(log.truth.size(), 4983u);  // markers lost on some rows
  EXPECT_TRUE(log.has_moving_column);
  EXPECT_DOUBLE_EQ(log.imu[0].accel.z(), 9.89969);
  EXPECT_EQ(log.mag[0].mag, Eigen::Vector3d(0.3727, 15.6709, -39.2316));
  EXPECT_NEAR(log.imu.back().t, 94.997, 0.001);
  EXPECT_NEAR(log.truth[0].q_b2t.norm(), 1, 1e-15);
  const Log back = parse_log(format_log_csv(log), "again.csv", {});
  EXPECT_EQ(back.imu.size(), log.imu.size());
  EXPECT_EQ(back.mag.size(), log.mag.size());
  EXPECT_EQ(back.truth.size(), log.truth.size());
}

TEST(LogCsvRealFiles, XioFusionHeaderAndHeldMagnetometer) {
  const std::string path = data_path("xio/xio_fusion_excerpt.csv");
  const Log log = read_log(path, {});
  EXPECT_EQ(log.imu.size(), 2200u);
  EXPECT_EQ(log.held_mag_rows, 1765);
  EXPECT_EQ(log.mag.size(), 2200u - 1765);
  EXPECT_NEAR(log.imu[0].gyro.x(), 0.01644619 * M_PI / 180, 1e-15);
  EXPECT_NEAR(log.imu[0].accel.z(), 0.9970807 * 9.80665, 1e-12);
  EXPECT_EQ(log.mag[2].line, 8);  // the values of line 3 are held on lines 4..7
  LogOptions rad;
  rad.gyro_units = GyroUnits::RadPerSec;
  EXPECT_THROW(read_log(path, rad), InputError);
}

// The messages' number formatting: numbers of any integer or floating type as doubles, and a text
// longer than the stack buffer formatted whole.
TEST(Text, PrintfToStringFormatsNumbersAsDoublesAndLongTextWhole) {
  EXPECT_EQ(printf_to_string("%.1f–%.1f s", 1, 2.25f), "1.0–2.2 s");
  EXPECT_EQ(format_number(0.123456), "0.123");
  EXPECT_EQ(format_number(1e300, "%.0f").size(), 301u);
  const std::string padded = printf_to_string("%200.3f|", 1.5);
  EXPECT_EQ(padded.size(), 201u);
  EXPECT_EQ(padded.substr(194), " 1.500|");
  EXPECT_EQ(line_of_offset(size_t(1) << 40), INT_MAX);
}

// A carriage return (with blanks) may end a line before its line end, as in "\r\n"; anywhere else
// it is a control byte of the line it is on, as is any other, found in the same pass as the end.
TEST(LogCsvErrors, CarriageReturnOnlyBeforeTheLineEnd) {
  const Log ref = parse(clean_csv());
  expect_same_samples(ref, parse(clean_csv(20, "\r\r\n")));
  expect_same_samples(ref, parse(clean_csv(20, " \r \t\n")));
  std::string text = clean_csv();
  size_t at = 0;
  for (int line = 1; line < 4; ++line) at = text.find('\n', at) + 1;  // the start of line 4
  EXPECT_THAT(error_of(text.substr(0, at + 3) + "\r" + text.substr(at + 3)),
              HasSubstr("log.csv:4: the file is not a text CSV (control byte 0x0D"));
  EXPECT_THAT(error_of(text.substr(0, at + 3) + "\r \x01" + text.substr(at + 3)),
              HasSubstr("log.csv:4: the file is not a text CSV (control byte 0x0D"));
  const size_t end4 = text.find('\n', at);  // blanks and a control byte after them, before the end
  EXPECT_THAT(error_of(text.substr(0, end4) + " \r\x1f" + text.substr(end4)),
              HasSubstr("log.csv:4: the file is not a text CSV (control byte 0x0D"));
  EXPECT_THAT(error_of(text.substr(0, end4) + " \t\x1f" + text.substr(end4)),
              HasSubstr("log.csv:4: the file is not a text CSV (control byte 0x1F"));
  // 16 bytes at a time and the tail byte by byte: a control byte at each place of a long line.
  const std::string line4 = text.substr(at, end4 - at);
  for (size_t k = 0; k < line4.size(); ++k) {
    std::string bad = text;
    bad[at + k] = '\x7f';
    EXPECT_THAT(error_of(bad), HasSubstr("log.csv:4: the file is not a text CSV (control byte 0x7F")) << k;
  }
}
