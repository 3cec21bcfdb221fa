// The flags of `ironcal calibrate` and what they make of CalibrateOptions. The Python module
// (python/ironcal_module.cpp) fills the same struct from its keywords, so both give one result.
#pragma once

#include "pipeline/calibrate.hpp"
#include "pipeline/wmm.hpp"
#include "util/errors.hpp"

#include <CLI/CLI.hpp>
#include <cmath>
#include <ctime>
#include <string>

namespace ironcal::cli {

/// "+y", "-x", "z", ... as a unit vector of the body frame (--forward).
inline Eigen::Vector3d parse_forward(const std::string& spec) { return app::parse_forward(spec); }

struct CalibrateFlags {
  std::string method = "refined", forward, attitude = "auto";  ///< forward empty: the log's
  double inclination = NAN, heading0 = NAN, horizontal_field = NAN;  ///< deg, deg, log units
  double inclination_sigma = rad2deg(app::CalibrateOptions{}.inclination_sigma);  ///< deg
  double heading0_sigma = rad2deg(app::CalibrateOptions{}.heading0_sigma);          ///< deg
  bool no_gyro_bias = false, no_split = false, no_time_offset = false, gyro_scale = false, gyro_matrix = false, prior = true;
  double gate = app::CalibrateOptions{}.refined.gate_chi2;
  bool gyro_datasheet = false;
  double gyro_scale_sigma = 0, gyro_skew_sigma = 0;  ///< %, deg; 0: --gyro-datasheet's, or --gyro-matrix's 2 % on E's coefficients
  bool weight_by_time = false, accept_poor = false;
  double max_predicted_error = rad2deg(app::CalibrateOptions{}.max_predicted_error);  ///< deg
  std::string location, date;
  bool current = false, no_current = false;

  /// Registers the flags; `output` is the command's -o,--output, which --help lists among them.
  void add_to(CLI::App* cmd, std::string& output) {
    cmd->add_option("--location", location,
                    "LAT,LON[,ALT_M] where the log was recorded (deg, m): the World Magnetic Model gives the inclination "
                    "prior and the field strength (default: the log's GNSS fixes, if any)");
    cmd->add_flag("--current", current,
                  "refined: also estimate the field that follows the battery current, b + c·I (needs the log's current; "
                  "default: on when the log's current varies by 1 A or more)");
    cmd->add_flag("--no-current", no_current, "refined: do not estimate the battery current's field");
    cmd->add_option("--date", date, "YYYY-MM-DD of the recording, for the model (default: the log's GNSS time, else today)");
    cmd->add_option("-o,--output", output, "calibration JSON to write ('-' for stdout)")->required();
    cmd->add_option("--max-predicted-error", max_predicted_error,
                    "refuse (exit 3) a calibration whose predicted heading error (1σ) at 30° tilt exceeds this, deg")
        ->capture_default_str();
    cmd->add_flag("--accept-poor", accept_poor, "write such a calibration anyway, marked \"quality\": \"poor\"");
    cmd->add_option("--method", method, "refined (default) | ekf14 | kf12 | sphere | ellipsoid")->capture_default_str();
    cmd->add_option("--inclination", inclination, "guess of the inclination, deg (kf12 trusts it)");
    cmd->add_option("--heading0", heading0, "guess of the initial heading, deg (kf12 trusts it)");
    cmd->add_option("--inclination-sigma", inclination_sigma,
                    "1σ of the --inclination guess, deg (refined: its prior; kf12: enters its predicted error)")
        ->capture_default_str();
    cmd->add_option("--heading0-sigma", heading0_sigma,
                    "1σ of the --heading0 guess, deg (refined: its prior; kf12: enters its predicted error)")
        ->capture_default_str();
    cmd->add_option("--horizontal-field", horizontal_field, "m0 in log units that S maps to (default: from the data)");
    cmd->add_option("--forward", forward,
                    "body forward axis: +y, -x, ... (default: the log's, +x for DataFlash and ULog (FRD), +y for a CSV)");
    cmd->add_option("--attitude", attitude,
                    "auto (the gyro where it agrees with the flight controller's attitude, that attitude where the IMU "
                    "is missing or cannot be integrated) | gyro (the IMU's gyros; also: strapdown) | ground-truth (the "
                    "log's gt_q* columns) | log (the flight controller's attitude estimate, whose heading came from "
                    "this magnetometer)")
        ->capture_default_str()->check(CLI::IsMember({"auto", "gyro", "strapdown", "ground-truth", "log"}));
    cmd->add_flag("--no-gyro-bias", no_gyro_bias, "refined: keep the static period's gyro bias fixed");
    cmd->add_flag("--gyro-scale", gyro_scale, "refined: also estimate a common gyro scale error (docs/derivation.md §4)");
    cmd->add_flag("--gyro-matrix", gyro_matrix,
                  "refined: also estimate the gyro's per-axis scale factors and axis non-orthogonality, a symmetric "
                  "3×3 rate correction with the common scale (docs/derivation.md §4)");
    cmd->add_flag("--gyro-datasheet", gyro_datasheet,
                  "refined: --gyro-matrix with a datasheet prior on each axis's scale and each pair's non-orthogonality "
                  "(0.5 %, 0.3°), it and the rest's gyro bias weighed against the data as the covariance counts them, "
                  "E only where the motion determines it (docs/accuracy.md, \"A datasheet prior\")");
    cmd->add_option("--gyro-scale-sigma", gyro_scale_sigma,
                    "refined --gyro-matrix/--gyro-datasheet: 1σ of each gyro axis's scale error, % (with --gyro-skew-sigma)");
    cmd->add_option("--gyro-skew-sigma", gyro_skew_sigma,
                    "refined --gyro-matrix/--gyro-datasheet: 1σ of each pair of gyro axes' non-orthogonality, deg");
    cmd->add_flag("--no-time-offset", no_time_offset, "refined: do not estimate the magnetometer's time offset");
    cmd->add_flag("--prior,!--no-prior", prior,
                  "refined: take a firmware log's own calibration (ArduPilot COMPASS_*, PX4 CAL_MAG*) as a prior on S (the "
                  "default; --no-prior: start from nothing): the flight changes what its motion determines; with the "
                  "field's inclination (--location, GNSS) a level-only flight can be answered (docs/logs.md)");
    cmd->add_option("--gate", gate, "refined: χ²(3) gate on disturbed samples, 0 = off")->capture_default_str();
    cmd->add_flag("--weight-by-time", weight_by_time,
                  "refined: every sample counts in full (default: consecutive samples within 0.6° of attitude, at rest or "
                  "turning slowly, count as at most 3)");
    cmd->add_flag("--no-split", no_split,
                  "refined/ekf14/kf12: calibrate on all samples even when the distortion changes mid-log "
                  "(default: detect the change, warn, and without --from/--to use the segment with the most rotation)");
  }

  /// The options; throws InputError naming the flag at fault. from/to (the log flags' window)
  /// are not set here: calibrate_log moves them from the LogOptions.
  app::CalibrateOptions options() const {
    using namespace app;
    CalibrateOptions opt;
    opt.method = parse_method(method);
    if (attitude != "auto" && attitude != "gyro" && attitude != "strapdown" && attitude != "ground-truth" && attitude != "log")
      throw InputError("--attitude: expected auto, gyro, ground-truth or log, got \"" + attitude + "\"");
    if (!std::isnan(inclination)) opt.inclination = deg2rad(inclination);
    if (!std::isnan(heading0)) opt.heading0 = deg2rad(heading0);
    if (!(inclination_sigma > 0) || !(heading0_sigma > 0)) throw InputError("--inclination-sigma, --heading0-sigma: must be positive");
    opt.inclination_sigma = deg2rad(inclination_sigma);
    opt.heading0_sigma = deg2rad(heading0_sigma);
    if (!std::isnan(horizontal_field)) {
      if (!(horizontal_field > 0)) throw InputError("--horizontal-field: must be positive");
      opt.horizontal_field = horizontal_field;
    }
    opt.refined.estimate_gyro_bias = !no_gyro_bias;
    opt.refined.estimate_time_offset = !no_time_offset;
    opt.refined.estimate_gyro_scale = gyro_scale;
    opt.refined.estimate_gyro_shape = gyro_matrix || gyro_datasheet;
    if (gyro_scale_sigma < 0 || gyro_skew_sigma < 0 || (gyro_scale_sigma > 0) != (gyro_skew_sigma > 0))
      throw InputError("--gyro-scale-sigma, --gyro-skew-sigma: give both, positive");
    if (gyro_datasheet) opt.refined = with_gyro_datasheet(opt.refined);
    if (gyro_scale_sigma > 0) {
      opt.refined.gyro_axis_scale_sigma = gyro_scale_sigma / 100;
      opt.refined.gyro_axis_skew_sigma = deg2rad(gyro_skew_sigma);
    }
    if (attitude == "gyro" || attitude == "strapdown") opt.attitude_source = AttitudeSource::Strapdown;
    opt.refined.log_prior = prior;
    if (attitude == "ground-truth") opt.attitude_source = AttitudeSource::GroundTruth;
    if (attitude == "log") opt.attitude_source = AttitudeSource::FlightController;
    opt.refined.gate_chi2 = gate;
    opt.refined.weight_by_attitude = !weight_by_time;
    opt.split_on_change = !no_split;
    if (!(max_predicted_error > 0)) throw InputError("--max-predicted-error: must be positive");
    opt.max_predicted_error = deg2rad(max_predicted_error);
    opt.accept_poor = accept_poor;
    if (current && no_current) throw InputError("--current and --no-current: give one");
    opt.refined.current_compensation = current;
    opt.refined.current_auto = !no_current;
    if (!location.empty()) opt.field_model.location = parse_location(location);
    if (!date.empty()) opt.field_model.decimal_year = decimal_year_from_date(parse_calendar_date(date));
    opt.field_model.fallback_year = decimal_year_from_unix_seconds(static_cast<double>(std::time(nullptr)));
    opt.forward_from_log = forward.empty();
    if (!forward.empty()) opt.attitude.forward_body = parse_forward(forward);
    return opt;
  }
};

}  // namespace ironcal::cli
