// What the HTML report draws (html_report.hpp): a log and a calibration turned into display
// series — samples before and after S, field magnitude and dip, magnetometer and gyro heading,
// the directions the motion covered — decimated for display only; the calibration is not. And
// for a log calibrate refused, what needs no calibration: raw field, gyro rates, attitude.
#pragma once

#include "io/log.hpp"
#include "pipeline/attitude.hpp"
#include "pipeline/calibrate.hpp"

#include <nlohmann/json.hpp>
#include <cstddef>
#include <vector>

namespace ironcal::app {

struct ReportOptions {
  /// Points per plot at most (the display is decimated to this, never the calibration): 4000
  /// keeps a 100 000-sample log's page under a megabyte and is more than a plot's width in pixels.
  int max_points_per_plot = 4000;
  /// The attitude stream of the heading plot (forward axis, static detector), as calibrate's.
  AttitudeOptions attitude;
  /// The attitude the calibration ran on: its ψ0 starts the gyro heading only when that was the
  /// strapdown's (else each attitude chain starts where its mean field points north).
  AttitudeSource calibrated_on = AttitudeSource::Strapdown;
  /// Title of the page (default: the log's path).
  std::string title;
};

/// The 1 in k magnetometer samples the default method calibrates a long log on (calibrate.cpp,
/// observation_stride: k = ⌈N / RefinedOptions::thin_above⌉ above it, else 1). The page's
/// gyro attitude, ground-truth heading, coverage and quality measures use the same samples; the
/// plots draw at most a few thousand anyway.
size_t report_stride(const Log& log);

/// At most `cap` indices spread evenly over [0, n), first and last included (all when n ≤ cap).
std::vector<size_t> display_indices(size_t n, size_t cap);

/// Equal-area cells of the unit sphere (10 bands of equal sin(elevation), 20 azimuths each)
/// that the calibrated field's direction in body axes reached: the coverage of the motion.
struct SphereCoverage {
  int cells = 200, reached = 0;
  double fraction() const { return static_cast<double>(reached) / cells; }
};
SphereCoverage sphere_coverage(const std::vector<Eigen::Vector3d>& directions_body);

/// Heading sectors of 30° (of 12) the gyro attitude reached level (tilted less than 10° from its
/// start, as MotionSummary counts tilt) and tilted: the attitude coverage of a log without a
/// calibration. The procedure (a level turn, a tilted turn) reaches all 12 of each.
struct AttitudeCoverage {
  int sectors = 12, level = 0, tilted = 0;
};
AttitudeCoverage attitude_coverage(const std::vector<Observation>& obs, const Eigen::Vector3d& forward_body);

/// The display series of a log that calibrate refused, drawn with no calibration: "t", "raw" (3
/// axes) and "field" (raw |m|) at the magnetometer samples, "gyro" (rates in °/s at the IMU's),
/// "attitude" (the gyro-integrated heading in (−180°, 180°] and the tilt from the start; null,
/// with "attitude_note" saying why, when none can be integrated) and "motion" (MotionSummary,
/// the missing motion, AttitudeCoverage).
nlohmann::json refused_series(const Log& log, const ReportOptions& opt);

/// The display series of one calibration on `log` (raw field as read): "t", "raw"/"cal" (3 axes),
/// "field" and "dip" (raw and calibrated), "heading" (magnetometer, gyro, ground truth when the
/// log has it, errors), "coverage", "shading" (χ²-rejected spans, changes of the distortion, the
/// segment used). Angles in degrees (the display's edge). `log` is as S expects it (where the
/// calibration has a current coupling, with c·I taken off: field_for_calibration).
nlohmann::json report_series(const Log& log, const CalibrationResult& r, const ReportOptions& opt);

}  // namespace ironcal::app
