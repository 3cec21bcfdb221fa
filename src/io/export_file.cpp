#include "io/export_file.hpp"

#include "util/errors.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace ironcal::app {

namespace {

std::string short_number(double v, const char* fmt = "%.4g") {
  char b[48];
  std::snprintf(b, sizeof b, fmt, v);
  return b;
}

/// The magnitude of the field the firmware will see, in the log's unit: S maps to |m| = m0 /
/// cos(inclination) (the fits, without an inclination, record the mean raw magnitude as m0), and
/// the exports scale its matrix to determinant 1, dividing by cbrt(det S[:,1:3]), which also
/// removes the convention that sets m0.
std::optional<double> field_magnitude(const CalibrationFile& cal) {
  if (!cal.horizontal_field || !(*cal.horizontal_field > 0)) return std::nullopt;
  const double det = cal.S.rightCols<3>().determinant();
  if (!(det > 0)) return std::nullopt;  // the export refuses it (split_symmetric)
  const double m = cal.inclination ? *cal.horizontal_field / std::cos(*cal.inclination) : *cal.horizontal_field;
  return std::isfinite(m) && m > 0 ? std::optional<double>(m / std::cbrt(det)) : std::nullopt;
}

/// Why the field is not an Earth field in the declared unit; "" when it is.
std::string earth_field_problem(const CalibrationFile& cal, FieldUnits units, const std::string& unit_name) {
  const std::optional<double> m = field_magnitude(cal);
  if (!m) return "the calibration records no field magnitude (horizontal_field), so its unit cannot be checked";
  const double ut = *m * unit_factor(units, FieldUnits::MicroTesla);
  const std::string what = "the calibrated field of " + short_number(*m) + " " + unit_name +
                           (units == FieldUnits::MicroTesla ? std::string() : " (" + short_number(ut) + " uT)");
  if (ut < kEarthFieldMinUt || ut > kEarthFieldMaxUt)
    return what + ", not an Earth field (" + short_number(kEarthFieldMinUt) + " to " + short_number(kEarthFieldMaxUt) +
           " uT): the unit is wrong (declare the log's own with --field-units)";
  if (cal.model_total_field_tesla) {
    const double model = *cal.model_total_field_tesla * 1e6;
    if (ut > model * kModelFieldFactor || ut < model / kModelFieldFactor)
      return what + ", not the World Magnetic Model's " + short_number(model) + " uT at the log's location (within " +
             short_number(kModelFieldFactor) + "x): the unit is wrong (declare the log's own with --field-units) or the field is disturbed";
  }
  return "";
}

ExportItem item_of(const CalibrationFile& cal, const std::string& name, const ExportRequest& req, std::vector<std::string>& problems,
                   std::vector<std::string>& warnings) {
  ExportItem it;
  ExportOptions& opt = it.opt;
  opt.format = parse_export_format(req.format);
  const bool known = cal.field_units != "log" && !cal.field_units.empty();
  if (!req.field_units.empty() && known && parse_field_units(req.field_units) != parse_field_units(cal.field_units))
    throw InputError(name + ": --field-units " + req.field_units + " contradicts the calibration's field_units \"" + cal.field_units +
                     "\" (the log's own): leave --field-units out");
  const std::string units = !req.field_units.empty() ? req.field_units : known ? cal.field_units : "";
  if (units.empty() && opt.format != ExportFormat::CHeader)
    throw InputError(name + ": field_units is \"" + cal.field_units +
                     "\" (the log did not say its unit): declare it with --field-units mGauss|gauss|uT");
  opt.raw_units = units.empty() ? native_units(opt.format) : parse_field_units(units);
  opt.raw_units_known = !units.empty();
  if (cal.quality == "poor")
    problems.push_back(name + ": diagnostics.quality is \"poor\" (delivered beyond its accuracy limit)");
  if (cal.quality == "marginal") {  // written, with what it predicts (docs/logs.md "The calibration as a prior")
    char predicted[96] = "predicted heading error not recorded";
    if (const auto& p = cal.predicted_heading_error_deg)
      std::snprintf(predicted, sizeof predicted, "predicted heading error (1σ) %.1f / %.1f / %.1f° at tilt 0/30/60°", (*p)[0], (*p)[1], (*p)[2]);
    warnings.push_back(name + ": diagnostics.quality is \"marginal\": " + predicted +
                       ", beyond the accuracy limit; it keeps the log's calibration where the flight did not determine it: "
                       "check the heading at the tilts you fly");
  }
  if (opt.format != ExportFormat::CHeader)
    if (const std::string p = earth_field_problem(cal, opt.raw_units, units); !p.empty()) problems.push_back(name + ": " + p);
  if (req.instance >= 0 && cal.instance >= 0 && req.instance != cal.instance)
    throw InputError(name + ": --instance " + std::to_string(req.instance) + ": the calibration records its compass (\"instance\": " +
                     std::to_string(cal.instance) + "); --instance is for a calibration without one");
  opt.instance = cal.firmware ? cal.firmware->slot : cal.instance >= 0 ? cal.instance : std::max(req.instance, 0);
  opt.source = name + " (method " + cal.method + ")";
  opt.current_per_ampere = cal.current_per_ampere;
  opt.ardupilot_custom_rotation = req.custom_rotation;
  opt.forced_external = req.forced_external;
  opt.inclination = cal.inclination;
  opt.firmware = cal.firmware;
  opt.device_id = cal.device_id;
  it.S = cal.S;
  return it;
}

}  // namespace

ExportResult export_calibration_files(const std::vector<std::pair<CalibrationFile, std::string>>& cals,
                                      const ExportRequest& req) {
  std::vector<ExportItem> items;
  std::vector<std::string> problems, marginal;
  for (const auto& [cal, name] : cals) items.push_back(item_of(cal, name, req, problems, marginal));
  std::vector<int> slots;
  for (const ExportItem& it : items) slots.push_back(it.opt.instance);
  for (ExportItem& it : items) it.opt.slots_in_file = slots;
  ExportResult r = export_calibrations(items);
  r.warnings.insert(r.warnings.begin(), marginal.begin(), marginal.end());
  // One estimator delay serves every compass (PX4 EKF2_MAG_DELAY): the first calibration's.
  for (const auto& [cal, name] : cals)
    if (cal.magnetometer_time_offset_s != 0) {
      add_magnetometer_time_offset(parse_export_format(req.format), cal.magnetometer_time_offset_s, r);
      break;
    }
  const std::string file = cals.size() == 1 ? cals.front().second + ": " : "";
  for (const std::string& o : r.out_of_range) problems.push_back(file + o);
  if (!problems.empty() && !req.force) throw DegenerateData(problems.front() + " (--force writes it anyway)");
  r.out_of_range = problems;
  return r;
}

ExportResult export_calibration_file(const CalibrationFile& cal, const std::string& name, const ExportRequest& req) {
  return export_calibration_files({{cal, name}}, req);
}

}  // namespace ironcal::app
