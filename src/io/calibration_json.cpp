#include "io/calibration_json.hpp"

#include "io/files.hpp"
#include "io/json_matrix.hpp"
#include "io/log_csv.hpp"
#include "ironcal/conventions.hpp"
#include "util/errors.hpp"

#include <nlohmann/json.hpp>
#include <cmath>

namespace ironcal::app {

using nlohmann::json;

namespace {

json vec_json(const Eigen::Vector3d& v) { return json::array({v(0), v(1), v(2)}); }

json log_reading_json(const LogReading& g, const std::string& field_units) {
  json j = {{"mag_units", field_units},     {"gyro_units", g.gyro_units},          {"accel_units", g.accel_units},
            {"time_units", g.time_units},   {"accel_sign", g.accel_sign},          {"gyro_axes", to_string(g.gyro_axes)},
            {"accel_axes", to_string(g.accel_axes)}, {"mag_axes", to_string(g.mag_axes)}, {"forward", g.forward}};
  if (!g.columns.empty()) j["columns"] = g.columns;
  return j;
}

// "log_reading" back, each field checked by the parser of its flag (InputError names the field).
LogReading log_reading_from_json(const json& j, const std::string& name) {
  const std::string where = name + ": field \"log_reading\"";
  if (!j.is_object()) throw InputError(where + ": expected an object");
  const auto text = [&](const char* key, const std::string& dflt) {
    if (!j.contains(key)) return dflt;
    if (!j[key].is_string()) throw InputError(where + "." + key + ": expected a string");
    return j[key].get<std::string>();
  };
  LogReading g;
  try {
    g.gyro_units = text("gyro_units", g.gyro_units);
    parse_gyro_units(g.gyro_units);
    g.accel_units = text("accel_units", g.accel_units);
    parse_accel_units(g.accel_units);
    g.time_units = text("time_units", g.time_units);
    parse_time_units(g.time_units);
    g.accel_sign = text("accel_sign", g.accel_sign);
    parse_accel_sign(g.accel_sign);
    g.gyro_axes = parse_axis_map(text("gyro_axes", "x,y,z"), "gyro_axes");
    g.accel_axes = parse_axis_map(text("accel_axes", "x,y,z"), "accel_axes");
    g.mag_axes = parse_axis_map(text("mag_axes", "x,y,z"), "mag_axes");
    g.forward = text("forward", g.forward);
    parse_forward(g.forward);
    if (j.contains("columns")) {
      if (!j["columns"].is_object()) throw InputError("columns: expected an object");
      for (auto it = j["columns"].begin(); it != j["columns"].end(); ++it) {
        if (!it.value().is_string()) throw InputError("columns: expected strings");
        g.columns[it.key()] = it.value().get<std::string>();
      }
    }
  } catch (const InputError& e) {
    throw InputError(where + ": " + e.what());
  }
  return g;
}

json firmware_json(const FirmwareOrientation& f) {
  json settings = json::object();
  for (const auto& [k, v] : f.settings) settings[k] = v;
  json j = {{"name", f.firmware}, {"slot", f.slot}, {"settings", settings}, {"logged_orientation", matrix_json(f.logged)}};
  if (f.external >= 0) j["external"] = f.external;
  if (!f.unsupported.empty()) j["unsupported"] = f.unsupported;
  return j;
}

FirmwareOrientation firmware_from_json(const json& j, const std::string& name) {
  const auto bad = [&](const std::string& what) { return InputError(name + ": field \"firmware\": " + what); };
  if (!j.is_object() || !j.contains("name") || !j["name"].is_string()) throw bad("expected an object with \"name\"");
  FirmwareOrientation f;
  f.firmware = j["name"].get<std::string>();
  if (f.firmware != "ardupilot" && f.firmware != "px4") throw bad("\"name\" must be \"ardupilot\" or \"px4\"");
  if (!j.contains("slot") || !j["slot"].is_number_integer() || j["slot"].get<long long>() < 0 || j["slot"].get<long long>() > 3)
    throw bad("\"slot\": expected an integer 0 to 3");
  f.slot = j["slot"].get<int>();
  if (j.contains("external")) {
    if (!j["external"].is_number_integer()) throw bad("\"external\" is not an integer");
    f.external = j["external"].get<int>();
  }
  if (j.contains("settings")) {
    if (!j["settings"].is_object()) throw bad("\"settings\" is not an object");
    for (auto it = j["settings"].begin(); it != j["settings"].end(); ++it) {
      if (!it.value().is_number()) throw bad("setting \"" + it.key() + "\" is not a number");
      f.settings[it.key()] = it.value().get<double>();
    }
  }
  const json& m = j.contains("logged_orientation") ? j["logged_orientation"] : json();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      if (!m.is_array() || m.size() != 3 || !m[r].is_array() || m[r].size() != 3 || !m[r][c].is_number())
        throw bad("\"logged_orientation\": expected 3 rows of 3 numbers");
      f.logged(r, c) = m[r][c].get<double>();
    }
  if (!(f.logged * f.logged.transpose()).isIdentity(1e-6) || !(f.logged.determinant() > 0))
    throw bad("\"logged_orientation\" is not a rotation matrix");
  if (j.contains("unsupported")) {
    if (!j["unsupported"].is_string()) throw bad("\"unsupported\" is not a string");
    f.unsupported = j["unsupported"].get<std::string>();
  }
  return f;
}

}  // namespace

std::string calibration_to_json(const CalibrationResult& r, const std::string& extra_json_object) {
  json j;
  j["format"] = "ironcal.calibration.v1";
  j["method"] = to_string(r.method);
  j["S"] = matrix_json(r.S);
  j["soft_iron"] = matrix_json(r.k);
  j["hard_iron"] = vec_json(r.b);
  if (r.has_field) {
    j["initial_heading_deg"] = rad2deg(r.heading0);
    j["inclination_deg"] = rad2deg(r.inclination);
  }
  j["horizontal_field"] = r.horizontal_field;
  json u = json::object();
  if (r.heading0_sigma) u["initial_heading_deg"] = rad2deg(*r.heading0_sigma);
  if (r.inclination_sigma) u["inclination_deg"] = rad2deg(*r.inclination_sigma);
  if (r.S_sigma) u["S"] = matrix_json(*r.S_sigma);
  if (r.gyro_bias_sigma) u["gyro_bias_rad_s"] = vec_json(*r.gyro_bias_sigma);
  j["uncertainty_1sigma"] = u;
  if (r.gyro_bias) j["gyro_bias_rad_s"] = vec_json(*r.gyro_bias);
  j["residual_rms"] = r.residual_rms;
  j["samples_used"] = r.samples_used;
  json d = json::object();
  d["samples_rejected"] = r.samples_rejected;
  json ranges = json::array();
  for (const TimeRange& tr : r.rejected_ranges) ranges.push_back({{"from_s", tr.from}, {"to_s", tr.to}, {"samples", tr.samples}});
  d["rejected_ranges"] = ranges;
  if (r.change_detection_ran) {
    json changes = json::array(), segments = json::array();
    for (double t : r.distortion.changes) changes.push_back({{"t_s", t}});
    for (const DistortionSegment& s : r.distortion.segments)
      segments.push_back({{"from_s", s.from}, {"to_s", s.to}, {"hard_iron", vec_json(s.b)}, {"samples", s.samples},
                          {"calibratable", s.calibratable}});
    d["distortion_changes"] = changes;
    if (!segments.empty()) d["segments"] = segments;
    if (r.segment_used) d["segment_used"] = {{"from_s", r.segment_used->from}, {"to_s", r.segment_used->to}};
  }
  if (!r.weakest_parameters.empty()) {
    d["weakest_parameters"] = r.weakest_parameters;
    d["information_condition"] = r.information_condition;
  }
  d["static_period_s"] = r.static_period_s;
  if (!r.attitude_source.chosen.empty()) {
    const AttitudeSourceRecord& a = r.attitude_source;
    json as = {{"chosen", a.chosen}, {"reason", a.reason}};
    if (a.imu_rate_hz > 0) as["imu_rate_hz"] = a.imu_rate_hz;
    if (a.windows > 0) {
      as["windows"] = a.windows;
      as["window_s"] = a.window_s;
      as["gyro_vs_log_rotation_rms_deg"] = a.rotation_rms_deg;
      as["gyro_vs_log_tilt_rms_deg"] = a.tilt_rms_deg;
    }
    d["attitude_source"] = as;
  }
  if (std::isfinite(r.noise_at_rest)) d["magnetometer_noise_at_rest"] = r.noise_at_rest;
  if (!r.limited_by.empty()) d["limited_by"] = r.limited_by;
  d["quality"] = r.poor ? "poor" : r.marginal ? "marginal" : "ok";
  if (r.method == Method::Refined) d["downweighted_s"] = r.downweighted_s;
  d["iterations"] = r.iterations;
  d["warnings"] = r.warnings;
  d["notes"] = r.notes;
  j["diagnostics"] = d;
  j["log"] = r.log_path;
  j["field_units"] = r.field_units;
  if (!r.source.empty()) j["source"] = r.source;
  if (r.instance >= 0) j["instance"] = r.instance;
  if (r.device_id) j["device_id"] = *r.device_id;
  if (r.current) {  // b(t) = b + c·I: the raw field is corrected to m − c·I before S applies
    const CurrentCoupling& c = *r.current;
    j["current_coupling"] = {{"per_ampere", {c.per_ampere.x(), c.per_ampere.y(), c.per_ampere.z()}},
                             {"sigma", {c.sigma.x(), c.sigma.y(), c.sigma.z()}},
                             {"units", r.field_units + "/A"},
                             {"current_range_a", {c.amps_min, c.amps_max}},
                             {"iterations", c.iterations}};
  }
  j["log_reading"] = log_reading_json(r.reading, r.field_units);
  if (r.firmware) j["firmware"] = firmware_json(*r.firmware);
  if (r.model_total_field_tesla) j["field_model"] = {{"total_intensity_uT", *r.model_total_field_tesla * 1e6}};
  if (r.prior) j["prior"] = {{"source", r.prior->source}, {"kept", r.prior->kept}, {"changed", r.prior->changed}};
  if (r.gyro_scale_correction) {  // the gyro's rate times (1 + δs) is the rate
    j["gyro_scale_correction"] = *r.gyro_scale_correction;
    if (r.gyro_scale_correction_sigma) j["uncertainty_1sigma"]["gyro_scale_correction"] = *r.gyro_scale_correction_sigma;
  }
  if (r.gyro_rate_correction) {  // the rate is (I + E)× the gyro's
    j["gyro_rate_correction"] = matrix_json(*r.gyro_rate_correction);
    if (r.gyro_rate_correction_sigma) j["uncertainty_1sigma"]["gyro_rate_correction"] = matrix_json(*r.gyro_rate_correction_sigma);
  }
  if (r.magnetometer_time_offset_s) {  // the sample stamped t was measured at t − offset
    j["magnetometer_time_offset_s"] = *r.magnetometer_time_offset_s;
    if (r.magnetometer_time_offset_sigma_s)
      j["uncertainty_1sigma"]["magnetometer_time_offset_s"] = *r.magnetometer_time_offset_sigma_s;
  }
  const json extra = json::parse(extra_json_object);
  for (auto it = extra.begin(); it != extra.end(); ++it) j[it.key()] = it.value();
  return j.dump(2) + "\n";
}

CalibrationFile calibration_from_json(const std::string& text, const std::string& name) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception&) {
    throw InputError(name + ": not valid JSON");
  }
  if (!j.is_object()) throw InputError(name + ": not a calibration (expected a JSON object)");
  if (!j.contains("format") || !j["format"].is_string() || j["format"] != "ironcal.calibration.v1")
    throw InputError(name + ": field \"format\": expected \"ironcal.calibration.v1\"");
  CalibrationFile c;
  if (j.contains("method") && !j["method"].is_string()) throw InputError(name + ": field \"method\" is not a string");
  c.method = j.value("method", std::string("unknown"));
  const json& S = j.contains("S") ? j["S"] : json();
  if (!S.is_array() || S.size() != 3) throw InputError(name + ": field \"S\": expected 3 rows of 4 numbers");
  for (int r = 0; r < 3; ++r) {
    if (!S[r].is_array() || S[r].size() != 4) throw InputError(name + ": field \"S\": row " + std::to_string(r + 1) + " must hold 4 numbers");
    for (int col = 0; col < 4; ++col) {
      if (!S[r][col].is_number()) throw InputError(name + ": field \"S\": entry (" + std::to_string(r + 1) + "," + std::to_string(col + 1) + ") is not a number");
      c.S(r, col) = S[r][col].get<double>();
    }
  }
  if (!c.S.allFinite()) throw InputError(name + ": field \"S\": non-finite entry");
  auto number = [&](const char* key) -> std::optional<double> {
    if (!j.contains(key)) return std::nullopt;
    if (!j[key].is_number()) throw InputError(name + ": field \"" + key + "\" is not a number");
    return j[key].get<double>();
  };
  if (auto h = number("initial_heading_deg")) c.heading0 = deg2rad(*h);
  if (auto i = number("inclination_deg")) c.inclination = deg2rad(*i);
  c.horizontal_field = number("horizontal_field");
  if (j.contains("field_units")) {
    if (!j["field_units"].is_string()) throw InputError(name + ": field \"field_units\" is not a string");
    c.field_units = j["field_units"].get<std::string>();
  }
  if (j.contains("instance")) {
    if (!j["instance"].is_number_integer() || j["instance"].get<long long>() < 0 || j["instance"].get<long long>() > 255)
      throw InputError(name + ": field \"instance\": expected an integer 0 to 255");
    c.instance = j["instance"].get<int>();
  }
  if (j.contains("device_id")) {
    if (!j["device_id"].is_number_unsigned() || j["device_id"].get<unsigned long long>() > 0xFFFFFFFFull)
      throw InputError(name + ": field \"device_id\": expected an unsigned 32-bit integer");
    c.device_id = j["device_id"].get<std::uint32_t>();
  }
  if (j.contains("current_coupling")) {
    const json& cc = j["current_coupling"];
    const json per = cc.is_object() && cc.contains("per_ampere") ? cc["per_ampere"] : json();
    if (!per.is_array() || per.size() != 3 || !per[0].is_number() || !per[1].is_number() || !per[2].is_number())
      throw InputError(name + ": field \"current_coupling\": expected {\"per_ampere\": [3 numbers], ...}");
    c.current_per_ampere = Eigen::Vector3d(per[0].get<double>(), per[1].get<double>(), per[2].get<double>());
  }
  if (j.contains("log_reading")) c.reading = log_reading_from_json(j["log_reading"], name);
  if (j.contains("firmware")) c.firmware = firmware_from_json(j["firmware"], name);
  if (j.contains("diagnostics") && j["diagnostics"].is_object() && j["diagnostics"].contains("quality")) {
    if (!j["diagnostics"]["quality"].is_string()) throw InputError(name + ": field \"diagnostics.quality\" is not a string");
    c.quality = j["diagnostics"]["quality"].get<std::string>();
  }
  if (j.contains("predicted_heading_error_deg") && j["predicted_heading_error_deg"].is_object()) {
    const json& p = j["predicted_heading_error_deg"];
    std::array<double, 3> deg{};
    bool all = true;
    for (int t = 0; t < 3; ++t) {  // tilts 0/30/60°, as calibration_to_json writes them
      const std::string key = std::to_string(30 * t);
      all = all && p.contains(key) && p[key].is_number();
      if (all) deg[t] = p[key].get<double>();
    }
    if (all) c.predicted_heading_error_deg = deg;
  }
  if (j.contains("field_model")) {
    const json& fm = j["field_model"];
    if (!fm.is_object() || !fm.contains("total_intensity_uT") || !fm["total_intensity_uT"].is_number() ||
        !(fm["total_intensity_uT"].get<double>() > 0))
      throw InputError(name + ": field \"field_model\": expected {\"total_intensity_uT\": a positive number}");
    c.model_total_field_tesla = fm["total_intensity_uT"].get<double>() * 1e-6;
  }
  if (auto tau = number("magnetometer_time_offset_s")) {
    if (!(std::abs(*tau) <= 1)) throw InputError(name + ": field \"magnetometer_time_offset_s\": expected seconds within ±1");
    c.magnetometer_time_offset_s = *tau;
  }
  return c;
}

CalibrationFile read_calibration(const std::string& path) { return calibration_from_json(read_file(path), path); }

}  // namespace ironcal::app
