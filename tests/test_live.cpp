// `ironcal live`: the streaming session (pipeline/live.hpp), the line reader of the log CSV,
// the input (serial_port.hpp) and the CLI on simulated procedures piped in (docs/live.md).
#include "cli_harness.hpp"

#include "io/files.hpp"
#include "io/log_csv.hpp"
#include "io/serial_port.hpp"
#include "ironcal/conventions.hpp"
#include "pipeline/live.hpp"
#include "sim/evaluate.hpp"
#include "sim/simulate.hpp"
#include "util/errors.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <thread>

using namespace ironcal;
using namespace ironcal::app;

namespace {

// Seeds no other test uses: the procedures these tests see are held out.
constexpr std::uint64_t kHeldOutSeeds[] = {7901, 7907, 7919};

struct Fed {
  LiveSession session;
  double stopped_at = -1;  ///< log time at which the session was done (-1: never)
};

// Pushes `csv` into `lines` a line at a time, as `live` does, and hands each line's samples to
// `use` until it returns false.
template <class Use> void push_each_line(const std::string& csv, LogCsvLines& lines, Use use) {
  for (size_t b = 0; b < csv.size();) {
    const size_t e = std::min(csv.find('\n', b), csv.size());
    if (!use(lines.push(std::string_view(csv).substr(b, e - b)))) return;
    b = e + 1;
  }
}

// Feeds a log's CSV a line at a time, as `live` does, until the session is done.
Fed feed_csv(const std::string& csv, const LiveOptions& opt = {}) {
  LogCsvLines lines("sim", LogOptions{});
  Fed f{LiveSession(opt, "sim"), -1};
  push_each_line(csv, lines, [&](const LineSamples& got) {
    if (got.imu) f.session.add_imu(*got.imu);
    if (got.mag) f.session.add_mag(*got.mag);
    if (!f.session.done()) return true;
    f.stopped_at = f.session.status().t;
    return false;
  });
  return f;
}

// Feeds a log's samples in time order, each IMU sample followed by the magnetometer samples up
// to its time, calling `after` after each IMU sample until it returns false.
template <class After> void feed_log(LiveSession& s, const Log& log, After after) {
  size_t m = 0;
  for (const ImuSample& i : log.imu) {
    s.add_imu(i);
    for (; m < log.mag.size() && log.mag[m].t <= i.t; ++m) s.add_mag(log.mag[m]);
    if (!after()) return;
  }
}

/// The samples LogCsvLines gives for `csv` pushed one line at a time.
std::pair<std::vector<ImuSample>, std::vector<MagSample>> push_lines(const std::string& csv, const std::string& name) {
  LogCsvLines lines(name, LogOptions{});
  std::vector<ImuSample> imu;
  std::vector<MagSample> mag;
  push_each_line(csv, lines, [&](const LineSamples& got) {
    if (got.imu) imu.push_back(*got.imu);
    if (got.mag) mag.push_back(*got.mag);
    return true;
  });
  return {imu, mag};
}

}  // namespace

TEST(LiveCsvLines, GivesTheSamplesParseLogReads) {
  SimConfig cfg;
  cfg.seed = kHeldOutSeeds[0];
  SimTruth truth;
  const std::string csv = format_log_csv(simulate(cfg, &truth));
  const Log whole = parse_log(csv, "sim", LogOptions{});
  const auto [imu, mag] = push_lines(csv, "sim");
  ASSERT_EQ(imu.size(), whole.imu.size());
  ASSERT_EQ(mag.size(), whole.mag.size());
  for (size_t i = 0; i < imu.size(); i += 97) {
    EXPECT_EQ(imu[i].t, whole.imu[i].t);
    EXPECT_EQ(imu[i].gyro, whole.imu[i].gyro);
    EXPECT_EQ(imu[i].accel, whole.imu[i].accel);
    EXPECT_EQ(imu[i].line, whole.imu[i].line);
  }
  for (size_t i = 0; i < mag.size(); i += 97) EXPECT_EQ(mag[i].mag, whole.mag[i].mag);
}

TEST(LiveCsvLines, MixedRowsAsParseLogReadsThem) {
  // Accelerometer on every other row, magnetometer rows of their own with a held value, blank
  // lines, CRLF, columns in another order, a gyro row before the first accelerometer reading.
  std::string csv = "mx,my,mz,t,gx,gy,gz,ax,ay,az\r\n,,,0.000,0.1,0,0,,,\r\n\r\n";
  for (int i = 1; i < 60; ++i) {
    const std::string t = std::to_string(0.01 * i);
    csv += ",,," + t + "," + std::to_string(0.001 * i) + ",0.02,-0.01," + (i % 2 ? "0.1,0.2,9.8" : ",,") + "\r\n";
    if (i % 3 == 0) csv += std::to_string(0.3 + (i % 9 == 0 ? 0 : 1e-3 * i)) + ",0.1,-0.4," + t + ",,,,,,\r\n";
  }
  const Log whole = parse_log(csv, "mixed", LogOptions{});
  const auto [imu, mag] = push_lines(csv, "mixed");
  ASSERT_EQ(imu.size(), whole.imu.size());
  ASSERT_EQ(mag.size(), whole.mag.size());
  for (size_t i = 0; i < imu.size(); ++i) {
    EXPECT_EQ(imu[i].accel, whole.imu[i].accel) << i;
    EXPECT_EQ(imu[i].line, whole.imu[i].line) << i;
  }
  for (size_t i = 0; i < mag.size(); ++i) EXPECT_EQ(mag[i].line, whole.mag[i].line) << i;
}

TEST(LiveCsvLines, BadCellNamesSourceLineAndColumn) {
  LogOptions opt;
  opt.gyro_units = GyroUnits::DegPerSec;
  LogCsvLines lines("dev", opt);
  lines.push("t,gx,gy,gz,ax,ay,az,mx,my,mz");
  const LineSamples ok = lines.push("0.0,57.29577951308232,0,0,0,0,9.8,0.3,0.1,-0.4");
  ASSERT_TRUE(ok.imu && ok.mag);
  EXPECT_NEAR(ok.imu->gyro.x(), 1.0, 1e-12);  // --gyro-units applies
  try {
    lines.push("0.01,0,0,0,0,0,9.8,0.3,zz,-0.4");
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()).rfind("dev:3:my: not a number", 0), 0u) << e.what();
  }
  try {
    lines.push("-0.5,0,0,0,0,0,9.8,0.3,0.1,-0.4");
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("dev:4:t: time goes backwards"), std::string::npos) << e.what();
  }
}

TEST(LiveCsvLines, CheckRefusesWhatParseLogRefuses) {
  // Accelerometer in g without --accel-units: parse_log refuses the magnitude, so does check().
  std::string csv = "t,gx,gy,gz,ax,ay,az,mx,my,mz\n";
  for (int i = 0; i < 50; ++i) csv += std::to_string(0.01 * i) + ",0,0,0,0,0,1," + std::to_string(0.3 + 1e-3 * i) + ",0.1,-0.4\n";
  std::string from_file;
  try {
    parse_log(csv, "dev", LogOptions{});
  } catch (const InputError& e) {
    from_file = e.what();
  }
  ASSERT_FALSE(from_file.empty());
  LogCsvLines lines("dev", LogOptions{});
  Log log;
  push_each_line(csv, lines, [&](const LineSamples& got) {
    if (got.imu) log.imu.push_back(*got.imu);
    if (got.mag) log.mag.push_back(*got.mag);
    return true;
  });
  try {
    lines.check(log);
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()), from_file);
  }
}

TEST(LiveSession, ProcedureEndsWithinTargetAndHeadingTestWithin1Deg) {
  for (const std::uint64_t seed : kHeldOutSeeds) {
    SimConfig cfg;
    cfg.seed = seed;
    cfg.heading0_deg = 40.0 + 100.0 * static_cast<double>(seed % 3);
    SimTruth truth;
    const Fed f = feed_csv(format_log_csv(simulate(cfg, &truth)));
    const LiveStatus st = f.session.status();
    ASSERT_TRUE(st.done) << "seed " << seed << ": " << st.advice << " / " << st.refusal;
    ASSERT_TRUE(f.session.calibration());
    EXPECT_LT(*st.predicted_error, deg2rad(1.0));
    EXPECT_LT(f.stopped_at, simulated_duration(cfg));  // it ends by itself, before the log does
    EXPECT_GT(st.tilted_turn, deg2rad(30));            // not before the tilted turn began
    const double worst = heading_test(f.session.calibration()->S, truth).worst_max_abs_deg();
    EXPECT_LE(worst, 1.0) << "seed " << seed;
    ASSERT_TRUE(st.ekf_inclination);  // the EKF ran on the samples
  }
}

TEST(LiveSession, EkfCarriesOnFromTheRefinement) {
  SimConfig cfg;
  cfg.seed = kHeldOutSeeds[0];
  SimTruth truth;
  const Log log = simulate(cfg, &truth);
  LiveSession s(LiveOptions{}, "sim");
  std::optional<double> at_stop;
  feed_log(s, log, [&] {  // the whole log: the EKF runs on after the stop
    if (s.done() && !at_stop) at_stop = heading_test(*s.ekf_calibration(), truth).worst_max_abs_deg();
    return true;
  });
  ASSERT_TRUE(at_stop);
  // Taken over at the stop, then updated through the rest of the tilted turn.
  EXPECT_LE(*at_stop, 1.0);
  const double at_end = heading_test(*s.ekf_calibration(), truth).worst_max_abs_deg();
  EXPECT_LE(at_end, 1.0);
  EXPECT_NEAR(rad2deg(*s.status().ekf_inclination), cfg.inclination_deg, 1.0);
}

TEST(LiveSession, PhasesAndAdviceFollowTheProcedure) {
  SimConfig cfg;
  cfg.seed = kHeldOutSeeds[1];
  SimTruth truth;
  const Log log = simulate(cfg, &truth);
  LiveSession s(LiveOptions{}, "sim");
  bool saw_rest_advice = false, saw_level = false, saw_tilt_advice = false, saw_tilted = false;
  feed_log(s, log, [&] {
    const LiveStatus st = s.status();
    if (st.t < cfg.static_s - 1) {
      EXPECT_EQ(st.phase, LivePhase::Rest);
      saw_rest_advice |= st.advice.find("still") != std::string::npos;
    }
    if (st.t > cfg.static_s + 2 && st.t < cfg.static_s + cfg.turn_s - 1) {
      EXPECT_EQ(st.phase, LivePhase::LevelTurn) << st.t;
      saw_level |= st.advice.find("keep turning level") != std::string::npos;
    }
    if (st.t > cfg.static_s + cfg.turn_s + 0.5 && st.level_bins == kCoverageBins && st.phase == LivePhase::LevelTurn)
      saw_tilt_advice |= st.advice == "tilt about 30° and turn once more";
    saw_tilted |= st.phase == LivePhase::TiltedTurn;
    return !s.done();
  });
  EXPECT_TRUE(saw_rest_advice);
  EXPECT_TRUE(saw_level);
  EXPECT_TRUE(saw_tilt_advice);
  EXPECT_TRUE(saw_tilted);
  EXPECT_TRUE(s.done());
  EXPECT_GT(s.status().coverage(), 0.5);
}

TEST(LiveSession, LevelTurnOnlyNeverReachesTheTargetAndSaysTilt) {
  SimConfig cfg;
  cfg.seed = kHeldOutSeeds[2];
  cfg.tilt_deg = 0;  // the second turn is level too
  SimTruth truth;
  Fed f = feed_csv(format_log_csv(simulate(cfg, &truth)));
  const LiveStatus st = f.session.status();
  EXPECT_FALSE(st.done);
  EXPECT_GT(st.refinements, 10);
  EXPECT_EQ(st.tilted_bins, 0);
  EXPECT_EQ(st.advice, "tilt about 30° and turn once more");
  try {
    f.session.finish();
    FAIL() << "a calibration without tilt";
  } catch (const DegenerateData& e) {
    EXPECT_NE(std::string(e.what()).find("tilt about 30"), std::string::npos) << e.what();
  }
}

TEST(LiveSession, RefinementRunsOnTheLogSoFar) {
  SimConfig cfg;
  cfg.seed = kHeldOutSeeds[0];
  SimTruth truth;
  LiveOptions opt;
  opt.refine_every_s = 5;
  const Fed f = feed_csv(format_log_csv(simulate(cfg, &truth)), opt);
  const LiveStatus st = f.session.status();
  ASSERT_TRUE(st.done);
  // Aligned at the rest's end; refinements every 5 s of log time from then on.
  const double moving = f.stopped_at - cfg.static_s;
  EXPECT_NEAR(st.refinements, moving / opt.refine_every_s, 1.5);
}

TEST(LiveInput, BaudRatesAndFiles) {
  EXPECT_TRUE(is_supported_baud(9600));
  EXPECT_TRUE(is_supported_baud(115200));
  EXPECT_TRUE(is_supported_baud(921600));
  EXPECT_FALSE(is_supported_baud(12345));
  EXPECT_FALSE(is_supported_baud(0));
  try {
    LiveInput in("/dev/null", 1234);
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()).rfind("--baud: 1234", 0), 0u) << e.what();
  }
  const std::string path = ::testing::TempDir() + "live_input_" + std::to_string(::getpid()) + ".csv";
  write_file_atomic(path, "a,b\n1,2\r\nlast");
  LiveInput in(path, 115200);
  EXPECT_FALSE(in.is_serial());
  EXPECT_EQ(*in.next_line(), "a,b");
  EXPECT_EQ(*in.next_line(), "1,2\r");  // the CSV reader drops the CR
  EXPECT_EQ(*in.next_line(), "last");
  EXPECT_FALSE(in.next_line());
  EXPECT_FALSE(in.interrupted());
  std::remove(path.c_str());
}

TEST(LiveInput, PseudoTerminalIsOpenedAsASerialPort) {
  const int master = ::posix_openpt(O_RDWR | O_NOCTTY);
  if (master < 0) GTEST_SKIP() << "no pseudo-terminals here";
  ASSERT_EQ(::grantpt(master), 0);
  ASSERT_EQ(::unlockpt(master), 0);
  const std::string slave = ::ptsname(master);
  {
    LiveInput in(slave, 57600);
    EXPECT_TRUE(in.is_serial());
    const std::string text = "t,gx\n0.5,1\n";
    ASSERT_EQ(::write(master, text.data(), text.size()), static_cast<ssize_t>(text.size()));
    EXPECT_EQ(*in.next_line(), "t,gx");  // raw mode: no echo, no line editing, CR/LF untouched
    EXPECT_EQ(*in.next_line(), "0.5,1");
  }
  ::close(master);
}

// --- the CLI -------------------------------------------------------------------------------

class LiveCli : public ironcal::test::CliTest {
 protected:
  // A shell command line with stdout and stderr captured (the harness's run() reads /dev/null).
  ironcal::test::CmdResult sh(const std::string& line) {
    const std::string out = p("stdout"), err = p("stderr");
    const int raw = std::system(("bash -c '" + line + " >" + out + " 2>" + err + "'").c_str());
    return {WIFEXITED(raw) ? WEXITSTATUS(raw) : -1, ironcal::test::slurp(out), ironcal::test::slurp(err)};
  }
  // producer | live - ARGS; the status is live's (a producer cut off by live's end is fine).
  ironcal::test::CmdResult pipe(const std::string& producer, const std::string& live_args) {
    return sh(std::string(IRONCAL_CLI) + " " + producer + " 2>/dev/null | " + IRONCAL_CLI + " live - " + live_args);
  }
  ironcal::test::CmdResult live_from(const std::string& file, const std::string& live_args) {
    return sh(std::string(IRONCAL_CLI) + " live - " + live_args + " <" + file);
  }
  double worst_heading_error(const std::string& cal, const std::string& truth) {
    const auto ev = run("evaluate " + cal + " --truth " + truth + " --json");
    EXPECT_EQ(ev.status, 0) << ev.err;
    return nlohmann::json::parse(ev.out).at("worst_max_deg").get<double>();
  }
};

TEST_F(LiveCli, HeldOutProcedurePipedInEndsWithinOneDegree) {
  const std::string truth = p("truth.json"), cal = p("cal.json");
  ASSERT_EQ(run("simulate --seed 7907 --heading0 123 -o " + p("unused.csv") + " --truth " + truth).status, 0);
  const auto r = pipe("simulate --seed 7907 --heading0 123 -o -", "-o " + cal);
  EXPECT_EQ(r.status, 0) << r.err;
  // Not a terminal: one progress line per second of log time, the last one done.
  EXPECT_NE(r.err.find("next: keep turning level"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("next: done"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("warning: the input"), std::string::npos) << r.err;  // it stopped by itself
  EXPECT_LE(worst_heading_error(cal, truth), 1.0);
}

TEST_F(LiveCli, RealtimePacingGivesTheSameEnd) {
  // A short procedure at 8× its rate: about 3 s of wall time.
  const std::string shape = "--seed 7919 --static 3 --turn 12 --tilt-axis y";
  const std::string truth = p("truth.json"), cal = p("cal.json");
  ASSERT_EQ(run("simulate " + shape + " -o " + p("log.csv") + " --truth " + truth).status, 0);
  const auto t0 = std::chrono::steady_clock::now();
  const auto r = pipe("simulate " + shape + " --realtime --speed 8 -o -", "-o " + cal);
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_LE(worst_heading_error(cal, truth), 1.0);
  // Paced: the rows up to the stop took their log time / 8 to arrive.
  const size_t last = r.err.rfind("\nt ");  // the last progress line: "t   23.5 s ..."
  ASSERT_NE(last, std::string::npos) << r.err;
  const double stopped_at = std::atof(r.err.c_str() + last + 3);
  EXPECT_GT(stopped_at, 15.0) << r.err;  // into the tilted turn of the 3 + 12 + 4 + 12 s log
  EXPECT_GT(wall, 0.8 * stopped_at / 8) << r.err;
  // The same stop as at full speed: everything runs on the log's time.
  const auto fast = live_from(p("log.csv"), "-o " + p("fast.json"));
  EXPECT_EQ(fast.status, 0) << fast.err;
  EXPECT_EQ(ironcal::test::slurp(p("fast.json")), ironcal::test::slurp(cal));
}

TEST_F(LiveCli, BadLineExits2WithTheLineAndNoOutput) {
  ASSERT_EQ(run("simulate --seed 7901 -o " + p("log.csv")).status, 0);
  std::string csv = ironcal::test::slurp(p("log.csv"));
  size_t at = 0;
  for (int line = 1; line < 1500; ++line) at = csv.find('\n', at) + 1;  // line 1500 begins here
  const size_t comma = csv.find(',', at);
  csv.replace(at, comma - at, "12x");
  write_file_atomic(p("bad.csv"), csv);
  const auto r = live_from(p("bad.csv"), "-o " + p("cal.json"));
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find("ironcal: stdin:1500:t: not a number: \"12x\""), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(p("cal.json")));
}

TEST_F(LiveCli, EndBeforeTiltExits3WithTheMissingMotion) {
  // The log ends after the level turn: no calibration to write.
  ASSERT_EQ(run("simulate --seed 7901 -o " + p("log.csv") + " --tilt 0").status, 0);
  const auto r = live_from(p("log.csv"), "-o " + p("cal.json"));
  EXPECT_EQ(r.status, 3) << r.err;
  EXPECT_NE(r.err.find("rotation without tilt"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("tilt about 30° and turn once more"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(p("cal.json")));
}

TEST_F(LiveCli, EndAfterEnoughMotionWritesWhatItHas) {
  // --target 0.001°: never reached, so the end of the input writes the last accepted calibration.
  const std::string truth = p("truth.json"), cal = p("cal.json");
  ASSERT_EQ(run("simulate --seed 7919 -o " + p("log.csv") + " --truth " + truth).status, 0);
  const auto r = live_from(p("log.csv"), "--target 0.001 -o " + cal);
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.err.find("warning: the input ended before the predicted error fell below"), std::string::npos) << r.err;
  EXPECT_LE(worst_heading_error(cal, truth), 1.0);
}

TEST_F(LiveCli, FlagsAreChecked) {
  EXPECT_EQ(run("live - -o " + p("c.json") + " --baud 1234").status, 2);
  EXPECT_NE(run("live - -o " + p("c.json") + " --baud 1234").err.find("--baud"), std::string::npos);
  EXPECT_EQ(run("live - -o " + p("c.json") + " --target 0").status, 2);
  EXPECT_EQ(run("live - -o " + p("c.json") + " --attitude ground-truth").status, 2);
  EXPECT_EQ(run("live " + p("missing.csv") + " -o " + p("c.json")).status, 2);
  const auto empty = run("live - -o " + p("c.json"));  // </dev/null: no header
  EXPECT_EQ(empty.status, 2);
  EXPECT_NE(empty.err.find("before a header row"), std::string::npos) << empty.err;
  EXPECT_EQ(run("simulate --format bin --realtime -o " + p("x.bin")).status, 2);
}

TEST_F(LiveCli, FifoInput) {
  ASSERT_EQ(run("simulate --seed 7901 -o " + p("log.csv")).status, 0);
  const std::string fifo = p("fifo");
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  std::thread writer([&] { std::system(("cat " + p("log.csv") + " > " + fifo + " 2>/dev/null").c_str()); });
  const auto r = run("live " + fifo + " -o " + p("cal.json"));
  writer.join();
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_TRUE(std::filesystem::exists(p("cal.json")));
}
