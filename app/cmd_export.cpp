// `ironcal export CAL --format ardupilot|px4|qgc|c-header [-o FILE]`: firmware parameters from a
// calibration (docs/export.md). The library (src/io/export_file.hpp, export.hpp) does the work.
#include "commands.hpp"
#include "io/calibration_json.hpp"
#include "io/export_file.hpp"
#include "io/files.hpp"

#include <iostream>

namespace ironcal::cli {

using namespace ironcal::app;

void add_export(CLI::App& app, Runner& run) {
  auto* cmd = app.add_subcommand("export", "write firmware parameters (ArduPilot, PX4, QGroundControl, C header) from a calibration");
  struct Args {
    std::string cal, out = "-", format, units;
    int instance = 0;
    bool force = false, no_custom_rotation = false;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("calibration", a->cal, "calibration JSON")->required();
  cmd->add_option("--format", a->format, "ardupilot|px4|qgc|c-header")->required();
  cmd->add_option("-o,--output", a->out, "file to write ('-' for stdout)")->capture_default_str();
  cmd->add_option("--instance", a->instance, "magnetometer index: PX4 CAL_MAGn (0-3); ArduPilot 0-2 = COMPASS_OFS, OFS2, OFS3")
      ->capture_default_str();
  cmd->add_option("--field-units", a->units, "units of the log the calibration came from: mGauss|gauss|uT "
                                             "(default: the calibration's field_units, else the firmware's: mGauss for ardupilot, gauss for px4/qgc)");
  cmd->add_flag("--no-custom-rotation", a->no_custom_rotation,
                "ArduPilot: leave the magnetometer's rotation out of COMPASS_ORIENT (an internal compass, which ignores it)");
  cmd->add_flag("--force", a->force, "write values outside the firmware's documented ranges (default: exit 3)");
  cmd->callback([&run, a] {
    run = [a] {
      parse_export_format(a->format);  // a bad --format is named before the file is read
      const CalibrationFile cal = read_calibration(a->cal);
      const ExportResult r =
          export_calibration_file(cal, a->cal, {a->format, a->units, a->instance, a->force, !a->no_custom_rotation});
      for (const std::string& w : r.out_of_range) std::cerr << "ironcal: warning: " << w << "\n";
      write_file_atomic(a->out, r.text, {a->cal});
      for (const std::string& w : r.warnings) std::cerr << "ironcal: warning: " << w << "\n";
    };
  });
}

}  // namespace ironcal::cli
