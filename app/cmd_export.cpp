// `ironcal export CAL... --format ardupilot|px4|qgc|c-header [-o FILE]`: firmware parameters
// from one calibration or several (a compass slot each) (docs/export.md). The library
// (src/io/export_file.hpp, export.hpp) does the work.
#include "commands.hpp"
#include "io/calibration_json.hpp"
#include "io/export_file.hpp"
#include "io/files.hpp"

#include <iostream>

namespace ironcal::cli {

using namespace ironcal::app;

void add_export(CLI::App& app, Runner& run) {
  auto* cmd = app.add_subcommand("export", "write firmware parameters (ArduPilot, PX4, QGroundControl, C header) from calibrations");
  struct Args {
    std::vector<std::string> cals;
    std::string out = "-", format, units;
    int instance = -1;
    bool force = false, no_custom_rotation = false, forced_external = false;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("calibrations", a->cals, "calibration JSON(s): several give one file with a compass slot each")->required();
  cmd->add_option("--format", a->format, "ardupilot|px4|qgc|c-header")->required();
  cmd->add_option("-o,--output", a->out, "file to write ('-' for stdout)")->capture_default_str();
  cmd->add_option("--instance", a->instance,
                  "compass slot of a calibration that records none: PX4 CAL_MAGn (0-3); ArduPilot 0-2 = COMPASS_OFS, OFS2, OFS3 "
                  "(default: the calibration's own, else 0)");
  cmd->add_option("--field-units", a->units, "units of the log the calibration came from: mGauss|gauss|uT "
                                             "(required when the calibration's field_units is \"log\", the log did not say)");
  cmd->add_flag("--no-custom-rotation", a->no_custom_rotation,
                "ArduPilot: hold the orientation in the nearest fixed COMPASS_ORIENT only, no CUST_ROTk (the rest is reported)");
  cmd->add_flag("--forced-external", a->forced_external,
                "ArduPilot, internal compass: write COMPASS_EXTERNALn = 2, so that COMPASS_ORIENTn (with AHRS_ORIENTATION composed in) "
                "holds its rotation");
  cmd->add_flag("--force", a->force,
                "write a poor calibration, a field that is not an Earth field in the declared unit, or values outside the "
                "firmware's limits (default: exit 3)");
  cmd->callback([&run, a] {
    run = [a] {
      parse_export_format(a->format);  // a bad --format is named before the files are read
      std::vector<std::pair<CalibrationFile, std::string>> cals;
      for (const std::string& c : a->cals) cals.emplace_back(read_calibration(c), c);
      const ExportResult r = export_calibration_files(
          cals, {a->format, a->units, a->instance, a->force, !a->no_custom_rotation, a->forced_external});
      for (const std::string& w : r.out_of_range) std::cerr << "ironcal: warning: " << w << "\n";
      write_file_atomic(a->out, r.text, a->cals);
      for (const std::string& w : r.warnings) std::cerr << "ironcal: warning: " << w << "\n";
    };
  });
}

}  // namespace ironcal::cli
