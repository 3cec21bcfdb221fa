// Quality of a calibration from the log alone (src/sim/quality.hpp) and `compare` without
// ground truth: in memory on simulations and through the CLI (the real HMC5883L log: tests/shared).
#include "io/log_csv.hpp"
#include "pipeline/heading_prediction.hpp"
#include "sim/evaluate.hpp"
#include "sim/quality.hpp"
#include "sim/simulate.hpp"

#include "ironcal/distortion.hpp"

#include "cli_harness.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <sys/wait.h>
#include <unistd.h>

namespace fs = std::filesystem;
using namespace ironcal;
using namespace ironcal::app;

namespace {

using ironcal::test::slurp;

const char* const kMethods[] = {"none", "refined", "ekf14", "kf12", "ellipsoid", "sphere"};


// The CSV at `from` without the gt_q* columns (simulate writes them last).
void drop_ground_truth(const fs::path& from, const fs::path& to) {
  std::ifstream in(from);
  std::ofstream out(to);
  std::string line;
  while (std::getline(in, line)) {
    size_t pos = 0;
    for (int commas = 0; commas < 10 && pos != std::string::npos; ++commas) pos = line.find(',', pos + 1);
    out << line.substr(0, pos) << "\n";
  }
}

class CompareCli : public ironcal::test::CliTest {
 protected:
  int run(const std::string& args, std::string* out) {
    const ironcal::test::CmdResult r = CliTest::run(args);
    *out = r.out;
    return r.status;
  }
};

}  // namespace

TEST(LogQuality, TrueCalibrationScoresFarBetterThanIdentity) {
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    SimConfig cfg;
    cfg.seed = seed;
    SimTruth truth;
    const Log log = simulate(cfg, &truth);
    const LogQuality good = evaluate_log_quality(truth.S, log), raw = evaluate_log_quality(identity_calibration<double>(), log);
    EXPECT_GT(good.heading_windows, 50) << seed;
    EXPECT_LT(good.field_spread, 0.01) << seed;  // |m| constant to noise
    EXPECT_GT(raw.field_spread, 10 * good.field_spread) << seed;
    EXPECT_LT(rad2deg(good.heading_rms), 1.5) << seed;  // the gyro bias (±0.01 rad/s over 2 s) dominates
    EXPECT_GT(raw.heading_rms, 5 * good.heading_rms) << seed;
    EXPECT_LT(rad2deg(good.dip_std), 0.5) << seed;
    EXPECT_NEAR(rad2deg(good.dip_mean), cfg.inclination_deg, 0.5) << seed;
  }
}

// The report of a thinned log (report_stride) scores 1 in k samples: the measures of a fast
// magnetometer's neighbours are nearly the same, so 1 in 5 must give about every sample's.
TEST(LogQuality, EveryKthSampleAgreesWithEverySample) {
  SimConfig cfg;
  cfg.seed = 4;
  cfg.rate_hz = 500;
  SimTruth truth;
  const Log log = simulate(cfg, &truth);
  QualityParams thinned;
  thinned.mag_stride = 5;
  const LogQuality all = evaluate_log_quality(truth.S, log), some = evaluate_log_quality(truth.S, log, thinned);
  EXPECT_NEAR(static_cast<double>(some.samples), all.samples / 5.0, 1);
  EXPECT_GT(some.heading_windows, 0.8 * all.heading_windows);
  EXPECT_NEAR(some.heading_rms, all.heading_rms, 0.15 * all.heading_rms);
  EXPECT_NEAR(some.dip_mean, all.dip_mean, 0.1 * all.dip_std);
  EXPECT_NEAR(some.field_spread, all.field_spread, 0.1 * all.field_spread);
  const GroundTruthEvaluation g_all = evaluate_against_ground_truth(truth.S, log), g_some = evaluate_against_ground_truth(truth.S, log, 5);
  EXPECT_NEAR(static_cast<double>(g_some.samples), g_all.samples / 5.0, 1);
  EXPECT_NEAR(g_some.rms_deg, g_all.rms_deg, 0.1 * g_all.rms_deg);
}

TEST(LogQuality, HeadingAgreesWithPerfectGyros) {
  SimConfig cfg;
  cfg.gyro_bias_max = cfg.gyro_noise = cfg.mag_noise = cfg.accel_noise = 0;
  SimTruth truth;
  const Log log = simulate(cfg, &truth);
  const LogQuality q = evaluate_log_quality(truth.S, log);
  EXPECT_LT(rad2deg(q.heading_rms), 0.05);  // only the integration's discretisation is left
  EXPECT_LT(rad2deg(q.dip_std), 0.01);
  EXPECT_LT(q.field_spread, 1e-6);
}

TEST(LogQuality, FavouredMethodFollowsTheRule) {
  LogQuality a, b;
  a.heading_rms = deg2rad(2.0), a.field_spread = 0.02, a.heading_windows = 10;
  b.heading_rms = deg2rad(3.0), b.field_spread = 0.01, b.heading_windows = 10;
  const Verdict by_heading = favoured_method({{"a", a}, {"b", b}});
  EXPECT_EQ(by_heading.index, 0);
  EXPECT_NE(by_heading.reason.find("2.00°"), std::string::npos) << by_heading.reason;
  a.heading_rms = deg2rad(40.0), b.heading_rms = deg2rad(30.0);  // no method follows the gyros
  const Verdict by_field = favoured_method({{"a", a}, {"b", b}});
  EXPECT_EQ(by_field.index, 1);
  EXPECT_NE(by_field.reason.find("--gyro-axes"), std::string::npos) << by_field.reason;
  EXPECT_EQ(favoured_method({}).index, -1);
}

TEST_F(CompareCli, WithoutGroundTruthEveryMethodHasQualityColumns) {
  std::string out;
  ASSERT_EQ(run("simulate --seed 2 -o " + p("sim.csv"), &out), 0);
  drop_ground_truth(p("sim.csv"), p("log.csv"));
  ASSERT_EQ(slurp(p("log.csv")).rfind("t,gx,gy,gz,ax,ay,az,mx,my,mz\n", 0), 0u);
  ASSERT_EQ(run("compare " + p("log.csv"), &out), 0) << out;
  for (const char* m : kMethods) {
    const size_t row = out.find(std::string("\n") + m + " ");
    ASSERT_NE(row, std::string::npos) << m << "\n" << out;
    EXPECT_EQ(out.find("cannot calibrate", row), std::string::npos) << out;
  }
  EXPECT_NE(out.find("|m|sprd%"), std::string::npos) << out;
  EXPECT_NE(out.find("favoured: refined"), std::string::npos) << out;
  ASSERT_EQ(run("compare " + p("log.csv") + " --json", &out), 0);
  const nlohmann::json j = nlohmann::json::parse(out);
  for (const char* m : kMethods) {
    ASSERT_TRUE(j[m].contains("quality")) << m;
    EXPECT_GT(j[m]["quality"]["heading_windows"].get<long>(), 50) << m;
  }
  EXPECT_LT(j["refined"]["quality"]["heading_gyro_rms_deg"].get<double>(), 1.5);
  EXPECT_GT(j["none"]["quality"]["heading_gyro_rms_deg"].get<double>(), 5.0);
  EXPECT_TRUE(j["none"]["quality"]["predicted_heading_error_deg"].is_null());
  EXPECT_LT(j["refined"]["quality"]["predicted_heading_error_deg"]["60"].get<double>(), 0.5);
  EXPECT_EQ(j["favoured"]["method"], "refined");
}

TEST_F(CompareCli, WithGroundTruthKeepsTheTrueErrorAndAddsQuality) {
  std::string out;
  ASSERT_EQ(run("simulate --seed 2 -o " + p("sim.csv") + " --truth " + p("truth.json"), &out), 0);
  ASSERT_EQ(run("compare " + p("sim.csv") + " --json", &out), 0) << out;
  nlohmann::json j = nlohmann::json::parse(out);
  EXPECT_LT(j["refined"]["rms_deg"].get<double>(), 1.0);
  EXPECT_TRUE(j["refined"].contains("quality"));
  ASSERT_EQ(run("compare " + p("sim.csv") + " --truth " + p("truth.json") + " --json", &out), 0) << out;
  j = nlohmann::json::parse(out);
  EXPECT_LT(j["refined"]["60"]["max_deg"].get<double>(), 0.5);
  EXPECT_LT(j["refined"]["quality"]["field_spread_pct"].get<double>(), 1.0);
}

// Above the thinning threshold (250 000 magnetometer samples) the table scores the samples the
// HTML page draws and measures (every k-th, report_stride), so its true error and quality are the
// page's numbers to the last bit (the methods without a time offset, which the page's ground
// truth does not take).
TEST_F(CompareCli, LongLogTableScoresThePagesSamples) {
  std::string out;
  ASSERT_EQ(run("simulate --seed 2 --rate 1000 --turn 130 -o " + p("long.csv"), &out), 0) << out;
  ASSERT_EQ(run("compare " + p("long.csv") + " --json --html " + p("long.html"), &out), 0) << out;
  const nlohmann::json j = nlohmann::json::parse(out);
  const std::string html = slurp(p("long.html"));
  const auto page_value = [&](const std::string& id) {
    const std::string key = "id=\"" + id + "\" data-value=\"";
    const size_t at = html.find(key);
    EXPECT_NE(at, std::string::npos) << id;
    return at == std::string::npos ? NAN : std::stod(html.substr(at + key.size()));
  };
  for (const char* m : {"ekf14", "kf12", "ellipsoid", "sphere"}) {
    ASSERT_TRUE(j[m].contains("rms_deg")) << m;
    EXPECT_LT(j[m]["samples"].get<long>(), 200000) << m;  // 276 001 samples, every second one
    EXPECT_EQ(j[m]["rms_deg"].get<double>(), page_value(std::string(m) + "-truth-rms")) << m;
  }
  for (const char* m : {"refined", "ekf14", "sphere"})
    EXPECT_EQ(j[m]["quality"]["field_spread_pct"].get<double>(), page_value(std::string(m) + "-field-spread")) << m;
}

namespace {

// Equal to the last bit (NaN equal to NaN): the screen only skips windows, never changes one.
void expect_same_quality(const LogQuality& a, const LogQuality& b, const std::string& what) {
  auto same = [](double x, double y) { return (std::isnan(x) && std::isnan(y)) || x == y; };
  EXPECT_EQ(a.samples, b.samples) << what;
  EXPECT_EQ(a.dip_samples, b.dip_samples) << what;
  EXPECT_EQ(a.heading_windows, b.heading_windows) << what;
  EXPECT_TRUE(same(a.field_mean, b.field_mean)) << what;
  EXPECT_TRUE(same(a.field_spread, b.field_spread)) << what;
  EXPECT_TRUE(same(a.dip_mean, b.dip_mean)) << what;
  EXPECT_TRUE(same(a.dip_std, b.dip_std)) << what;
  EXPECT_TRUE(same(a.heading_rms, b.heading_rms)) << what << ": " << a.heading_rms << " vs " << b.heading_rms;
}

// A distortion that is neither the identity nor anyone's calibration, in the log's units.
Eigen::Matrix<double, 3, 4> some_distortion(const Log& log) {
  double scale = 0;
  for (const MagSample& m : log.mag) scale = std::max(scale, m.mag.norm());
  Eigen::Matrix<double, 3, 4> S = identity_calibration<double>();
  S.col(0) << 0.05 * scale, -0.03 * scale, 0.02 * scale;
  S.block<3, 3>(0, 1) += Eigen::Matrix3d((Eigen::Matrix3d() << 0.04, 0.01, -0.02, 0.01, -0.03, 0.015, -0.02, 0.015, 0.02).finished());
  return S;
}

// The screened scan against the straightforward one on `log` for several thresholds.
void expect_screen_changes_nothing(const Log& log, const std::string& name, long min_windows) {
  long windows = 0;
  for (const Eigen::Matrix<double, 3, 4>& S : {identity_calibration<double>(), some_distortion(log)})
    for (double min_turn : {0.1745, 0.02, 0.6})
      for (double window_s : {2.0, 0.7}) {
        QualityParams p;
        p.min_turn = min_turn, p.window_s = window_s;
        const LogQuality fast = evaluate_log_quality(S, log, p), ref = evaluate_log_quality(S, log, p, WindowScan::EveryWindow);
        expect_same_quality(fast, ref, name + " min_turn " + std::to_string(min_turn) + " window " + std::to_string(window_s));
        windows += ref.heading_windows;
      }
  EXPECT_GE(windows, min_windows) << name;  // windows exist: the comparison means something
}

}  // namespace

TEST(LogQuality, ScreenedWindowsEqualEveryWindowOnShippedLogs) {
  const std::string data = std::string(IRONCAL_SOURCE_DIR) + "/tests/data/";
  expect_screen_changes_nothing(read_log(data + "broad01_excerpt.csv", LogOptions{}), "broad01", 40);
  expect_screen_changes_nothing(read_log(data + "broad32_excerpt.csv", LogOptions{}), "broad32", 20);
  expect_screen_changes_nothing(read_log(data + "saturated_gyro.csv", LogOptions{}), "saturated_gyro", 0);
}

TEST(LogQuality, ScreenedWindowsEqualEveryWindowOnSimulationsWithGaps) {
  for (std::uint64_t seed : {1u, 4u}) {
    SimConfig cfg;
    cfg.seed = seed;
    cfg.rate_hz = seed == 1 ? 100 : 200;
    SimTruth truth;
    Log log = simulate(cfg, &truth);
    expect_screen_changes_nothing(log, "sim " + std::to_string(seed), 500);
    // IMU gaps of 0.15 s (kept) and 0.3 s (refused) inside turns and at rest.
    for (double at : {5.0, 20.0, 33.3, 50.0}) {
      const double len = at < 30 ? 0.3 : 0.15;
      log.imu.erase(std::remove_if(log.imu.begin(), log.imu.end(), [&](const ImuSample& s) { return s.t > at && s.t < at + len; }),
                    log.imu.end());
    }
    expect_screen_changes_nothing(log, "sim with gaps " + std::to_string(seed), 500);
  }
}

// The predicted heading error: linear in S's error where that is small (the draws agree with it),
// and where the linear 1σ exceeds 10° the draws' RMS, never below the linear one.
TEST(HeadingPrediction, DrawsAgreeWhenSmallAndTakeOverWhenLarge) {
  Eigen::Matrix3d k;
  k << 1.1, 0.05, -0.02, 0.03, 0.9, 0.04, -0.01, 0.02, 1.05;
  const Eigen::Matrix<double, 3, 4> S = s_from_soft_hard<double>(k, Eigen::Vector3d(0.2, -0.1, 0.3));
  Eigen::Matrix<double, 12, 12> A = Eigen::Matrix<double, 12, 12>::Identity();
  for (int i = 0; i < 11; ++i) A(i + 1, i) = 0.3;  // correlated errors
  const Eigen::Matrix<double, 12, 12> small = 1e-6 * A * A.transpose();
  const double m0 = 1, incl = 1.0;
  const HeadingPrediction lin = predict_heading_error(S, small, m0, incl), drawn = drawn_heading_error(S, small, m0, incl);
  for (int t = 0; t < 3; ++t) {
    EXPECT_GT(lin.rms_deg[t], 0.02) << t;
    EXPECT_LT(lin.rms_deg[t], 1) << t;
    EXPECT_NEAR(drawn.rms_deg[t] / lin.rms_deg[t], 1, 0.06) << t;  // 2000 draws: ~1.6 % of sampling error
  }
  // 300× the σ: linearly 300× the error, beyond 10°, where the heading is far from linear in S.
  const Eigen::Matrix<double, 12, 12> large = 9e4 * small;
  const HeadingPrediction p = predict_heading_error(S, large, m0, incl), d = drawn_heading_error(S, large, m0, incl);
  bool drawn_larger = false;
  for (int t = 0; t < 3; ++t) {
    const double linear = 300 * lin.rms_deg[t];
    EXPECT_GT(linear, 10) << t;
    EXPECT_DOUBLE_EQ(p.rms_deg[t], std::max(linear, d.rms_deg[t])) << t;
    EXPECT_LE(d.rms_deg[t], 180) << t;
    drawn_larger = drawn_larger || d.rms_deg[t] > linear;
  }
  EXPECT_TRUE(drawn_larger);
}
