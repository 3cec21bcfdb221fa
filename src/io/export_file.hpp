// `ironcal export CAL`: the export of a calibration file with the command's defaults, shared by
// the CLI (app/cmd_export.cpp) and the Python module (python/ironcal_module.cpp).
#pragma once

#include "io/calibration_json.hpp"
#include "io/export.hpp"

#include <string>

namespace ironcal::app {

struct ExportRequest {
  std::string format;       ///< ardupilot|px4|qgc|c-header (--format)
  std::string field_units;  ///< --field-units; empty: the calibration's, else the firmware's own
  int instance = 0;         ///< --instance
  bool force = false;       ///< --force: out-of-range values are kept (ExportResult::out_of_range)
  bool custom_rotation = true;  ///< ArduPilot: COMPASS_ORIENT = 101 holds the rotation (false: --no-custom-rotation)
};

/// The export of `cal`, read from `name` (named in the header comment). Throws InputError for a
/// bad format, unit or instance, and DegenerateData for the first out-of-range value unless force.
ExportResult export_calibration_file(const CalibrationFile& cal, const std::string& name, const ExportRequest& req);

}  // namespace ironcal::app
