// `ironcal export CAL...`: the export of calibration files with the command's defaults and
// checks, shared by the CLI (app/cmd_export.cpp) and the Python module (python/ironcal_module.cpp).
#pragma once

#include "io/calibration_json.hpp"
#include "io/export.hpp"

#include <string>
#include <utility>
#include <vector>

namespace ironcal::app {

struct ExportRequest {
  std::string format;       ///< ardupilot|px4|qgc|c-header (--format)
  std::string field_units;  ///< --field-units; empty: the calibration's (required when it is "log")
  int instance = -1;        ///< --instance: the slot of a calibration that records none (-1: slot 0)
  bool force = false;       ///< --force: out-of-range values and poor calibrations are written
  bool custom_rotation = true;  ///< ArduPilot: a custom rotation may hold the rotation (false: --no-custom-rotation)
  bool forced_external = false;  ///< ArduPilot --forced-external: an internal compass gets COMPASS_EXTERNALn = 2
};

/// The Earth's field the checks allow, µT: the World Magnetic Model's total intensity spans
/// about 22 to 67 µT; half the least and twice the most (a factor of 10 between mGauss and µT,
/// 100 between gauss and µT, is refused either way). Where the calibration records the model's
/// intensity at its location, the field must be within kModelFieldFactor of it.
constexpr double kEarthFieldMinUt = 11, kEarthFieldMaxUt = 134, kModelFieldFactor = 1.5;

/// The export of `cal`, read from `name` (named in the header comment). Throws InputError for a
/// bad format, unit or instance and for a calibration whose unit is unknown without
/// --field-units; DegenerateData (unless force) for a poor calibration, a field that is not an
/// Earth field in the declared unit, and values outside the firmware's limits.
ExportResult export_calibration_file(const CalibrationFile& cal, const std::string& name, const ExportRequest& req);
/// Several calibrations (each with its file name) in one parameter file, a slot each.
ExportResult export_calibration_files(const std::vector<std::pair<CalibrationFile, std::string>>& cals,
                                      const ExportRequest& req);

}  // namespace ironcal::app
