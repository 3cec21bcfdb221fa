#include "commands.hpp"

#include "calibrate_flags.hpp"
#include "io/ardupilot_compass.hpp"
#include "io/calibration_json.hpp"
#include "io/files.hpp"
#include "ironcal/distortion.hpp"
#include "log_flags.hpp"
#include "paced_output.hpp"
#include "pipeline/calibrate.hpp"
#include "pipeline/current_comp.hpp"
#include "report/report.hpp"
#include "sim/evaluate.hpp"
#include "sim/simulate.hpp"
#include "sim/vehicle_log.hpp"
#include "util/errors.hpp"

#include <ctime>

#include <cstdio>
#include <iostream>
#include <sstream>

namespace ironcal::cli {

using namespace ironcal::app;

void add_simulate(CLI::App& app, Runner& run) {
  auto* cmd = app.add_subcommand("simulate", "simulate the paper's procedure (static, level turn, tilt, turn) or a flight");
  auto cfg = std::make_shared<SimConfig>();
  auto out = std::make_shared<std::string>();
  auto truth_path = std::make_shared<std::string>();
  auto axis = std::make_shared<std::string>("x");
  auto magnet = std::make_shared<std::vector<double>>();
  auto format = std::make_shared<std::string>("csv");
  auto profile = std::make_shared<std::string>("procedure");
  auto coupling = std::make_shared<std::vector<double>>();
  auto prior_cal = std::make_shared<std::string>();
  cmd->add_option("--profile", *profile, "procedure (the paper's; --static, --turn, --tilt shape it) | flight (a multicopter: climb, hover, legs, banked turns)")
      ->capture_default_str()->check(CLI::IsMember({"procedure", "flight"}));
  cmd->add_option("--format", *format, "csv (log CSV) | ulg (PX4 ULog) | bin (ArduPilot DataFlash); ulg and bin in FRD axes")
      ->capture_default_str()->check(CLI::IsMember({"csv", "ulg", "bin"}));
  cmd->add_option("--seed", cfg->seed, "random seed (distortion, bias, noise)")->capture_default_str();
  cmd->add_option("--rate", cfg->rate_hz, "sample rate, Hz")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--tilt", cfg->tilt_deg, "tilt of the second turn, deg")->capture_default_str();
  cmd->add_option("--tilt-axis", *axis, "body axis of the tilt: x|y")->capture_default_str()->check(CLI::IsMember({"x", "y"}));
  cmd->add_option("--inclination", cfg->inclination_deg, "true inclination, deg")->capture_default_str();
  cmd->add_option("--heading0", cfg->heading0_deg, "true initial heading, deg")->capture_default_str();
  cmd->add_option("--horizontal-field", cfg->horizontal_field, "m0, gauss")->capture_default_str();
  cmd->add_option("--static", cfg->static_s, "static period at the start, s")->capture_default_str();
  cmd->add_option("--turn", cfg->turn_s, "duration of each turn, s")->capture_default_str();
  cmd->add_option("--mag-noise", cfg->mag_noise, "magnetometer noise σ, gauss")->capture_default_str();
  cmd->add_option("--mag-delay", cfg->mag_delay_s, "magnetometer delay, s: the sample stamped t reads the field at t − this")
      ->capture_default_str();
  cmd->add_option("--mag-rate", cfg->mag_rate_hz, "magnetometer samples per second (default: --rate; PX4 logs sensor_mag at 1 Hz by default)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--imu-rate", cfg->imu_log_rate_hz, "IMU samples logged per second, snapshots of the rate (ArduPilot: 25 Hz; default: --rate)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--fc-attitude", cfg->fc_attitude_hz,
                  "ulg, bin: log the flight controller's attitude (vehicle_attitude, XKQ) at this rate, Hz: the true attitude")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--gyro-vibration", cfg->gyro_vibration, "a 24.5 Hz vibration of the gyro on body x and y, this amplitude, rad/s")
      ->capture_default_str();
  cmd->add_option("--laps", cfg->flight_laps, "flight: fly the legs with their four turns this many times")
      ->capture_default_str()->check(CLI::Range(1, 1000));
  cmd->add_option("--gyro-noise", cfg->gyro_noise, "gyro noise σ per sample, rad/s")->capture_default_str();
  cmd->add_option("--gyro-bias", cfg->gyro_bias_max, "gyro bias, each axis within ±this, rad/s")->capture_default_str();
  cmd->add_option("--hard-iron", cfg->hard_iron_max, "hard iron, each axis within ±this × |field|")->capture_default_str();
  cmd->add_option("--soft-iron", cfg->soft_scale_max, "soft-iron scale error, within ±this")->capture_default_str();
  cmd->add_option("--misalignment", cfg->misalignment_max_deg, "largest misalignment, deg")->capture_default_str();
  cmd->add_option("--magnet", *magnet, "FROM,TO,BX,BY,BZ: a magnet adds (BX,BY,BZ) gauss to the readings from FROM to TO s")
      ->delimiter(',')->expected(5);
  cmd->add_option("--current-coupling", *coupling, "X,Y,Z: the raw field gains (X,Y,Z)·I, gauss per ampere of battery current")
      ->delimiter(',')->expected(3);
  cmd->add_option("--prior-cal", *prior_cal,
                  "bin: an ArduPilot .param file (COMPASS_OFS_*, DIA_*, ODI_*, SCALE, MOT_*, MOTCT; OFS2_*, ... for the further compasses) the firmware applies before logging MAG");
  auto vehicle = std::make_shared<VehicleCompasses>();
  auto compasses = std::make_shared<int>(1);
  cmd->add_option("--compasses", *compasses, "ulg, bin: compasses logged (1-3); the further ones draw their distortion from seed + 1000, + 2000")
      ->capture_default_str()->check(CLI::Range(1, 3));
  cmd->add_option("--compass-orient", vehicle->orientations,
                  "ulg, bin: per compass, the orientation it is mounted with (ArduPilot COMPASS_ORIENTn; PX4 CAL_MAGn_ROT)")
      ->delimiter(',');
  cmd->add_option("--compass-external", vehicle->external,
                  "ulg, bin: per compass, ArduPilot COMPASS_EXTERNALn (0 internal, 1, 2 forced external); PX4 0 = internal (default 1)")
      ->delimiter(',');
  cmd->add_option("--board-orientation", vehicle->board_orientation, "ulg, bin: ArduPilot AHRS_ORIENTATION, PX4 SENS_BOARD_ROT")
      ->capture_default_str();
  cmd->add_option("-o,--output", *out, "log to write ('-' for stdout)")->required();
  cmd->add_option("--truth", *truth_path, "truth JSON to write");
  auto pace = std::make_shared<double>(0);
  cmd->add_flag_function("--realtime", [pace](std::int64_t) { if (*pace == 0) *pace = 1; },
                "csv: write the rows as the log's time passes (a stream for `ironcal live`), not at once");
  cmd->add_option("--speed", *pace, "--realtime at this many times the log's rate (implies --realtime)")
      ->check(CLI::PositiveNumber);
  cmd->callback([&run, cfg, out, truth_path, axis, magnet, format, profile, coupling, prior_cal, pace, vehicle, compasses] {
    run = [cfg, out, truth_path, axis, magnet, format, profile, coupling, prior_cal, pace, vehicle, compasses] {
      if (*pace > 0 && *format != "csv") throw InputError("--realtime: only for --format csv");
      cfg->tilt_axis = *axis == "y" ? TiltAxis::Y : TiltAxis::X;
      cfg->profile = *profile == "flight" ? SimProfile::Flight : SimProfile::Procedure;
      if (!coupling->empty()) cfg->current_coupling = Eigen::Vector3d((*coupling)[0], (*coupling)[1], (*coupling)[2]);
      if (!magnet->empty()) {
        const std::vector<double>& v = *magnet;
        if (!(v[0] < v[1])) throw InputError("--magnet: FROM must be before TO (FROM,TO,BX,BY,BZ)");
        cfg->magnet_from = v[0];
        cfg->magnet_to = v[1];
        cfg->magnet_b = Eigen::Vector3d(v[2], v[3], v[4]);
      }
      if (!prior_cal->empty() && *format != "bin") throw InputError("--prior-cal: only for --format bin (an ArduPilot calibration)");
      DataflashWriteOptions dataflash;
      if (!prior_cal->empty()) {  // one calibration per compass: COMPASS_OFS_*, COMPASS_OFS2_*, ...
        const auto params = parse_ardupilot_param_file(read_file(*prior_cal), *prior_cal);
        for (int i = 0; i < *compasses; ++i) dataflash.compass_cals.push_back(ardupilot_compass(params, i));
      }
      SimTruth truth;
      const Log log = simulate(*cfg, &truth);
      const SimFormat f = *format == "ulg" ? SimFormat::Ulog : *format == "bin" ? SimFormat::Dataflash : SimFormat::Csv;
      if (f == SimFormat::Csv && (*compasses > 1 || !vehicle->orientations.empty() || !vehicle->external.empty() ||
                                  vehicle->board_orientation || cfg->fc_attitude_hz))
        throw InputError("--compasses, --compass-orient, --compass-external, --board-orientation, --fc-attitude: only for --format ulg or bin");
      VehicleCompasses v = *vehicle;
      for (int i = 1; i < *compasses; ++i) {
        SimConfig other = *cfg;
        other.seed = cfg->seed + 1000 * static_cast<std::uint64_t>(i);
        v.extra_mags.push_back(simulate(other, nullptr).mag);
      }
      const SimulatedFile file = write_simulated(log, truth, f, dataflash, v);
      if (!truth_path->empty()) write_file_atomic(*truth_path, truth_to_json(file.truth));
      if (*pace > 0) write_paced(*out, file.bytes, *pace);
      else write_file_atomic(*out, file.bytes);
    };
  });
}

namespace {

/// -o cal.json → cal.mag1.json: the file of instance i under `calibrate --mag all`.
std::string instance_path(const std::string& out, int i) {
  const std::string tag = ".mag" + std::to_string(i);
  const size_t slash = out.find_last_of('/'), dot = out.find_last_of('.');
  const bool ext = dot != std::string::npos && (slash == std::string::npos || dot > slash + 1);
  return ext ? out.substr(0, dot) + tag + out.substr(dot) : out + tag + ".json";
}

/// `calibrate LOG --mag all`: one JSON per instance. Every instance that calibrates is written;
/// the first failure then ends the run with its exit status (2 or 3), naming what was written.
void calibrate_every_instance(const std::string& log, const std::string& out, LogFlags flags, const CalibrateOptions& opt) {
  if (out == "-") throw InputError("--mag all: one file per instance; give -o FILE.json, not -");
  flags.mag.clear();
  const std::vector<InstanceCalibration> all = calibrate_log_instances(log, flags.options(), opt);
  std::string written, failed;
  const InstanceCalibration* first_failure = nullptr;
  for (const InstanceCalibration& c : all) {
    const std::string name = "instance " + std::to_string(c.instance);
    if (!c.result) {
      std::cerr << "ironcal: " << name << ": " << (c.degenerate ? "cannot calibrate: " : "") << c.error << "\n";
      if (!first_failure) first_failure = &c;
      failed += (failed.empty() ? "" : ", ") + std::to_string(c.instance);
      continue;
    }
    const std::string path = instance_path(out, c.instance);
    write_file_atomic(path, calibration_to_json(*c.result, prediction_json(*c.result)), {log});
    std::cout << name << " → " << path << "\n" << format_summary(*c.result);
    flags.print(c.result->warnings, c.result->notes);
    written += (written.empty() ? "" : ", ") + path;
  }
  if (!first_failure) return;
  const std::string msg = "--mag all: instance(s) " + failed + " failed (above); written: " + (written.empty() ? "none" : written);
  if (first_failure->degenerate) throw DegenerateData(msg);
  throw InputError(msg);
}

}  // namespace

void add_calibrate(CLI::App& app, Runner& run) {
  auto* cmd = app.add_subcommand("calibrate", "estimate S (soft and hard iron) from a log of the procedure");
  struct Args {
    std::string log, out;
    CalibrateFlags cal;
    LogFlags flags;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("log", a->log, "log CSV")->required();
  a->cal.add_to(cmd, a->out);
  a->flags.add_to(cmd);
  cmd->callback([&run, a] {
    run = [a] {
      const CalibrateOptions opt = a->cal.options();
      if (a->flags.mag_all()) return calibrate_every_instance(a->log, a->out, a->flags, opt);
      const CalibrationResult r = calibrate_log(a->log, a->flags.options(), opt);
      write_file_atomic(a->out, calibration_to_json(r, prediction_json(r)), {a->log});
      std::ostream& summary = a->out == "-" ? std::cerr : std::cout;
      summary << format_summary(r);
      a->flags.print(r.warnings, r.notes);
    };
  });
}

void add_apply(CLI::App& app, Runner& run) {
  auto* cmd = app.add_subcommand("apply", "apply a calibration to a log: calibrated field and tilt-compensated heading");
  struct Args {
    std::string cal, log, out, forward;
    LogFlags flags;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("calibration", a->cal, "calibration JSON")->required();
  cmd->add_option("log", a->log, "log CSV")->required();
  cmd->add_option("-o,--output", a->out, "CSV to write ('-' for stdout)")->required();
  cmd->add_option("--forward", a->forward,
                  "body forward axis for heading_deg (default: the calibration's, else the log's: +x for DataFlash and "
                  "ULog, +y for a CSV)");
  a->flags.add_to(cmd);
  cmd->callback([&run, a] {
    run = [a] {
      const CalibrationFile cal = read_calibration(a->cal);
      const Log log = field_for_calibration(cal, read_log(a->log, a->flags.options_for(cal)));
      write_file_atomic(a->out, apply_to_log_csv(cal.S, log, parse_forward(forward_axis(a->forward, &cal, log))),
                        {a->log, a->cal});
      a->flags.print(log.warnings, log.notes);
    };
  });
}

void add_evaluate(CLI::App& app, Runner& run) {
  auto* cmd = app.add_subcommand("evaluate", "heading errors of a calibration: rotation-table test or ground truth");
  struct Args {
    std::string cal, log, truth;
    bool json = false;
    LogFlags flags;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("calibration", a->cal, "calibration JSON")->required();
  cmd->add_option("log", a->log, "log CSV with gt_q* columns (real-data evaluation)");
  cmd->add_option("--truth", a->truth, "truth JSON of a simulation (the paper's heading test)");
  cmd->add_flag("--json", a->json, "print JSON instead of a table");
  a->flags.add_to(cmd);
  cmd->callback([&run, a] {
    run = [a] {
      if (a->truth.empty() == a->log.empty()) throw InputError("evaluate: give either --truth TRUTH.json or a LOG.csv with ground truth");
      const CalibrationFile cal = read_calibration(a->cal);
      if (!a->truth.empty()) {
        const SimTruth truth = truth_from_json(read_file(a->truth), a->truth);
        const HeadingTest before = heading_test(identity_calibration<double>(), truth);
        const HeadingTest after = heading_test(cal.S, truth);
        std::cout << (a->json ? heading_test_json(before, after) : format_heading_test(before, after, cal.method));
      } else {
        const Log log = field_for_calibration(cal, read_log(a->log, a->flags.options_for(cal)));
        const GroundTruthEvaluation g = evaluate_against_ground_truth(cal.S, log);
        std::cout << (a->json ? ground_truth_json(g) : format_ground_truth(g, cal.method));
      }
    };
  });
}

}  // namespace ironcal::cli
