#include "io/export_file.hpp"

#include "util/errors.hpp"

namespace ironcal::app {

ExportResult export_calibration_file(const CalibrationFile& cal, const std::string& name, const ExportRequest& req) {
  ExportOptions opt;
  opt.format = parse_export_format(req.format);
  // The flag, else the unit the calibration's log gave, else the firmware's own.
  const std::string units = !req.field_units.empty() ? req.field_units : cal.field_units != "log" ? cal.field_units : "";
  opt.raw_units = units.empty() ? native_units(opt.format) : parse_field_units(units);
  opt.instance = req.instance;
  opt.source = name + " (method " + cal.method + ")";
  opt.current_per_ampere = cal.current_per_ampere;
  opt.ardupilot_custom_rotation = req.custom_rotation;
  opt.inclination = cal.inclination;
  ExportResult r = export_calibration(cal.S, opt);
  if (cal.magnetometer_time_offset_s != 0) add_magnetometer_time_offset(opt.format, cal.magnetometer_time_offset_s, r);
  if (!r.out_of_range.empty() && !req.force)
    throw DegenerateData(name + ": " + r.out_of_range.front() + " (--force writes it anyway)");
  return r;
}

}  // namespace ironcal::app
