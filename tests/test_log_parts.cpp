// The two-part parse of long logs (log_csv.cpp, docs/performance.md) must give what the serial
// parse gives: the same samples, lines, counts and warnings, and the same message on bad input.
// A split threshold of 1 byte forces the split at the middle of every text here; the texts are
// cut at every row count, so the split falls on every kind of row and boundary.
#include "io/log_csv.hpp"
#include "sim/simulate.hpp"
#include "util/errors.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

using namespace ironcal::app;

namespace {

constexpr size_t kAlwaysSplit = 1, kNeverSplit = 0;

struct Outcome {
  Log log;
  std::string error;  // empty when the parse succeeded
};

Outcome parse_with(const std::string& text, const LogOptions& opt, size_t threshold) {
  Outcome o;
  try {
    o.log = detail::parse_log_in_parts(text, "log.csv", opt, threshold);
  } catch (const InputError& e) {
    o.error = e.what();
  }
  return o;
}

void expect_identical(const Outcome& serial, const Outcome& split, const std::string& what) {
  SCOPED_TRACE(what);
  ASSERT_EQ(serial.error, split.error);
  if (!serial.error.empty()) return;
  const Log &a = serial.log, &b = split.log;
  EXPECT_EQ(a.data_rows, b.data_rows);
  EXPECT_EQ(a.held_mag_rows, b.held_mag_rows);
  EXPECT_EQ(a.has_moving_column, b.has_moving_column);
  EXPECT_EQ(a.warnings, b.warnings);
  EXPECT_EQ(a.notes, b.notes);
  EXPECT_EQ(a.current.size(), b.current.size());
  EXPECT_EQ(a.position.size(), b.position.size());
  EXPECT_EQ(a.fc_attitude.size(), b.fc_attitude.size());
  ASSERT_EQ(a.imu.size(), b.imu.size());
  ASSERT_EQ(a.mag.size(), b.mag.size());
  ASSERT_EQ(a.truth.size(), b.truth.size());
  for (size_t i = 0; i < a.imu.size(); ++i) {
    EXPECT_EQ(a.imu[i].t, b.imu[i].t) << i;
    EXPECT_EQ(a.imu[i].gyro, b.imu[i].gyro) << i;
    EXPECT_EQ(a.imu[i].accel, b.imu[i].accel) << i;
    EXPECT_EQ(a.imu[i].line, b.imu[i].line) << i;
  }
  for (size_t i = 0; i < a.mag.size(); ++i) {
    EXPECT_EQ(a.mag[i].t, b.mag[i].t) << i;
    EXPECT_EQ(a.mag[i].mag, b.mag[i].mag) << i;
    EXPECT_EQ(a.mag[i].line, b.mag[i].line) << i;
  }
  for (size_t i = 0; i < a.truth.size(); ++i) {
    EXPECT_EQ(a.truth[i].t, b.truth[i].t) << i;
    EXPECT_EQ(a.truth[i].q_b2t.coeffs(), b.truth[i].q_b2t.coeffs()) << i;
    EXPECT_EQ(a.truth[i].moving, b.truth[i].moving) << i;
    EXPECT_EQ(a.truth[i].line, b.truth[i].line) << i;
  }
}

// Parses every prefix of `rows` (after `header`) both ways and compares.
void expect_split_changes_nothing(const std::string& header, const std::vector<std::string>& rows,
                                  const LogOptions& opt = {}, const std::string& eol = "\n") {
  for (size_t n = 1; n <= rows.size(); ++n) {
    std::string text = header + eol;
    for (size_t i = 0; i < n; ++i) text += rows[i] + eol;
    expect_identical(parse_with(text, opt, kNeverSplit), parse_with(text, opt, kAlwaysSplit),
                     std::to_string(n) + " rows");
  }
}

// A 100 Hz row with plausible, distinct values; gyro, accel and mag cells can be left empty.
std::string row(int i, bool gyro = true, bool accel = true, bool mag = true, int mag_step = 1) {
  char g[80] = "", a[80] = "", m[80] = "";
  if (gyro) std::snprintf(g, sizeof g, "%.4f,%.4f,%.4f", 0.3 * std::sin(0.1 * i), 0.02 * std::cos(i), 0.5);
  else std::snprintf(g, sizeof g, ",,");
  if (accel) std::snprintf(a, sizeof a, "%.3f,%.3f,%.3f", 0.1 * std::sin(i), -0.2, 9.8 + 0.01 * std::cos(i));
  else std::snprintf(a, sizeof a, ",,");
  const int k = i / mag_step;  // a logger holding its magnetometer value mag_step rows
  if (mag) std::snprintf(m, sizeof m, "%.2f,%.2f,%.2f", 20 + 10 * std::sin(0.2 * k), 10 * std::cos(0.2 * k), -40.0);
  else std::snprintf(m, sizeof m, ",,");
  char b[300];
  std::snprintf(b, sizeof b, "%.2f,%s,%s,%s", 0.01 * i, g, a, m);
  return b;
}

const std::string kHeader = "t,gx,gy,gz,ax,ay,az,mx,my,mz";

}  // namespace

TEST(LogParts, SameAsSerialOnCleanRows) {
  std::vector<std::string> rows;
  for (int i = 0; i < 40; ++i) rows.push_back(row(i));
  expect_split_changes_nothing(kHeader, rows);
  expect_split_changes_nothing(kHeader, rows, {}, "\r\n");
  expect_split_changes_nothing(kHeader, rows, {}, "\r");  // old Mac line ends
}

TEST(LogParts, SameAsSerialWithSlowAccelHeldMagAndGaps) {
  std::vector<std::string> rows;
  for (int i = 0; i < 60; ++i) {
    // Accel every third row, mag held for 4 rows, a mag-only and an accel-only row, blank lines.
    if (i % 17 == 5) rows.push_back(row(i, false, false, true));
    else if (i % 13 == 7) rows.push_back(row(i, false, true, false));
    else if (i % 11 == 3) rows.push_back(",,,,");
    else rows.push_back(row(i, true, i % 3 == 0, i % 2 == 0, 4));
  }
  expect_split_changes_nothing(kHeader, rows);
}

TEST(LogParts, SameAsSerialWhenTheFirstAccelIsLate) {
  // Gyro rows before the first accelerometer reading are dropped, on either side of the split.
  std::vector<std::string> rows;
  for (int i = 0; i < 30; ++i) rows.push_back(row(i, true, i >= 17, true));
  expect_split_changes_nothing(kHeader, rows);
}

TEST(LogParts, SameAsSerialWithTimeWindowAndGroundTruth) {
  LogOptions window;
  window.window = TimeWindow{0.105, 0.305};
  std::vector<std::string> rows;
  for (int i = 0; i < 40; ++i) {
    const double a = 0.05 * i;
    char q[120];
    std::snprintf(q, sizeof q, ",%.6f,0,0,%.6f,%d", std::cos(a), std::sin(a), i % 5 != 0);
    rows.push_back(row(i, true, true, i % 2 == 1, 2) + q);
  }
  const std::string header = kHeader + ",gt_qw,gt_qx,gt_qy,gt_qz,moving";
  expect_split_changes_nothing(header, rows);
  expect_split_changes_nothing(header, rows, window);
  LogOptions no_truth;
  no_truth.read_ground_truth = false;
  expect_split_changes_nothing(header, rows, no_truth);
}

TEST(LogParts, SameMessageOnBadRowsAnywhere) {
  // Each fault is placed at every row in turn; the serial message (line, column, text) must
  // come out of the split parse too, including a time step back right at the split.
  const std::vector<std::string> faults = {"abc", "nan", "1e308", "BACK", "PARTIAL", "NOTIME"};
  for (const std::string& fault : faults) {
    for (int at = fault == "BACK" ? 1 : 0; at < 24; ++at) {
      std::string text = kHeader + "\n";
      for (int i = 0; i < 24; ++i) {
        std::string r = row(i);
        if (i == at) {
          if (fault == "BACK") r = row(i - 3);
          else if (fault == "PARTIAL") r = r.substr(0, r.rfind(','));
          else if (fault == "NOTIME") r = r.substr(r.find(','));
          else r = r.substr(0, r.find(',') + 1) + fault + r.substr(r.find(',', r.find(',') + 1));
        }
        text += r + "\n";
      }
      const Outcome serial = parse_with(text, {}, kNeverSplit);
      EXPECT_FALSE(serial.error.empty()) << fault << " at " << at;
      expect_identical(serial, parse_with(text, {}, kAlwaysSplit), fault + " at row " + std::to_string(at));
    }
  }
}

TEST(LogParts, SameAsSerialOnASimulatedLog) {
  SimConfig cfg;
  cfg.seed = 5;
  const std::string text = format_log_csv(simulate(cfg, nullptr));
  ASSERT_GT(text.size(), detail::kParseInPartsBytes / 8);
  expect_identical(parse_with(text, {}, kNeverSplit), parse_with(text, {}, kAlwaysSplit), "simulated");
  // parse_log itself splits above kParseInPartsBytes: copies of the log, each later in time.
  const Log base = simulate(cfg, nullptr);
  const double duration = base.imu.back().t + 0.001;
  std::string longer = text;
  const size_t body = text.find('\n') + 1;
  for (int copy = 1; longer.size() < 2 * detail::kParseInPartsBytes; ++copy) {
    Log more = base;
    for (auto& s : more.imu) s.t += copy * duration;
    for (auto& s : more.mag) s.t += copy * duration;
    for (auto& s : more.truth) s.t += copy * duration;
    longer += format_log_csv(more).substr(body);
  }
  expect_identical(parse_with(longer, {}, kNeverSplit), parse_with(longer, {}, detail::kParseInPartsBytes), "long");
}

TEST(LogParts, AccelSaturationNamesItsLineWithOrWithoutGyroOnTheRow) {
  // Accel readings on their own rows (then they are stored apart from the IMU samples) or on
  // the gyro rows (then they are the IMU samples' accel): the same saturated run, the same line.
  for (const bool own_rows : {false, true}) {
    std::string text = kHeader + "\n";
    int line = 1, run_line = 0;
    for (int i = 0; i < 40; ++i) {
      const bool pinned = i >= 20 && i < 27;
      char a[80];
      std::snprintf(a, sizeof a, "%.3f,%.3f,%.3f", 0.1 * std::sin(i), -0.2, pinned ? 39.2 : 9.8 + 0.01 * std::cos(i));
      std::string r = row(i);
      const size_t g_end = r.find(',', r.find(',', r.find(',', r.find(',') + 1) + 1) + 1);  // after gz
      const size_t a_end = r.find(',', r.find(',', r.find(',', g_end + 1) + 1) + 1);       // after az
      if (own_rows) {
        text += r.substr(0, g_end) + ",,,," + r.substr(a_end + 1) + "\n";  // gyro and mag
        ++line;
        char t[32];
        std::snprintf(t, sizeof t, "%.3f,,,,", 0.01 * i + 0.005);
        text += std::string(t) + a + ",,,\n";
        ++line;
      } else {
        text += r.substr(0, g_end) + "," + a + r.substr(a_end) + "\n";
        ++line;
      }
      if (i == 20) run_line = line;
    }
    const Outcome serial = parse_with(text, {}, kNeverSplit);
    EXPECT_NE(serial.error.find("log.csv:" + std::to_string(run_line) + ":az: saturated: 7 consecutive"), std::string::npos)
        << serial.error;
    expect_identical(serial, parse_with(text, {}, kAlwaysSplit), own_rows ? "own rows" : "gyro rows");
  }
}
