// result_from_calibration_json (html_report.hpp): `report --cal` shows a calibration file with
// the same page as a fresh calibration. calibration_from_json validates what a consumer needs;
// the rest is read where present and of the right type, so an older or hand-made file still shows.
#include "io/calibration_json.hpp"
#include "ironcal/conventions.hpp"
#include "ironcal/distortion.hpp"
#include "report/html_report.hpp"
#include "util/errors.hpp"

#include <nlohmann/json.hpp>

namespace ironcal::app {

namespace {

using nlohmann::json;

std::optional<double> number(const json& j, const char* key) {
  return j.is_object() && j.contains(key) && j[key].is_number() ? std::optional<double>(j[key].get<double>()) : std::nullopt;
}

std::optional<Eigen::Vector3d> vec3(const json& j, const char* key) {
  if (!j.is_object() || !j.contains(key) || !j[key].is_array() || j[key].size() != 3) return std::nullopt;
  Eigen::Vector3d v;
  for (int i = 0; i < 3; ++i) {
    if (!j[key][i].is_number()) return std::nullopt;
    v(i) = j[key][i].get<double>();
  }
  return v;
}

std::optional<Eigen::Matrix<double, 3, 4>> mat34(const json& j, const char* key) {
  if (!j.is_object() || !j.contains(key) || !j[key].is_array() || j[key].size() != 3) return std::nullopt;
  Eigen::Matrix<double, 3, 4> m;
  for (int r = 0; r < 3; ++r) {
    const json& row = j[key][r];
    if (!row.is_array() || row.size() != 4) return std::nullopt;
    for (int c = 0; c < 4; ++c) {
      if (!row[c].is_number()) return std::nullopt;
      m(r, c) = row[c].get<double>();
    }
  }
  return m;
}

Method method_named(const std::string& name) {
  try {
    return parse_method(name);
  } catch (const InputError&) {
    return Method::Refined;  // a method this build does not know: the page shows the file's S all the same
  }
}

}  // namespace

CalibrationResult result_from_calibration_json(const std::string& text, const std::string& name) {
  const CalibrationFile file = calibration_from_json(text, name);
  const json j = json::parse(text);  // valid: calibration_from_json parsed it
  CalibrationResult r;
  r.method = method_named(file.method);
  r.S = file.S;
  bool ok = false;
  r.k = soft_iron_of<double>(r.S, &ok);
  if (!ok) throw InputError(name + ": field \"S\": singular soft iron");
  r.b = hard_iron_of<double>(r.S);
  r.has_field = file.heading0 && file.inclination;
  r.heading0 = file.heading0.value_or(0);
  r.inclination = file.inclination.value_or(0);
  r.horizontal_field = file.horizontal_field.value_or(1);
  r.field_units = file.field_units;
  if (j.contains("log") && j["log"].is_string()) r.log_path = j["log"];
  const json u = j.value("uncertainty_1sigma", json::object());
  if (auto s = number(u, "initial_heading_deg")) r.heading0_sigma = deg2rad(*s);
  if (auto s = number(u, "inclination_deg")) r.inclination_sigma = deg2rad(*s);
  r.S_sigma = mat34(u, "S");
  r.gyro_bias_sigma = vec3(u, "gyro_bias_rad_s");
  r.gyro_bias = vec3(j, "gyro_bias_rad_s");
  r.residual_rms = number(j, "residual_rms").value_or(0);
  r.samples_used = static_cast<long>(number(j, "samples_used").value_or(0));
  if (file.predicted_heading_error_deg) {
    for (int t = 0; t < 3; ++t) r.prediction.rms_deg[t] = (*file.predicted_heading_error_deg)[t];
    r.prediction.available = true;
  }
  const json d = j.value("diagnostics", json::object());
  if (!d.is_object()) return r;
  r.samples_rejected = static_cast<long>(number(d, "samples_rejected").value_or(0));
  for (const json& tr : d.value("rejected_ranges", json::array()))
    if (auto from = number(tr, "from_s"), to = number(tr, "to_s"); from && to)
      r.rejected_ranges.push_back({*from, *to, static_cast<int>(number(tr, "samples").value_or(0))});
  for (const json& c : d.value("distortion_changes", json::array()))
    if (auto t = number(c, "t_s")) r.distortion.changes.push_back(*t);
  if (d.contains("segment_used"))
    if (auto from = number(d["segment_used"], "from_s"), to = number(d["segment_used"], "to_s"); from && to)
      r.segment_used = TimeRange{*from, *to, 0};
  if (d.contains("weakest_parameters") && d["weakest_parameters"].is_string()) r.weakest_parameters = d["weakest_parameters"];
  r.information_condition = number(d, "information_condition").value_or(0);
  if (d.contains("limited_by") && d["limited_by"].is_string()) r.limited_by = d["limited_by"];
  r.noise_at_rest = number(d, "magnetometer_noise_at_rest").value_or(NAN);
  r.static_period_s = number(d, "static_period_s").value_or(0);
  r.poor = file.quality == "poor";
  r.marginal = file.quality == "marginal";
  for (const json& w : d.value("warnings", json::array()))
    if (w.is_string()) r.warnings.push_back(w);
  return r;
}

}  // namespace ironcal::app
