// The calibration JSON of DESIGN.md ("ironcal.calibration.v1"): written by `calibrate`, read by
// `apply`, `evaluate` and any other tool.
#pragma once

#include "io/calibration.hpp"
#include "io/log.hpp"

#include <array>
#include <optional>
#include <string>

namespace ironcal::app {

/// What a consumer needs from a calibration file.
struct CalibrationFile {
  std::string method;
  Eigen::Matrix<double, 3, 4> S;
  std::optional<double> heading0, inclination;  ///< rad, where estimated
  std::optional<double> horizontal_field;
  std::string field_units = "log";  ///< uT | gauss | mGauss | log (the log did not say)
  int instance = -1;                 ///< the log's magnetometer instance; -1 when not recorded
  std::optional<std::uint32_t> device_id;
  /// c of b(t) = b + c·I(t) (field units per A), where the calibration estimated it: the raw
  /// field is m − c·I before S applies.
  std::optional<Eigen::Vector3d> current_per_ampere;
  /// How the log was read ("log_reading"; field_units holds its unit), for commands that read
  /// a log with this calibration and are given no flag for it.
  std::optional<LogReading> reading;
  std::optional<FirmwareOrientation> firmware;  ///< "firmware": the log's orientation settings
  std::string quality;  ///< diagnostics.quality: "ok", "marginal", "poor" or "" (absent)
  /// "predicted_heading_error_deg" at tilt 0/30/60°, where the file has all three.
  std::optional<std::array<double, 3>> predicted_heading_error_deg;
  std::optional<double> model_total_field_tesla;  ///< "field_model".total_intensity_uT
  /// "magnetometer_time_offset_s": the sample stamped t was measured at t − offset; 0 when absent.
  double magnetometer_time_offset_s = 0;
};

/// Extra fields a caller may add (predicted accuracy, say), as a JSON object text.
std::string calibration_to_json(const CalibrationResult& r, const std::string& extra_json_object = "{}");

/// Parses a calibration file's text; throws InputError naming `name` and the bad field.
CalibrationFile calibration_from_json(const std::string& text, const std::string& name);
CalibrationFile read_calibration(const std::string& path);

}  // namespace ironcal::app
