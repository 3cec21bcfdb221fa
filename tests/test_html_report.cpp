// The HTML report (src/sim/html_report.hpp): the page embeds its data and its chart library and
// nothing it would fetch, the display is decimated to the cap, the calibration file round-trips,
// and `ironcal report` refuses a bad --cal naming it. tests/report_browser_test.py opens the
// pages in Chromium.
#include "sim/html_report.hpp"

#include "io/calibration_json.hpp"
#include "sim/report.hpp"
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
