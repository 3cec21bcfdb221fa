// The CLI's reading of logs end to end: notes behind --verbose, the firmware logs' forward axis,
// the calibration's "log_reading" used by apply/evaluate, `convert` keeping what calibrate uses,
// and several compasses (`calibrate --mag all`, `info`).
#include "cli_harness.hpp"
#include "io/dataflash_write.hpp"
#include "io/files.hpp"
#include "ironcal/conventions.hpp"
#include "sim/simulate.hpp"
#include "sim/vehicle_log.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <Eigen/Geometry>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace {

using ironcal::test::CmdResult;
using ironcal::test::slurp;
using nlohmann::json;

class CliLogRead : public ironcal::test::CliTest {};

// The heading_deg of apply's first output row.
double first_heading(const std::string& applied) {
  const size_t nl = applied.find('\n');
  const std::string row = applied.substr(nl + 1, applied.find('\n', nl + 1) - nl - 1);
  return std::stod(row.substr(row.rfind(',') + 1));
}

double heading_gap(double a, double b) { return std::abs(std::remainder(a - b, 360.0)); }

}  // namespace

// A simulated ArduPilot and PX4 flight, nose north at the start: the true initial heading with
// no flag, no warning on a clean flight, the notes with --verbose.
TEST_F(CliLogRead, FirmwareFlightNeedsNoFlagsAndPrintsNoWarning) {
  for (const std::string fmt : {"bin", "ulg"}) {
    const std::string log = p("f." + fmt);
    ASSERT_EQ(run("simulate --profile flight --format " + fmt + " -o " + log + " --truth " + p("t.json")).status, 0);
    const CmdResult cal = run("calibrate " + log + " -o " + p("cal.json"));
    ASSERT_EQ(cal.status, 0) << cal.err;
    EXPECT_EQ(cal.err.find("warning"), std::string::npos) << fmt << ": " << cal.err;
    const json j = json::parse(slurp(dir / "cal.json"));
    EXPECT_LT(heading_gap(j["initial_heading_deg"].get<double>(), 0), 2.0) << fmt;
    EXPECT_EQ(j["log_reading"]["forward"], "+x");
    EXPECT_TRUE(j["diagnostics"]["warnings"].empty());
    EXPECT_FALSE(j["diagnostics"]["notes"].empty());
    const CmdResult verbose = run("calibrate " + log + " -v -o " + p("cal.json"));
    EXPECT_NE(verbose.err.find("ironcal: note: "), std::string::npos) << verbose.err;
    const CmdResult ap = run("apply " + p("cal.json") + " " + log + " -o " + p("out.csv"));
    ASSERT_EQ(ap.status, 0) << ap.err;
    EXPECT_LT(heading_gap(first_heading(slurp(dir / "out.csv")), 0), 2.0) << fmt;
  }
}

// A magnetometer mounted with x and y swapped and z down: read with --mag-axes and --gyro-units at
// calibrate time, apply and evaluate need neither flag again.
TEST_F(CliLogRead, ApplyAndEvaluateReadTheLogAsCalibrateDid) {
  ASSERT_EQ(run("simulate --seed 6 --heading0 120 -o " + p("log.csv")).status, 0);
  std::istringstream in(slurp(dir / "log.csv"));
  std::ofstream out(p("mounted.csv"));
  std::string line;
  std::getline(in, line);
  out << "t,gx (deg/s),gy (deg/s),gz (deg/s),ax,ay,az,mx,my,mz,gt_qw,gt_qx,gt_qy,gt_qz,moving\n";
  constexpr double kDeg = 180 / 3.14159265358979323846;
  while (std::getline(in, line)) {
    std::vector<std::string> c;
    std::stringstream ss(line);
    for (std::string cell; std::getline(ss, cell, ',');) c.push_back(cell);
    c.resize(15);
    const auto num = [](const std::string& s) { return std::stod(s); };
    for (int i = 1; i <= 3 && !c[i].empty(); ++i) c[i] = std::to_string(num(c[i]) * kDeg);
    if (!c[7].empty()) {
      std::swap(c[7], c[8]);
      c[9] = std::to_string(-num(c[9]));
    }
    for (size_t i = 0; i < c.size(); ++i) out << (i ? "," : "") << c[i];
    out << "\n";
  }
  out.close();
  // The log CSV's mounted magnetometer raw = (my, mx, -mz): body = (raw y, raw x, -raw z).
  const CmdResult cal = run("calibrate " + p("mounted.csv") + " --gyro-units deg/s --mag-axes y,x,-z -o " + p("cal.json"));
  ASSERT_EQ(cal.status, 0) << cal.err;
  EXPECT_EQ(json::parse(slurp(dir / "cal.json"))["log_reading"]["mag_axes"], "y,x,-z");
  const CmdResult ap = run("apply " + p("cal.json") + " " + p("mounted.csv") + " -o " + p("out.csv"));
  ASSERT_EQ(ap.status, 0) << ap.err;
  EXPECT_LT(heading_gap(first_heading(slurp(dir / "out.csv")), 120), 0.5);
  const CmdResult ev = run("evaluate " + p("cal.json") + " " + p("mounted.csv") + " --json");
  ASSERT_EQ(ev.status, 0) << ev.err;
  EXPECT_LT(json::parse(ev.out)["rms_deg"].get<double>(), 0.5);
  const CmdResult unmapped = run("evaluate " + p("cal.json") + " " + p("mounted.csv") + " --mag-axes x,y,z --json");
  ASSERT_EQ(unmapped.status, 0) << unmapped.err;
  EXPECT_GT(json::parse(unmapped.out)["rms_deg"].get<double>(), 2.0);
  // A flag given still wins: the wrong map gives another heading.
  ASSERT_EQ(run("apply " + p("cal.json") + " " + p("mounted.csv") + " --mag-axes x,y,z -o " + p("wrong.csv")).status, 0);
  EXPECT_GT(heading_gap(first_heading(slurp(dir / "wrong.csv")), 120), 2.0);
}

// issue 24: an ArduPilot flight with battery current, calibrated directly and through `convert`
// to CSV, agrees within 5 % (heading-test RMS at each tilt, and S).
TEST_F(CliLogRead, ConvertKeepsWhatCalibrateUses) {
  ASSERT_EQ(run("simulate --profile flight --current-coupling 0.002,0,-0.001 --format bin -o " + p("flight.bin") +
                " --truth " + p("ft.json")).status, 0);
  const CmdResult conv = run("convert " + p("flight.bin") + " -o " + p("flight.csv"));
  ASSERT_EQ(conv.status, 0) << conv.err;
  const std::string header = slurp(dir / "flight.csv").substr(0, 200);
  EXPECT_NE(header.find("mx (mGauss)"), std::string::npos) << header;
  EXPECT_NE(header.find("current (A)"), std::string::npos) << header;
  EXPECT_NE(header.find("lat (deg)"), std::string::npos) << header;
  for (const std::string src : {"flight.bin", "flight.csv"}) {
    const CmdResult c = run("calibrate " + p(src) + " -o " + p(src + ".json"));
    ASSERT_EQ(c.status, 0) << src << ": " << c.err;
  }
  const json a = json::parse(slurp(dir / "flight.bin.json")), b = json::parse(slurp(dir / "flight.csv.json"));
  EXPECT_EQ(b["field_units"], "mGauss");
  EXPECT_TRUE(b.contains("current_coupling"));
  double diff = 0, norm = 0;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) {
      diff += std::pow(a["S"][r][c].get<double>() - b["S"][r][c].get<double>(), 2);
      norm += std::pow(a["S"][r][c].get<double>(), 2);
    }
  EXPECT_LT(std::sqrt(diff / norm), 0.05);
  const CmdResult ea = run("evaluate " + p("flight.bin.json") + " --truth " + p("ft.json") + " --json");
  const CmdResult eb = run("evaluate " + p("flight.csv.json") + " --truth " + p("ft.json") + " --json");
  ASSERT_EQ(ea.status, 0) << ea.err;
  ASSERT_EQ(eb.status, 0) << eb.err;
  const json ja = json::parse(ea.out), jb = json::parse(eb.out);
  for (const char* tilt : {"0", "30", "60"}) {
    const double ra = ja["after"][tilt]["rms_deg"].get<double>(), rb = jb["after"][tilt]["rms_deg"].get<double>();
    std::printf("tilt %s: heading-test RMS direct %.3f°, through convert %.3f°\n", tilt, ra, rb);
    EXPECT_LT(std::abs(rb - ra), 0.05 * ra + 0.005) << tilt;  // 5 %, and a floor for rounding
  }
}

// issue 25, item 5: a magnetometer logged at 1 Hz (PX4's default for sensor_mag) is judged by what
// its samples determine, not by its rate. Over a flight it answers, its predicted error covering
// the real one; over the first 40 s (the climb and a hover, 41 samples) it is refused with the
// SDLOG_PROFILE advice.
TEST_F(CliLogRead, OneHertzMagnetometerIsJudgedByWhatItDetermines) {
  const std::string log = p("slow.ulg");
  ASSERT_EQ(run("simulate --profile flight --format ulg --mag-rate 1 --seed 3 -o " + log + " --truth " + p("t.json")).status, 0);
  const CmdResult cal = run("calibrate " + log + " -o " + p("cal.json"));
  ASSERT_EQ(cal.status, 0) << cal.err;
  EXPECT_NE(cal.err.find("is logged at 1 Hz (172 samples over 171 s)"), std::string::npos) << cal.err;
  EXPECT_NE(cal.err.find("SDLOG_PROFILE"), std::string::npos) << cal.err;
  const json j = json::parse(slurp(dir / "cal.json"));
  const CmdResult ev = run("evaluate " + p("cal.json") + " --truth " + p("t.json") + " --json");
  ASSERT_EQ(ev.status, 0) << ev.err;
  const json e = json::parse(ev.out);
  for (const char* tilt : {"0", "30", "60"}) {
    const double predicted = j["predicted_heading_error_deg"][tilt].get<double>();
    const double real = e["after"][tilt]["rms_deg"].get<double>();
    std::printf("tilt %s: 1 Hz flight, predicted %.3f°, heading-test RMS %.3f°\n", tilt, predicted, real);
    EXPECT_LT(real, predicted) << tilt;
    EXPECT_LT(predicted, 1.0) << tilt;
  }
  const CmdResult cut = run("calibrate " + log + " --to 40 -o " + p("cut.json"));
  EXPECT_EQ(cut.status, 3) << cut.err;
  EXPECT_NE(cut.err.find("is logged at 1 Hz between --from and --to (41 samples over 40 s)"), std::string::npos) << cut.err;
  EXPECT_NE(cut.err.find("set the SDLOG_PROFILE bit 6"), std::string::npos) << cut.err;
  EXPECT_FALSE(std::filesystem::exists(p("cut.json")));
}

// issue 25, item 4 on a constructed case: an ArduPilot flight with two compasses (the second
// mounted yaw 90°), the IMU logged as 25 Hz snapshots of a vibrating gyro and the attitude as XKQ:
// `--mag all` takes the log's attitude and answers for both, and the calibrated compasses agree
// within 1° RMS over the flight (as logged: tens of degrees).
TEST_F(CliLogRead, TwoCompassesOnTheLogsAttitudeAgree) {
  const std::string log = p("two.bin");
  ASSERT_EQ(run("simulate --profile flight --format bin --compasses 2 --compass-orient 0,2 --imu-rate 25 --fc-attitude 25 "
                "--mag-rate 10 --gyro-vibration 0.3 --seed 6 -o " + log).status, 0);
  const CmdResult cal = run("calibrate " + log + " --mag all -o " + p("two.json"));
  ASSERT_EQ(cal.status, 0) << cal.err;
  EXPECT_NE(cal.err.find("attitude from the log"), std::string::npos) << cal.err;
  EXPECT_TRUE(std::filesystem::exists(p("two.mag0.json")) && std::filesystem::exists(p("two.mag1.json")));
  const CmdResult cmp = run("compare " + log + " --json");
  ASSERT_EQ(cmp.status, 0) << cmp.err;
  const json c = json::parse(cmp.out)["compasses"];
  ASSERT_EQ(c.size(), 2u);
  const double logged = c[0]["rms_deg"].get<double>(), calibrated = c[1]["rms_deg"].get<double>();
  std::printf("two compasses: %.2f° RMS apart as logged, %.2f° calibrated\n", logged, calibrated);
  EXPECT_FALSE(c[0]["calibrated"].get<bool>());
  EXPECT_TRUE(c[1]["calibrated"].get<bool>());
  EXPECT_GT(logged, 10.0);
  EXPECT_LT(calibrated, 1.0);
}

namespace {
// (t, heading_deg) of an `apply` output.
std::vector<std::pair<double, double>> applied_headings(const std::string& text) {
  std::istringstream in(text);
  std::string line;
  std::getline(in, line);
  std::vector<std::pair<double, double>> out;
  while (std::getline(in, line)) {
    const size_t last = line.rfind(',');
    out.emplace_back(std::stod(line.substr(0, line.find(','))), std::stod(line.substr(last + 1)));
  }
  return out;
}
}  // namespace

// A level flight of two compasses, each with its firmware calibration (exported from a full
// procedure without the misalignment ArduPilot cannot hold), on the flight controller's attitude:
// S's rotation about the vertical trades against ψ0, so calibrated one by one (--mag 0, --mag 1)
// the compasses disagreed by a constant 2.5° (seed 3; 0.8-2.6° on seeds 1-3). ψ0 is the
// attitude's: the second compass takes the default one's, and they agree.
TEST_F(CliLogRead, TwoCompassesCalibratedOneByOneAgreeInALevelFlight) {
  const std::string full = p("full.bin"), level = p("level.bin"), prior = p("prior.param");
  ASSERT_EQ(run("simulate --seed 3 --format bin --compasses 2 -o " + full).status, 0);
  ASSERT_EQ(run("calibrate " + full + " --mag all -o " + p("full.json")).status, 0);
  ASSERT_EQ(run("export " + p("full.mag0.json") + " " + p("full.mag1.json") + " --format ardupilot --no-custom-rotation -o " +
                prior).status, 0);
  ASSERT_EQ(run("simulate --seed 3 --tilt 0 --format bin --compasses 2 --imu-rate 25 --fc-attitude 25 --prior-cal " + prior +
                " -o " + level).status, 0);
  std::vector<std::pair<double, double>> heading[2];
  for (int m = 0; m < 2; ++m) {
    const std::string cal = p("c" + std::to_string(m) + ".json"), out = p("a" + std::to_string(m) + ".csv");
    const CmdResult c = run("calibrate " + level + " --mag " + std::to_string(m) + " --location 37,109,1000 --date 2026-01-01 -v -o " + cal);
    ASSERT_EQ(c.status, 0) << c.err;
    EXPECT_EQ(c.err.find("initial heading held at magnetometer instance 0's") != std::string::npos, m == 1) << c.err;
    ASSERT_EQ(run("apply " + cal + " " + level + " --mag " + std::to_string(m) + " -o " + out).status, 0);
    heading[m] = applied_headings(slurp(dir / ("a" + std::to_string(m) + ".csv")));
  }
  double sum = 0;
  size_t n = 0, j = 0;
  for (const auto& [t, h] : heading[0]) {  // each sample of compass 0 with compass 1's nearest in time
    while (j + 1 < heading[1].size() && std::abs(heading[1][j + 1].first - t) < std::abs(heading[1][j].first - t)) ++j;
    if (std::abs(heading[1][j].first - t) > 0.006) continue;
    const double d = std::remainder(h - heading[1][j].second, 360.0);
    sum += d * d, ++n;
  }
  ASSERT_GT(n, 5000u);
  const double rms = std::sqrt(sum / n);
  std::printf("two compasses calibrated one by one in a level flight: %.2f° RMS apart\n", rms);
  EXPECT_LT(rms, 1.0);
}

// Two compasses in one DataFlash flight: `--mag all` writes one JSON per instance, `info` shows
// how their headings agree.
TEST_F(CliLogRead, EveryCompassInOneRun) {
  using namespace ironcal::app;
  SimConfig cfg;
  cfg.profile = SimProfile::Flight;
  SimTruth truth;
  const Log frd = rotate_body_axes(simulate(cfg, &truth), sim_to_frd());
  DataflashWriteOptions w;
  const Eigen::Matrix3d turn = Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  w.extra_mags = {second_compass(frd, turn, Eigen::Vector3d(0.04, 0.02, -0.03))};
  write_file_atomic(p("two.bin"), format_dataflash(frd, w));
  const CmdResult r = run("calibrate " + p("two.bin") + " --mag all -o " + p("cal.json"));
  ASSERT_EQ(r.status, 0) << r.err;
  for (int i = 0; i < 2; ++i) {
    const json j = json::parse(slurp(dir / ("cal.mag" + std::to_string(i) + ".json")));
    EXPECT_EQ(j["instance"], i);
  }
  EXPECT_NE(r.out.find("instance 1 → "), std::string::npos) << r.out;
  // apply reads the calibration's compass unless --mag names another.
  for (const std::string mag : {"", "1", "0"})
    ASSERT_EQ(run("apply " + p("cal.mag1.json") + " " + p("two.bin") + (mag.empty() ? "" : " --mag " + mag) + " -o " +
                  p("ap" + mag + ".csv")).status, 0);
  EXPECT_EQ(slurp(dir / "ap.csv"), slurp(dir / "ap1.csv"));
  EXPECT_NE(slurp(dir / "ap.csv"), slurp(dir / "ap0.csv"));
  EXPECT_EQ(run("calibrate " + p("two.bin") + " --mag all -o -").status, 2);
  const CmdResult info = run("info " + p("two.bin"));
  ASSERT_EQ(info.status, 0) << info.err;
  EXPECT_NE(info.out.find("instance 0 vs 1 (as logged): heading difference mean"), std::string::npos) << info.out;
  const CmdResult cmp = run("compare " + p("two.bin") + " --json");
  ASSERT_EQ(cmp.status, 0) << cmp.err;
  const json c = json::parse(cmp.out);
  ASSERT_EQ(c["compasses"].size(), 2u);
  EXPECT_EQ(c["compasses"][1]["calibrated"], true);
  EXPECT_LT(c["compasses"][1]["rms_deg"].get<double>(), 1.0);
  // A compass that gave nothing (MAG reads 0, 0, 0) fails alone: the other is written, exit 3.
  DataflashWriteOptions dead;
  dead.extra_mags = {second_compass(frd, Eigen::Matrix3d::Zero(), Eigen::Vector3d::Zero())};
  write_file_atomic(p("dead.bin"), format_dataflash(frd, dead));
  const CmdResult d = run("calibrate " + p("dead.bin") + " --mag all -o " + p("d.json"));
  EXPECT_EQ(d.status, 3) << d.err;
  EXPECT_NE(d.err.find("ironcal: instance 1: cannot calibrate"), std::string::npos) << d.err;
  EXPECT_NE(d.err.find("written: " + p("d.mag0.json")), std::string::npos) << d.err;
  EXPECT_EQ(json::parse(slurp(dir / "d.mag0.json"))["instance"], 0);
  EXPECT_FALSE(std::filesystem::exists(p("d.mag1.json")));
  // A CSV has one magnetometer only: --mag all on it is exit 2.
  ASSERT_EQ(run("convert " + p("two.bin") + " -o " + p("one.csv")).status, 0);
  const CmdResult csv = run("calibrate " + p("one.csv") + " --mag all -o " + p("x.json"));
  EXPECT_EQ(csv.status, 2);
  EXPECT_NE(csv.err.find("--mag all"), std::string::npos) << csv.err;
}

TEST_F(CliLogRead, HeaderUnitsAndTheFlag) {
  ASSERT_EQ(run("simulate --seed 2 -o " + p("log.csv")).status, 0);
  std::string text = slurp(dir / "log.csv");
  const size_t nl = text.find('\n');
  std::ofstream(p("ut.csv")) << "t,gx,gy,gz,ax,ay,az,mx (uT),my (uT),mz (uT)" << text.substr(text.find(",gt_qw"));
  const CmdResult a = run("calibrate " + p("ut.csv") + " -o " + p("a.json"));
  ASSERT_EQ(a.status, 0) << a.err;
  EXPECT_EQ(json::parse(slurp(dir / "a.json"))["field_units"], "uT");
  const CmdResult bad = run("calibrate " + p("ut.csv") + " --mag-units gauss -o " + p("b.json"));
  EXPECT_EQ(bad.status, 2);
  EXPECT_NE(bad.err.find("--mag-units gauss conflicts with the header's uT"), std::string::npos) << bad.err;
  std::ofstream(p("plain.csv")) << "t,gx,gy,gz,ax,ay,az,mx,my,mz" << text.substr(text.find(",gt_qw"));
  ASSERT_EQ(run("calibrate " + p("plain.csv") + " -o " + p("c.json")).status, 0);
  EXPECT_EQ(json::parse(slurp(dir / "c.json"))["field_units"], "log");
  ASSERT_EQ(run("calibrate " + p("plain.csv") + " --mag-units mG -o " + p("d.json")).status, 0);
  EXPECT_EQ(json::parse(slurp(dir / "d.json"))["field_units"], "mGauss");
  (void)nl;
}
