// `ironcal live [DEVICE|-]`: the streaming calibration of a log as it arrives (docs/live.md).
// The library does the work (pipeline/live.hpp); this file reads the input, draws the status
// and handles Ctrl-C.
#include "calibrate_flags.hpp"
#include "commands.hpp"
#include "io/calibration_json.hpp"
#include "io/files.hpp"
#include "io/log_csv.hpp"
#include "io/serial_port.hpp"
#include "ironcal/conventions.hpp"
#include "log_flags.hpp"
#include "pipeline/live.hpp"
#include "report/report.hpp"
#include "util/errors.hpp"

#include <chrono>
#include <cmath>
#include <csignal>
#include <iostream>
#include <sys/ioctl.h>
#include <unistd.h>

namespace ironcal::cli {

using namespace ironcal::app;

namespace {

volatile std::sig_atomic_t g_stop = 0;
void on_stop_signal(int) { g_stop = 1; }

// No SA_RESTART: the blocking read returns EINTR, so Ctrl-C ends the wait for the next line.
void catch_stop_signals() {
  struct sigaction sa {};
  sa.sa_handler = on_stop_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
}

// On a terminal the block is redrawn in place (cursor up, clear to the end), each line cut to
// the width so that no wrap upsets the count; elsewhere one line per second of log time.
class Display {
 public:
  explicit Display(const LiveOptions& opt) : opt_(opt), tty_(::isatty(STDERR_FILENO)) {}

  void show(const LiveStatus& st, bool force = false) {
    if (!tty_) {
      if (!force && std::floor(st.t) <= last_second_) return;
      last_second_ = std::floor(st.t);
      std::cerr << format_live_line(st, opt_) << std::flush;
      return;
    }
    const auto now = std::chrono::steady_clock::now();
    if (!force && now - last_draw_ < std::chrono::milliseconds(100)) return;
    last_draw_ = now;
    std::string out = lines_ > 0 ? "\x1b[" + std::to_string(lines_) + "F\x1b[J" : "";
    lines_ = 0;
    const size_t width = terminal_width();
    const std::string block = format_live_block(st, opt_);
    for (size_t b = 0, e; b < block.size(); b = e + 1, ++lines_) {
      e = block.find('\n', b);
      out += cut_to_width(block.substr(b, e - b), width) + "\n";
    }
    std::cerr << out << std::flush;
  }

 private:
  static size_t terminal_width() {
    winsize ws{};
    return ::ioctl(STDERR_FILENO, TIOCGWINSZ, &ws) == 0 && ws.ws_col > 0 ? ws.ws_col : 80;
  }
  // Counts UTF-8 code points (the ° sign), not bytes.
  static std::string cut_to_width(const std::string& s, size_t width) {
    size_t cols = 0, i = 0;
    for (; i < s.size(); ++i) {
      if ((static_cast<unsigned char>(s[i]) & 0xC0) == 0x80) continue;
      if (++cols >= width) break;
    }
    return s.substr(0, i);
  }

  LiveOptions opt_;
  bool tty_;
  double last_second_ = -1e300;
  int lines_ = 0;
  std::chrono::steady_clock::time_point last_draw_{};
};

struct Args {
  std::string device = "-", out;
  int baud = 115200;
  double target_deg = 1, refine_every_s = LiveOptions{}.refine_every_s;
  CalibrateFlags cal;
  LogFlags flags;
};

void run_live(const Args& a) {
  if (!(a.target_deg > 0)) throw InputError("--target: must be positive (degrees)");
  if (!(a.refine_every_s > 0)) throw InputError("--refine-every: must be positive (seconds)");
  if (a.out == a.device && a.device != "-") throw InputError("-o: " + a.out + " is the input");
  LiveOptions opt;
  opt.calibrate = a.cal.options();
  if (opt.calibrate.attitude_source == AttitudeSource::Auto) opt.calibrate.attitude_source = AttitudeSource::Strapdown;
  if (opt.calibrate.attitude_source != AttitudeSource::Strapdown)
    throw InputError("--attitude: live integrates the gyros (strapdown); the stream's other attitudes are not read");
  opt.target = deg2rad(a.target_deg);
  opt.refine_every_s = a.refine_every_s;
  LogOptions log_opt = a.flags.options();
  LiveInput input(a.device, a.baud);
  const std::string name = a.device == "-" ? "stdin" : a.device;
  LogCsvLines lines(name, log_opt);
  std::optional<LiveSession> session;
  Display display(opt);
  catch_stop_signals();
  while (!g_stop) {
    const std::optional<std::string> line = input.next_line();
    if (!line) break;
    const LineSamples got = lines.push(*line);
    if (!session && lines.has_header()) session.emplace(opt, name, lines.field_units());
    if (!session) continue;
    if (got.imu) session->add_imu(*got.imu);
    if (got.mag) session->add_mag(*got.mag);
    if (got.imu || got.mag) display.show(session->status());
    if (session->done()) break;
  }
  if (!session) throw InputError(name + ": the input ended before a header row (t,gx,gy,gz,ax,ay,az,mx,my,mz)");
  // What parse_log would refuse in a file (implausible units, saturation) is refused here too;
  // a log too short for those checks is left to finish(), which names the missing motion.
  Log checked = session->log();
  if (checked.imu.size() >= 10 && checked.mag.size() >= 10) lines.check(checked);
  const bool reached = session->done();
  CalibrationResult r = session->finish();
  display.show(session->status(), true);
  write_file_atomic(a.out, calibration_to_json(r, prediction_json(r)));
  std::ostream& summary = a.out == "-" ? std::cerr : std::cout;
  summary << format_summary(r);
  if (!reached)
    std::cerr << "ironcal: warning: the input " << (g_stop || input.interrupted() ? "was interrupted" : "ended")
              << " before the predicted error fell below the " << a.target_deg << "° target: written what it has\n";
  for (const std::string& w : r.warnings) std::cerr << "ironcal: warning: " << w << "\n";
}

}  // namespace

void add_live(CLI::App& app, Runner& run) {
  auto* cmd = app.add_subcommand("live", "calibrate while the procedure is done: a log streamed from a serial device or stdin");
  auto a = std::make_shared<Args>();
  cmd->add_option("device", a->device, "serial device (e.g. /dev/ttyUSB0), FIFO or file; '-' (default) for stdin")
      ->capture_default_str();
  cmd->add_option("--baud", a->baud, "serial rate: 9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600")
      ->capture_default_str();
  cmd->add_option("--target", a->target_deg,
                  "stop when the predicted heading error (1σ, largest of tilts 0/30/60°) is below this, deg")
      ->capture_default_str();
  cmd->add_option("--refine-every", a->refine_every_s, "log time between two refinements on the samples so far, s")
      ->capture_default_str();
  a->cal.add_to(cmd, a->out);
  a->flags.add_to(cmd);
  cmd->callback([&run, a] { run = [a] { run_live(*a); }; });
}

}  // namespace ironcal::cli
