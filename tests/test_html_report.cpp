// The HTML report (src/report/html_report.hpp): the page embeds its data and its chart library and
// nothing it would fetch, the display is decimated to the cap, the calibration file round-trips,
// and `ironcal report` refuses a bad --cal naming it. tests/report_browser_test.py opens the
// pages in Chromium.
#include "report/html_report.hpp"

#include "io/calibration_json.hpp"
#include "report/report.hpp"
#include "sim/simulate.hpp"
#include "util/errors.hpp"

#include "cli_harness.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <string>

using namespace ironcal;
using namespace ironcal::app;

namespace {

struct Simulated {
  Log log;
  CalibrationResult cal;
};

const Simulated& simulated() {
  static const Simulated s = [] {
    SimConfig cfg;
    cfg.seed = 7;
    SimTruth truth;
    Simulated out{simulate(cfg, &truth), {}};
    out.cal = calibrate(out.log, CalibrateOptions{});
    return out;
  }();
  return s;
}

// The JSON the page embeds.
nlohmann::json embedded_data(const std::string& html) {
  const std::string open = "<script type=\"application/json\" id=\"report-data\">";
  const size_t from = html.find(open);
  EXPECT_NE(from, std::string::npos);
  const size_t start = from + open.size(), end = html.find("</script>", start);
  return nlohmann::json::parse(html.substr(start, end - start));
}

size_t count(const std::string& s, const std::string& what) {
  size_t n = 0;
  for (size_t at = s.find(what); at != std::string::npos; at = s.find(what, at + 1)) ++n;
  return n;
}

}  // namespace

TEST(HtmlReport, DisplayIndicesAreCappedSpreadAndKeepTheEnds) {
  const std::vector<size_t> idx = display_indices(100000, 4000);
  ASSERT_EQ(idx.size(), 4000u);
  EXPECT_EQ(idx.front(), 0u);
  EXPECT_EQ(idx.back(), 99999u);
  for (size_t i = 1; i < idx.size(); ++i) ASSERT_GT(idx[i], idx[i - 1]);
  EXPECT_EQ(display_indices(10, 4000).size(), 10u);
  EXPECT_EQ(display_indices(10, 1), std::vector<size_t>{0});
  EXPECT_TRUE(display_indices(0, 4000).empty());
}

TEST(HtmlReport, SphereCoverageCountsEqualAreaCells) {
  EXPECT_EQ(sphere_coverage({}).reached, 0);
  EXPECT_EQ(sphere_coverage({Eigen::Vector3d::UnitX(), 2 * Eigen::Vector3d::UnitX()}).reached, 1);
  std::vector<Eigen::Vector3d> everywhere;
  for (int band = 0; band < 10; ++band)
    for (int az = 0; az < 20; ++az) {
      const double z = -1 + (band + 0.5) / 5, a = -M_PI + (az + 0.5) * M_PI / 10, r = std::sqrt(1 - z * z);
      everywhere.emplace_back(r * std::cos(a), r * std::sin(a), z);
    }
  EXPECT_EQ(sphere_coverage(everywhere).reached, 200);
  EXPECT_DOUBLE_EQ(sphere_coverage(everywhere).fraction(), 1.0);
}

TEST(HtmlReport, PageEmbedsDataAndLibraryAndFetchesNothing) {
  const Simulated& s = simulated();
  ReportOptions opt;
  opt.max_points_per_plot = 500;
  const std::string html = html_report(s.log, s.cal, opt);
  EXPECT_EQ(html.find("<script src"), std::string::npos);
  EXPECT_EQ(html.find("<link"), std::string::npos);
  EXPECT_NE(html.find("uPlot"), std::string::npos);
  EXPECT_EQ(count(html, "</script>"), 3u);  // data, uPlot, the page's script: the data cannot close its tag
  const nlohmann::json data = embedded_data(html);
  ASSERT_EQ(data["runs"].size(), 1u);
  const nlohmann::json& run = data["runs"][0];
  EXPECT_EQ(run["samples"].get<size_t>(), s.log.mag.size());
  EXPECT_EQ(run["displayed"].get<int>(), 500);
  for (const nlohmann::json* series : {&run["t"], &run["cal"][0], &run["raw"][2], &run["field"]["cal"], &run["dip"]["cal"],
                                       &run["heading"]["magnetometer"], &run["heading"]["gyro"], &run["coverage"]["azimuth"]})
    EXPECT_EQ(series->size(), 500u);
  EXPECT_EQ(run["heading"]["truth"].size(), 500u);  // the simulation's attitude is the log's ground truth
  // The S cells carry the exact numbers and show format_summary's.
  char cell[160];
  std::snprintf(cell, sizeof cell, "id=\"S-01\" data-value=\"%.17g\">% .6f<", s.cal.S(0, 1), s.cal.S(0, 1));
  EXPECT_NE(html.find(cell), std::string::npos) << cell;
}

TEST(HtmlReport, CalibratedSamplesLieOnTheSphereAndHeadingFollowsTheGyros) {
  const Simulated& s = simulated();
  const nlohmann::json run = report_series(s.log, s.cal, ReportOptions{});
  const double expected = run["field"]["expected"];
  double worst_field = 0, worst_gyro = 0, worst_truth = 0;
  long headings = 0;
  for (size_t i = 0; i < run["t"].size(); ++i) {
    worst_field = std::max(worst_field, std::abs(run["field"]["cal"][i].get<double>() / expected - 1));
    if (!run["heading"]["error_gyro"][i].is_number()) continue;
    ++headings;
    worst_gyro = std::max(worst_gyro, std::abs(run["heading"]["error_gyro"][i].get<double>()));
    worst_truth = std::max(worst_truth, std::abs(run["heading"]["error_truth"][i].get<double>()));
  }
  EXPECT_GT(headings, static_cast<long>(run["t"].size()) * 9 / 10);
  EXPECT_LT(worst_field, 0.02);
  EXPECT_LT(worst_gyro, 2.0);  // degrees: noise and the strapdown's drift
  EXPECT_LT(worst_truth, 2.0);
  EXPECT_GT(run["coverage"]["reached"].get<int>(), 20);
  EXPECT_EQ(run["coverage"]["missing"], "");
}

TEST(HtmlReport, CalibrationFileRoundTrips) {
  const Simulated& s = simulated();
  const CalibrationResult r = result_from_calibration_json(calibration_to_json(s.cal, prediction_json(s.cal)), "cal.json");
  EXPECT_EQ(r.S, s.cal.S);
  EXPECT_EQ(r.method, s.cal.method);
  ASSERT_TRUE(r.S_sigma && r.heading0_sigma && r.gyro_bias);
  EXPECT_NEAR(r.heading0, s.cal.heading0, 1e-12);
  EXPECT_EQ(*r.gyro_bias, *s.cal.gyro_bias);
  ASSERT_TRUE(r.prediction.available);
  for (int t = 0; t < 3; ++t) EXPECT_DOUBLE_EQ(r.prediction.rms_deg[t], s.cal.prediction.rms_deg[t]);
  EXPECT_THROW(result_from_calibration_json("{\"format\": \"ironcal.calibration.v1\"}", "bad.json"), InputError);
}

TEST(HtmlReport, CompareShowsEveryMethod) {
  const Simulated& s = simulated();
  std::vector<ComparedMethod> methods = {{"refined", s.cal, "", evaluate_log_quality(s.cal.S, s.log)},
                                         {"kf12", std::nullopt, "needs a guess", LogQuality{}}};
  const std::string html = html_compare(s.log, methods, "refined: the only one");
  EXPECT_NE(html.find("favoured: refined: the only one"), std::string::npos);
  EXPECT_NE(html.find("id=\"method-refined\""), std::string::npos);
  EXPECT_NE(html.find("cannot calibrate: needs a guess"), std::string::npos);
  EXPECT_NE(html.find("id=\"refined-S-00\""), std::string::npos);
  EXPECT_EQ(embedded_data(html)["runs"].size(), 1u);
}

class ReportCli : public ironcal::test::CliTest {};

TEST_F(ReportCli, WritesAPageAndRefusesABadCalibrationFile) {
  ASSERT_EQ(run("simulate --seed 2 -o " + p("sim.csv")).status, 0);
  const auto ok = run("report " + p("sim.csv") + " --max-points 300 -o " + p("r.html"));
  ASSERT_EQ(ok.status, 0) << ok.err;
  EXPECT_EQ(embedded_data(ironcal::test::slurp(p("r.html")))["runs"][0]["displayed"].get<int>(), 300);
  std::ofstream(p("bad.json")) << "{\"format\": \"ironcal.calibration.v1\", \"S\": [1, 2]}";
  const auto bad = run("report " + p("sim.csv") + " --cal " + p("bad.json") + " -o " + p("bad.html"));
  EXPECT_EQ(bad.status, 2);
  EXPECT_NE(bad.err.find(p("bad.json")), std::string::npos) << bad.err;
  EXPECT_FALSE(std::filesystem::exists(p("bad.html")));
  const auto missing = run("report " + p("sim.csv") + " --cal " + p("none.json") + " -o " + p("none.html"));
  EXPECT_EQ(missing.status, 2);
  EXPECT_NE(missing.err.find(p("none.json")), std::string::npos) << missing.err;
}

TEST_F(ReportCli, CompareWritesTheSideBySidePage) {
  ASSERT_EQ(run("simulate --seed 4 -o " + p("sim.csv")).status, 0);
  const auto r = run("compare " + p("sim.csv") + " --html " + p("c.html"));
  ASSERT_EQ(r.status, 0) << r.err;
  const std::string html = ironcal::test::slurp(p("c.html"));
  for (const char* m : {"refined", "ekf14", "kf12", "ellipsoid", "sphere"})
    EXPECT_NE(html.find(std::string("id=\"method-") + m + "\""), std::string::npos) << m;
  EXPECT_NE(html.find("<p id=\"favoured\">favoured: "), std::string::npos);
}

TEST(HtmlReport, ShadingCarriesRejectedSpansChangesAndTheSegmentUsed) {
  CalibrationResult r = simulated().cal;
  r.rejected_ranges = {{12.5, 14, 30}};
  r.distortion.changes = {30.25};
  r.segment_used = TimeRange{31, 70, 3900};
  ReportOptions opt;
  opt.max_points_per_plot = 50;
  const nlohmann::json s = report_series(simulated().log, r, opt)["shading"];
  EXPECT_EQ(s["rejected"], nlohmann::json::parse("[[12.5, 14]]"));
  EXPECT_EQ(s["changes"], nlohmann::json::parse("[30.25]"));
  EXPECT_EQ(s["segment_used"], nlohmann::json::parse("[31, 70]"));
}

TEST(HtmlReport, ReportLogGivesCalibratesResultOnTheRealExcerpt) {
  const std::string path = std::string(IRONCAL_SOURCE_DIR) + "/tests/data/broad01_excerpt.csv";
  const LogReport r = report_log(path, LogOptions{}, CalibrateOptions{});
  EXPECT_EQ(r.calibration.S, calibrate_log(path, LogOptions{}, CalibrateOptions{}).S);
  const nlohmann::json run = embedded_data(r.html)["runs"][0];
  EXPECT_TRUE(run["heading"]["truth"].is_array());  // the excerpt's optical ground truth
  EXPECT_EQ(run["displayed"].get<int>(), ReportOptions{}.max_points_per_plot);
  try {
    report_log_with_calibration(path, LogOptions{}, "/nonexistent/cal.json");
    ADD_FAILURE() << "no InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/cal.json"), std::string::npos) << e.what();
  }
}

TEST(HtmlReport, AttitudeCoverageCountsLevelAndTiltedSectors) {
  std::vector<Observation> obs;
  const auto at = [](double yaw_deg, double tilt_deg) {
    Observation o;
    o.q_b2t = Eigen::AngleAxisd(deg2rad(yaw_deg), Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(deg2rad(tilt_deg), Eigen::Vector3d::UnitX());
    return o;
  };
  for (int yaw = 0; yaw < 360; ++yaw) obs.push_back(at(yaw, 0));  // a full turn, level
  EXPECT_EQ(attitude_coverage(obs, Eigen::Vector3d::UnitY()).level, 12);
  EXPECT_EQ(attitude_coverage(obs, Eigen::Vector3d::UnitY()).tilted, 0);
  for (int yaw = 15; yaw < 165; ++yaw) obs.push_back(at(yaw, 30));  // 150° of a turn, tilted
  const AttitudeCoverage c = attitude_coverage(obs, Eigen::Vector3d::UnitY());
  EXPECT_EQ(c.level, 12);
  EXPECT_EQ(c.tilted, 6);  // headings 196–345°: sectors 6 to 11
  EXPECT_EQ(attitude_coverage({}, Eigen::Vector3d::UnitY()).level, 0);
}

TEST(HtmlReport, RefusedPageWithoutAnAttitudeSaysWhyAndDrawsTheRest) {
  Log log = simulated().log;
  log.imu.resize(20);  // far too short a stream to integrate
  log.mag.resize(5);
  const std::string html = html_refused_report(log, "a reason <to show>");
  const nlohmann::json data = embedded_data(html);
  EXPECT_EQ(data["kind"], "refused");
  EXPECT_TRUE(data["runs"][0]["attitude"].is_null());
  EXPECT_FALSE(data["runs"][0]["attitude_note"].get<std::string>().empty());
  EXPECT_NE(html.find("a reason &lt;to show&gt;"), std::string::npos);
  EXPECT_EQ(html.find("data-figure=\"attitude\""), std::string::npos);
  EXPECT_NE(html.find("data-figure=\"gyro\""), std::string::npos);
  EXPECT_NE(html.find("data-figure=\"raw-sphere\""), std::string::npos);
}

TEST_F(ReportCli, RefusedLogGetsThePageOfItsMotionAndExitsThree) {
  ASSERT_EQ(run("simulate --seed 2 --tilt 0 -o " + p("level.csv")).status, 0);  // two level turns: no tilt
  const auto cal = run("calibrate " + p("level.csv") + " -o " + p("cal.json"));
  ASSERT_EQ(cal.status, 3) << cal.err;
  const auto r = run("report " + p("level.csv") + " --max-points 500 -o " + p("r.html"));
  EXPECT_EQ(r.status, 3);
  EXPECT_EQ(r.err, cal.err);  // calibrate's reason, as calibrate says it
  const std::string prefix = "ironcal: cannot calibrate: ";
  ASSERT_EQ(cal.err.rfind(prefix, 0), 0u) << cal.err;
  const std::string reason = cal.err.substr(prefix.size(), cal.err.size() - prefix.size() - 1);
  ASSERT_TRUE(std::filesystem::exists(p("r.html")));
  const std::string html = ironcal::test::slurp(p("r.html"));
  EXPECT_NE(html.find("<dd id=\"refusal\">" + reason + "</dd>"), std::string::npos) << reason;
  const nlohmann::json data = embedded_data(html);
  EXPECT_EQ(data["kind"], "refused");
  const nlohmann::json& run0 = data["runs"][0];
  EXPECT_EQ(run0["displayed"].get<int>(), 500);
  ASSERT_TRUE(run0["attitude"].is_object());
  EXPECT_LT(run0["motion"]["max_tilt_deg"].get<double>(), 10);
  EXPECT_GT(run0["motion"]["heading_swept_deg"].get<double>(), 360);
  EXPECT_EQ(run0["motion"]["level_sectors"].get<int>(), 12);
  EXPECT_EQ(run0["motion"]["tilted_sectors"].get<int>(), 0);
  EXPECT_NE(run0["motion"]["missing"].get<std::string>().find("tilt"), std::string::npos);
  // A magnetometer logged at 1 Hz over 40 s: refused with the advice to log it faster, the page all the same.
  ASSERT_EQ(run("simulate --seed 2 --format ulg --mag-rate 1 --turn 12 -o " + p("slow.ulg")).status, 0);
  const auto slow = run("report " + p("slow.ulg") + " -o " + p("slow.html"));
  EXPECT_EQ(slow.status, 3);
  EXPECT_NE(slow.err.find("SDLOG_PROFILE"), std::string::npos) << slow.err;
  ASSERT_TRUE(std::filesystem::exists(p("slow.html")));
  EXPECT_NE(ironcal::test::slurp(p("slow.html")).find("SDLOG_PROFILE"), std::string::npos);
  // A log that cannot be read at all: exit 2 and no page.
  std::ofstream(p("bad.csv")) << "not,a,log\n1,2,3\n";
  const auto bad = run("report " + p("bad.csv") + " -o " + p("bad.html"));
  EXPECT_EQ(bad.status, 2) << bad.err;
  EXPECT_FALSE(std::filesystem::exists(p("bad.html")));
}
