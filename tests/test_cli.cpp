// End-to-end tests of the CLI: simulate → calibrate → evaluate → apply, exit statuses, messages,
// and that a failed command leaves no output file.
#include "cli_harness.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>
#include <sstream>
#include <string>
#include <vector>
#include <algorithm>
#include <sys/wait.h>

namespace fs = std::filesystem;

namespace {

using ironcal::test::CmdResult;
using ironcal::test::slurp;



class Cli : public ironcal::test::CliTest {};

}  // namespace

TEST_F(Cli, SimulateCalibrateEvaluateApply) {
  ASSERT_EQ(run("simulate --seed 3 --heading0 200 -o " + p("log.csv") + " --truth " + p("truth.json")).status, 0);
  const CmdResult cal = run("calibrate " + p("log.csv") + " -o " + p("cal.json"));
  ASSERT_EQ(cal.status, 0) << cal.err;
  EXPECT_NE(cal.out.find("method: refined"), std::string::npos);
  EXPECT_NE(cal.out.find("initial heading"), std::string::npos);
  const nlohmann::json j = nlohmann::json::parse(slurp(dir / "cal.json"));
  EXPECT_EQ(j["format"], "ironcal.calibration.v1");
  EXPECT_EQ(j["S"].size(), 3u);
  EXPECT_EQ(j["S"][0].size(), 4u);
  EXPECT_NEAR(j["initial_heading_deg"].get<double>(), -160.0, 0.3);
  EXPECT_NEAR(j["inclination_deg"].get<double>(), 56.8, 0.3);
  const CmdResult ev = run("evaluate " + p("cal.json") + " --truth " + p("truth.json") + " --json");
  ASSERT_EQ(ev.status, 0) << ev.err;
  const nlohmann::json e = nlohmann::json::parse(ev.out);
  EXPECT_LT(e["worst_max_deg"].get<double>(), 0.3);
  EXPECT_GT(e["before"]["60"]["max_deg"].get<double>(), 2.0);
  const CmdResult ap = run("apply " + p("cal.json") + " " + p("log.csv") + " -o " + p("out.csv"));
  ASSERT_EQ(ap.status, 0) << ap.err;
  const std::string applied = slurp(dir / "out.csv");
  EXPECT_EQ(applied.rfind("t,mx,my,mz,mx_cal,my_cal,mz_cal,heading_deg\n", 0), 0u);
  // The first sample is at rest with heading 200°: the calibrated heading must say so.
  const size_t nl = applied.find('\n');
  const std::string row = applied.substr(nl + 1, applied.find('\n', nl + 1) - nl - 1);
  const double heading = std::stod(row.substr(row.rfind(',') + 1));
  EXPECT_NEAR(heading, 200.0, 0.5);
  const CmdResult gt = run("evaluate " + p("cal.json") + " " + p("log.csv"));
  ASSERT_EQ(gt.status, 0) << gt.err;
  EXPECT_NE(gt.out.find("RMS"), std::string::npos);
}

TEST_F(Cli, EveryMethodWritesTheSameContract) {
  ASSERT_EQ(run("simulate --seed 4 -o " + p("log.csv") + " --truth " + p("truth.json")).status, 0);
  for (const char* m : {"refined", "ekf14", "kf12", "sphere", "ellipsoid"}) {
    const CmdResult r = run("calibrate " + p("log.csv") + " --method " + m + " --heading0 0 --inclination 56.8 --accept-poor -o " + p("cal.json"));
    ASSERT_EQ(r.status, 0) << m << ": " << r.err;
    const nlohmann::json j = nlohmann::json::parse(slurp(dir / "cal.json"));
    EXPECT_EQ(j["method"], m);
    EXPECT_EQ(j["predicted_heading_error_deg"].size(), 3u) << m;
    EXPECT_TRUE(j["diagnostics"]["quality"] == "ok" || j["diagnostics"]["quality"] == "poor") << m;
    EXPECT_EQ(j["soft_iron"].size(), 3u);
    EXPECT_EQ(j["hard_iron"].size(), 3u);
  }
}

TEST_F(Cli, BadUsageIsStatus2) {
  EXPECT_EQ(run("calibrate").status, 2);
  EXPECT_EQ(run("nonsense").status, 2);
  const CmdResult r = run("calibrate " + p("missing.csv") + " -o " + p("cal.json"));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("missing.csv"), std::string::npos);
  EXPECT_FALSE(fs::exists(dir / "cal.json"));
  ASSERT_EQ(run("simulate --seed 1 -o " + p("log.csv")).status, 0);
  const CmdResult m = run("calibrate " + p("log.csv") + " --method magic -o " + p("cal.json"));
  EXPECT_EQ(m.status, 2);
  EXPECT_NE(m.err.find("--method"), std::string::npos);
  EXPECT_EQ(run("--help").status, 0);
  EXPECT_EQ(run("calibrate --help").status, 0);
}

// --from/--to mean the same in every command: an empty window is bad usage, and compare
// calibrates a window as calibrate does (the whole log carries the attitude).
TEST_F(Cli, TimeWindowHasOneMeaning) {
  ASSERT_EQ(run("simulate --seed 5 -o " + p("log.csv")).status, 0);
  for (const char* cmd : {"calibrate", "compare", "convert"}) {
    const std::string out = std::string(cmd) == "compare" ? "" : " -o " + p("out");
    const CmdResult r = run(std::string(cmd) + " " + p("log.csv") + " --from 50 --to 10" + out);
    EXPECT_EQ(r.status, 2) << cmd << ": " << r.err;
    EXPECT_NE(r.err.find("--from/--to: the time window is empty"), std::string::npos) << cmd << ": " << r.err;
  }
  // After the static start (0–10 s): compare still aligns on it and calibrates every method.
  const CmdResult c = run("compare " + p("log.csv") + " --from 12 --json");
  ASSERT_EQ(c.status, 0) << c.err;
  const auto j = nlohmann::json::parse(c.out);
  for (const char* m : {"refined", "ekf14", "kf12", "ellipsoid", "sphere"}) EXPECT_FALSE(j[m].contains("error")) << m;
  ASSERT_EQ(run("calibrate " + p("log.csv") + " --from 12 -o " + p("part.json")).status, 0);
  ASSERT_EQ(run("calibrate " + p("log.csv") + " -o " + p("whole.json")).status, 0);
  const long part = nlohmann::json::parse(slurp(dir / "part.json"))["samples_used"].get<long>();
  const long whole = nlohmann::json::parse(slurp(dir / "whole.json"))["samples_used"].get<long>();
  EXPECT_GT(part, 1000);
  EXPECT_LT(part, whole - 500);  // the 10 s rest at 100 Hz, and more, left out
}

TEST_F(Cli, UnreadableLogIsStatus2WithLineAndColumn) {
  {
    std::ofstream f(dir / "bad.csv");
    f << "t,gx,gy,gz,ax,ay,az,mx,my,mz\n0,0,0,0,0,0,9.8,0.1,0.2,0.3\n0.01,0,abc,0,0,0,9.8,0.1,0.2,0.3\n";
  }
  const CmdResult r = run("calibrate " + p("bad.csv") + " -o " + p("cal.json"));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("bad.csv:3"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("gy"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1);
  EXPECT_FALSE(fs::exists(dir / "cal.json"));
}

TEST_F(Cli, MalformedCalibrationIsStatus2WithTheField) {
  ASSERT_EQ(run("simulate --seed 1 -o " + p("log.csv")).status, 0);
  {
    std::ofstream f(dir / "cal.json");
    f << "{\"format\": \"ironcal.calibration.v1\", \"method\": 7, \"S\": [[1,0,0,0],[0,1,0,0],[0,0,1,0]]}\n";
  }
  const CmdResult r = run("apply " + p("cal.json") + " " + p("log.csv") + " -o " + p("out.csv"));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("cal.json: field \"method\" is not a string"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1);
  EXPECT_FALSE(fs::exists(dir / "out.csv"));
}

// The log of `simulate --seed 3` with the magnetometer replaced by `reading(k)` of row k.
void write_stuck_log(const fs::path& from, const fs::path& to, const std::function<std::string(int, int)>& reading) {
  std::ifstream in(from);
  std::ofstream out(to);
  std::string line;
  std::getline(in, line);
  out << line << "\n";
  for (int k = 0; std::getline(in, line); ++k) {
    std::vector<std::string> cells;
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, ',');) cells.push_back(c);
    cells.resize(std::max<size_t>(cells.size(), 10));
    for (int axis = 0; axis < 3; ++axis) cells[7 + axis] = reading(k, axis);  // t,gx,gy,gz,ax,ay,az,mx,my,mz
    for (size_t i = 0; i < cells.size(); ++i) out << (i ? "," : "") << cells[i];
    out << "\n";
  }
}

TEST_F(Cli, MagnetometerThatIgnoresTheRotationIsStatus3) {
  ASSERT_EQ(run("simulate --seed 3 -o " + p("log.csv")).status, 0);
  // Stuck at one reading plus a small pattern, then plus Gaussian noise; with and without the
  // search for a changed distortion, which must not read the noise as changes.
  const double stuck[3] = {0.2, 0.05, -0.4};
  write_stuck_log(dir / "log.csv", dir / "pattern.csv", [&](int k, int axis) {
    return std::to_string(stuck[axis] + 1e-3 * (axis == 0 ? k % 7 : axis == 1 ? -(k % 5) : 0));
  });
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0, 3e-3);
  write_stuck_log(dir / "log.csv", dir / "noisy.csv",
                  [&](int, int axis) { return std::to_string(stuck[axis] + noise(rng)); });
  for (const char* log : {"pattern.csv", "noisy.csv"})
    for (const char* flags : {"", " --no-split"}) {
      const CmdResult r = run("calibrate " + p(log) + flags + " -o " + p("cal.json"));
      EXPECT_EQ(r.status, 3) << log << flags;
      EXPECT_NE(r.err.find("magnetometer"), std::string::npos) << r.err;  // the diagnosis names it
      EXPECT_EQ(r.err.find("segment"), std::string::npos) << r.err;       // not a changed distortion
      EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
      EXPECT_FALSE(fs::exists(dir / "cal.json"));
    }
}

TEST_F(Cli, RotationWithoutTiltIsStatus3) {
  ASSERT_EQ(run("simulate --seed 2 --tilt 0 -o " + p("log.csv")).status, 0);
  const CmdResult r = run("calibrate " + p("log.csv") + " -o " + p("cal.json"));
  EXPECT_EQ(r.status, 3);
  EXPECT_NE(r.err.find("tilt about 30"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir / "cal.json"));
}

TEST_F(Cli, RefusesToOverwriteTheInput) {
  ASSERT_EQ(run("simulate --seed 2 -o " + p("log.csv")).status, 0);
  const std::string before = slurp(dir / "log.csv");
  EXPECT_EQ(run("calibrate " + p("log.csv") + " -o " + p("log.csv")).status, 2);
  EXPECT_EQ(slurp(dir / "log.csv"), before);
}

TEST_F(Cli, ReproduceWritesTheJsonShape) {
  const CmdResult r = run("reproduce --seeds 2 --json " + p("rep.json") + " --out " + p("rep"));
  ASSERT_EQ(r.status, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(slurp(dir / "rep.json"));
  EXPECT_EQ(j["seeds"], 2);
  for (const char* key : {"before", "kf12_case1", "kf12_case2", "ekf14_case1", "ekf14_case2", "ekf14_case3", "refined_case3"})
    for (const char* tilt : {"0", "30", "60"}) {
      EXPECT_TRUE(j["table1"][key][tilt]["max_deg"].is_number()) << key << " " << tilt;
      EXPECT_TRUE(j["table1"][key][tilt]["std_deg"].is_number()) << key << " " << tilt;
    }
  EXPECT_TRUE(j["estimates"]["ekf14_case3"]["initial_heading_error_deg"].is_number());
  EXPECT_TRUE(j["estimates"]["ekf14_case3"]["inclination_error_deg"].is_number());
  EXPECT_LT(j["table1"]["refined_case3"]["60"]["std_deg"].get<double>(), 0.4);
  EXPECT_GT(j["table1"]["kf12_case2"]["60"]["std_deg"].get<double>(), j["table1"]["ekf14_case2"]["60"]["std_deg"].get<double>());
  EXPECT_TRUE(fs::exists(dir / "rep" / "history_ekf14_case3.csv"));
  EXPECT_TRUE(fs::exists(dir / "rep" / "axis_up_refined_case3.csv"));
}

TEST_F(Cli, MagnetMidLogIsFoundAndLeftOut) {
  ASSERT_EQ(run("simulate --seed 2 --magnet 15,30,0.12,-0.05,0.25 -o " + p("log.csv") + " --truth " + p("truth.json")).status, 0);
  const nlohmann::json truth = nlohmann::json::parse(slurp(dir / "truth.json"));
  EXPECT_EQ(truth["magnet"]["from_s"], 15.0);
  const CmdResult cal = run("calibrate " + p("log.csv") + " -o " + p("cal.json"));
  ASSERT_EQ(cal.status, 0) << cal.err;
  EXPECT_NE(cal.err.find("the distortion changes at 15.0 s and 30.0 s"), std::string::npos) << cal.err;
  EXPECT_NE(cal.err.find("15.0–30.0 s (b = ["), std::string::npos) << cal.err;
  EXPECT_NE(cal.err.find("too little motion)"), std::string::npos) << cal.err;
  EXPECT_NE(cal.err.find("no other segment has the motion to calibrate"), std::string::npos) << cal.err;
  EXPECT_NE(cal.out.find("segment used: 33.0–76.0 s"), std::string::npos) << cal.out;
  const nlohmann::json d = nlohmann::json::parse(slurp(dir / "cal.json"))["diagnostics"];
  ASSERT_EQ(d["distortion_changes"].size(), 2u);
  EXPECT_NEAR(d["distortion_changes"][1]["t_s"].get<double>(), 30, 1);
  EXPECT_EQ(d["segments"].size(), 3u);
  EXPECT_NEAR(d["segment_used"]["from_s"].get<double>(), 33, 1);
  const CmdResult ev = run("evaluate " + p("cal.json") + " --truth " + p("truth.json") + " --json");
  ASSERT_EQ(ev.status, 0) << ev.err;
  const double ours = nlohmann::json::parse(ev.out)["worst_max_deg"].get<double>();
  EXPECT_LT(ours, 3);  // 33–76 s lacks most of the level turn: see Segments.* for the accuracy

  // --no-split: the old blend, no detection in the diagnostics.
  const CmdResult refused = run("calibrate " + p("log.csv") + " --no-split -o " + p("blend.json"));
  EXPECT_EQ(refused.status, 3) << refused.err;  // a blend of two hard irons: no trustworthy calibration
  EXPECT_NE(refused.err.find("the data do not fit the model"), std::string::npos) << refused.err;
  EXPECT_FALSE(std::filesystem::exists(p("blend.json")));
  ASSERT_EQ(run("calibrate " + p("log.csv") + " --no-split --accept-poor -o " + p("blend.json")).status, 0);
  const nlohmann::json b = nlohmann::json::parse(slurp(dir / "blend.json"))["diagnostics"];
  EXPECT_EQ(b["quality"], "poor");
  EXPECT_FALSE(b.contains("distortion_changes"));
  EXPECT_FALSE(b.contains("segment_used"));
  const CmdResult evb = run("evaluate " + p("blend.json") + " --truth " + p("truth.json") + " --json");
  EXPECT_GT(nlohmann::json::parse(evb.out)["worst_max_deg"].get<double>(), 3 * ours);
  EXPECT_NE(run("calibrate --help").out.find("--no-split"), std::string::npos);
  EXPECT_EQ(run("simulate --magnet 30,15,0,0,0.1 -o " + p("x.csv")).status, 2);
}

TEST_F(Cli, InfoSaysWhatCalibrateWillUse) {
  ASSERT_EQ(run("simulate --seed 2 -o " + p("log.csv")).status, 0);
  const CmdResult text = run("info " + p("log.csv"));
  ASSERT_EQ(text.status, 0) << text.err;
  EXPECT_NE(text.out.find("a static start of"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("attitude piece 1:"), std::string::npos) << text.out;
  const CmdResult js = run("info " + p("log.csv") + " --json");
  ASSERT_EQ(js.status, 0) << js.err;
  const nlohmann::json j = nlohmann::json::parse(js.out);
  EXPECT_EQ(j["bias_source"], "static start");
  EXPECT_EQ(j["attitude_pieces"].size(), 1u);
  EXPECT_NEAR(j["streams"][0]["rate_hz"].get<double>(), 100, 1);
  EXPECT_FALSE(j["gyro_axes"]["disagrees"].get<bool>());
  // The gyro x flipped: info names the map, as calibrate's refusal does.
  const CmdResult flipped = run("info " + p("log.csv") + " --gyro-axes=-x,y,z");
  ASSERT_EQ(flipped.status, 0) << flipped.err;
  EXPECT_NE(flipped.out.find("the axes disagree: --gyro-axes=x,y,z"), std::string::npos) << flipped.out;
  EXPECT_EQ(run("info " + p("missing.csv")).status, 2);
}

TEST_F(Cli, CalibrationSaysItsFieldUnitsAndExportUsesThem) {
  ASSERT_EQ(run("simulate --seed 2 -o " + p("log.csv")).status, 0);
  // The same log with a header that names the unit: the calibration carries it to the export.
  std::string text = slurp(dir / "log.csv");
  const size_t eol = text.find('\n');
  std::ofstream(p("gauss.csv")) << "t,gx,gy,gz,ax,ay,az,mx (gauss),my (gauss),mz (gauss)" << text.substr(eol, text.size());
  ASSERT_EQ(run("calibrate " + p("log.csv") + " -o " + p("a.json")).status, 0);
  EXPECT_EQ(nlohmann::json::parse(slurp(dir / "a.json"))["field_units"], "log");
  const CmdResult cal = run("calibrate " + p("gauss.csv") + " -o " + p("g.json") + " --columns mx=\"mx (gauss)\",my=\"my (gauss)\",mz=\"mz (gauss)\"");
  ASSERT_EQ(cal.status, 0) << cal.err;
  const nlohmann::json g = nlohmann::json::parse(slurp(dir / "g.json"));
  EXPECT_EQ(g["field_units"], "gauss");
  EXPECT_EQ(g["source"], "csv");
  // gauss → ArduPilot's mGauss: offsets 1000× the gauss-valued hard iron, with no --field-units.
  const CmdResult ex = run("export " + p("g.json") + " --format ardupilot -o " + p("g.param"));
  ASSERT_EQ(ex.status, 0) << ex.err;
  const CmdResult exg = run("export " + p("g.json") + " --format ardupilot --field-units gauss -o " + p("h.param"));
  EXPECT_EQ(slurp(dir / "g.param"), slurp(dir / "h.param"));
}

TEST_F(Cli, ConvertWritesTheContractCsv) {
  ASSERT_EQ(run("simulate --seed 2 -o " + p("log.csv")).status, 0);
  // Degrees per second and a foreign time header in, the contract's rad/s and `t` out.
  std::string text = slurp(dir / "log.csv");
  std::ofstream(p("foreign.csv")) << "time" << text.substr(text.find(','));
  const CmdResult conv = run("convert " + p("foreign.csv") + " --columns t=time -o " + p("out.csv"));
  ASSERT_EQ(conv.status, 0) << conv.err;
  const std::string out = slurp(dir / "out.csv");
  EXPECT_EQ(out.rfind("t,gx,gy,gz,ax,ay,az,mx,my,mz", 0), 0u) << out.substr(0, 80);
  const CmdResult a = run("calibrate " + p("log.csv") + " -o " + p("a.json"));
  const CmdResult b = run("calibrate " + p("out.csv") + " -o " + p("b.json"));
  ASSERT_EQ(b.status, 0) << b.err;
  EXPECT_EQ(nlohmann::json::parse(slurp(dir / "a.json"))["S"], nlohmann::json::parse(slurp(dir / "b.json"))["S"]);
  EXPECT_EQ(run("convert " + p("log.csv") + " -o " + p("log.csv")).status, 2);  // never overwrites its input
}

TEST_F(Cli, CrossTrialOfTwoSimulatedLogs) {
  for (const char* seed : {"1", "2"})
    ASSERT_EQ(run(std::string("simulate --hard-iron 0 --soft-iron 0 --misalignment 0 --seed ") + seed + " -o " +
                  p(std::string("s") + seed + "_log.csv")).status, 0);
  const std::string logs = p("s1_log.csv") + " " + p("s2_log.csv");
  const CmdResult r = run("crosstrial " + logs + " --distortion none --table-field 0.3 --table-inclination 56.8 --json " + p("x.json"));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("  s1   "), std::string::npos) << r.out;  // named by the file name up to its first _
  EXPECT_NE(r.out.find("-> s2 "), std::string::npos) << r.out;
  const nlohmann::json j = nlohmann::json::parse(slurp(dir / "x.json"));
  EXPECT_EQ(j["pairs"].size(), 4u);
  EXPECT_EQ(j["calibrations"].size(), 2u);
  EXPECT_GT(j["worst_ratio"].get<double>(), 0);
  EXPECT_NE(run("crosstrial " + p("s1_log.csv")).status, 0);  // one log: nothing to cross
  const CmdResult bad = run("crosstrial " + logs + "@abc");
  EXPECT_EQ(bad.status, 2);
  EXPECT_NE(bad.err.find("LOG@FROM[:TO]"), std::string::npos) << bad.err;
}
