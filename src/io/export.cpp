#include "io/export.hpp"

#include "ironcal/conventions.hpp"
#include "util/errors.hpp"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

namespace ironcal::app {

namespace {

constexpr double kPi = 3.14159265358979323846;

std::string num(double v) {  // round-trips a float parameter
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.9g", v);
  return buf;
}

std::string units_name(FieldUnits u) {
  switch (u) {
    case FieldUnits::MilliGauss: return "mGauss";
    case FieldUnits::Gauss: return "gauss";
    case FieldUnits::MicroTesla: return "uT";
  }
  return "?";
}

double per_gauss(FieldUnits u) {
  switch (u) {
    case FieldUnits::MilliGauss: return 1000;
    case FieldUnits::Gauss: return 1;
    case FieldUnits::MicroTesla: return 100;
  }
  return 1;
}

/// What a firmware with a symmetric matrix holds: P/det_scale and offsets in its unit.
struct Symmetric {
  Eigen::Matrix3d M;
  Eigen::Vector3d b;  ///< hard iron, firmware units
};

Symmetric symmetric_part(const SymmetricSplit& s, double unit) {
  return {s.P / s.det_scale, s.hard_iron * unit};
}

/// Below this the rotation is rounding, not a misalignment: nothing to hold or report.
constexpr double kRotationShownDeg = 0.01;

std::string rotation_deg_text(const SymmetricSplit& s) { return num(std::round(s.rotation_deg * 1000) / 1000); }

/// The rotation a symmetric matrix drops, the heading error it leaves, and the nearest fixed
/// orientation step (both firmwares' enums hold 45°/90° steps only).
std::string rotation_note(const SymmetricSplit& s, const ExportOptions& opt, const char* orient_param) {
  std::ostringstream o;
  const Eigen::Vector3d& a = s.rotation_axis;
  const double inclination = opt.inclination.value_or(60 * kPi / 180);
  o << "residual rotation " << rotation_deg_text(s) << " deg about [" << num(a.x()) << " "
    << num(a.y()) << " " << num(a.z()) << "] is left out (the firmware's soft-iron matrix is symmetric): it leaves up to "
    << num(std::round(heading_error_left_deg(s.R, inclination) * 100) / 100) << " deg of heading error level (inclination "
    << num(std::round(inclination * 180 / kPi * 10) / 10) << " deg)";
  const double step = std::round(s.rotation_deg / 45.0) * 45.0;
  Eigen::Index axis;
  const bool principal = a.cwiseAbs().maxCoeff(&axis) > std::cos(5 * kPi / 180);
  if (step > 0 && std::abs(s.rotation_deg - step) < 3 && principal)
    o << "; it is within 3 deg of " << num(step) << " deg about " << (a(axis) < 0 ? "-" : "+") << char('x' + axis)
      << ": check " << orient_param << " (it holds 45/90 deg steps)";
  else
    o << "; " << orient_param << " holds only 45/90 deg steps, none close to it";
  return o.str();
}

void check_instance(const ExportOptions& opt) {
  const int max = opt.format == ExportFormat::ArduPilot ? 2 : 3;  // COMPASS_OFS..OFS3; CAL_MAG0..3
  if (opt.instance < 0 || opt.instance > max)
    throw InputError("--instance " + std::to_string(opt.instance) + ": expected 0 to " + std::to_string(max));
}

std::string px4_name(int instance, const char* what) {
  return "CAL_MAG" + std::to_string(instance) + "_" + what;
}

/// Both firmwares store the same 9 numbers: 3 offsets, 3 diagonals, 3 off-diagonals (01, 02, 12).
ParamMap ardupilot_params(const Symmetric& s, int i) {
  return {{ardupilot_compass_param("OFS", i, "X"), -s.b.x()},      {ardupilot_compass_param("OFS", i, "Y"), -s.b.y()},
          {ardupilot_compass_param("OFS", i, "Z"), -s.b.z()},      {ardupilot_compass_param("DIA", i, "X"), s.M(0, 0)},
          {ardupilot_compass_param("DIA", i, "Y"), s.M(1, 1)},     {ardupilot_compass_param("DIA", i, "Z"), s.M(2, 2)},
          {ardupilot_compass_param("ODI", i, "X"), s.M(0, 1)},     {ardupilot_compass_param("ODI", i, "Y"), s.M(0, 2)},
          {ardupilot_compass_param("ODI", i, "Z"), s.M(1, 2)},     {ardupilot_compass_param("SCALE", i, ""), 1.0}};
}

ParamMap px4_params(const Symmetric& s, int i) {
  return {{px4_name(i, "XOFF"), s.b.x()},     {px4_name(i, "YOFF"), s.b.y()},     {px4_name(i, "ZOFF"), s.b.z()},
          {px4_name(i, "XSCALE"), s.M(0, 0)}, {px4_name(i, "YSCALE"), s.M(1, 1)}, {px4_name(i, "ZSCALE"), s.M(2, 2)},
          {px4_name(i, "XODIAG"), s.M(0, 1)}, {px4_name(i, "YODIAG"), s.M(0, 2)}, {px4_name(i, "ZODIAG"), s.M(1, 2)}};
}

std::string header_lines(const char* c, const SymmetricSplit& s, const ExportOptions& opt, FieldUnits fw) {
  std::ostringstream o;
  o << c << " ironcal export of " << opt.source << "\n"
    << c << " soft-iron matrix scaled to determinant 1 (divided by " << num(s.det_scale)
    << "), so the corrected field keeps the raw magnitude; offsets in " << units_name(fw) << " (raw log in "
    << units_name(opt.raw_units) << ")\n";
  return o.str();
}

double px4_value(const ParamMap& p, int i, const char* what) { return p.at(px4_name(i, what)); }

}  // namespace

ExportFormat parse_export_format(const std::string& s) {
  if (s == "ardupilot") return ExportFormat::ArduPilot;
  if (s == "px4") return ExportFormat::Px4;
  if (s == "qgc") return ExportFormat::Qgc;
  if (s == "c-header") return ExportFormat::CHeader;
  throw InputError("--format: expected ardupilot, px4, qgc or c-header, got \"" + s + "\"");
}

FieldUnits parse_field_units(const std::string& s) {
  if (s == "mGauss") return FieldUnits::MilliGauss;
  if (s == "gauss") return FieldUnits::Gauss;
  if (s == "uT") return FieldUnits::MicroTesla;
  throw InputError("--field-units: expected mGauss, gauss or uT, got \"" + s + "\"");
}

FieldUnits native_units(ExportFormat f) {
  return f == ExportFormat::ArduPilot ? FieldUnits::MilliGauss : FieldUnits::Gauss;
}

double unit_factor(FieldUnits from, FieldUnits to) { return per_gauss(to) / per_gauss(from); }

SymmetricSplit split_symmetric(const Eigen::Matrix<double, 3, 4>& S) {
  const Eigen::Matrix3d kinv = S.rightCols<3>();
  const double det = kinv.determinant();
  if (!(std::abs(det) > 1e-12 * std::pow(kinv.norm(), 3)))
    throw InputError("S: its 3x3 part is singular, so it has no firmware form");
  if (det < 0) throw InputError("S: its 3x3 part has a negative determinant (an axis is flipped): map the axes first");
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(kinv, Eigen::ComputeFullU | Eigen::ComputeFullV);
  SymmetricSplit s;
  s.R = svd.matrixU() * svd.matrixV().transpose();
  s.P = svd.matrixV() * svd.singularValues().asDiagonal() * svd.matrixV().transpose();
  s.hard_iron = -kinv.partialPivLu().solve(S.col(0));
  s.det_scale = std::cbrt(det);
  const Eigen::AngleAxisd aa(s.R);
  s.rotation_deg = aa.angle() * 180 / kPi;
  if (aa.angle() > 1e-12) s.rotation_axis = aa.axis();
  return s;
}

double heading_error_left_deg(const Eigen::Matrix3d& R, double inclination) {
  // The firmware's field is Rᵀ times the true body field: its heading error at each heading of a
  // level device (conventions.hpp).
  const Eigen::Vector3d field = earth_field(1.0, inclination);
  double worst = 0;
  for (int d = 0; d < 360; ++d) {
    const Eigen::Quaterniond q = heading_quat(d * kPi / 180);
    worst = std::max(worst, std::abs(heading_error<double>(q, R.transpose() * (q.conjugate() * field))));
  }
  return worst * 180 / kPi;
}

namespace {

/// ArduPilot with COMPASS_ORIENTn = 101: rotate_field applies C before correct_field, so
/// IRON·(C·raw + OFS) = k⁻¹(raw − b) with C = R, IRON = R·P·Rᵀ, OFS = −R·b (k⁻¹ = R·P).
ExportResult ardupilot_text(const SymmetricSplit& s, const ExportOptions& opt) {
  const double u = unit_factor(opt.raw_units, FieldUnits::MilliGauss);
  const bool rotated = s.rotation_deg > kRotationShownDeg, custom = rotated && opt.ardupilot_custom_rotation;
  const Eigen::Matrix3d C = custom ? s.R : Eigen::Matrix3d::Identity();
  Symmetric sym = symmetric_part(s, u);
  sym.M = C * sym.M * C.transpose();
  sym.b = C * sym.b;
  ExportResult r;
  std::string text = header_lines("#", s, opt, FieldUnits::MilliGauss) +
                     "# order of AP_Compass_Backend: rotate_field (COMPASS_ORIENT), then correct_field: offsets added, SCALE, the matrix\n";
  ParamMap params = ardupilot_params(sym, opt.instance);
  const std::string orient = ardupilot_compass_param("ORIENT", opt.instance, "");
  if (custom) {
    const Eigen::Vector3d rpy = ardupilot_euler_angles(C) * (180 / kPi);
    params[orient] = kArduPilotCustomRotation1;
    params["CUST_ROT_ENABLE"] = 1;
    params["CUST_ROT1_ROLL"] = rpy.x();
    params["CUST_ROT1_PITCH"] = rpy.y();
    params["CUST_ROT1_YAW"] = rpy.z();
    const std::string note = orient + " = 101 holds the magnetometer's " + rotation_deg_text(s) +
                             " deg rotation to the IMU (CUST_ROT1_*, ArduPilot 4.2 or later): the firmware applies it to an "
                             "external compass only (" + (opt.instance ? "COMPASS_EXTERN" + std::to_string(opt.instance + 1) : std::string("COMPASS_EXTERNAL")) +
                             " = 1 or 2); for an internal compass export with --no-custom-rotation";
    text += "# " + note + "\n# CUST_ROT1 replaces the orientation the log was recorded with, taken as 0 (None)\n";
    r.warnings.push_back(note);
  } else if (rotated) {
    const std::string note = rotation_note(s, opt, "COMPASS_ORIENT") +
                             (opt.ardupilot_custom_rotation ? "" : " (an external compass could hold it: drop --no-custom-rotation)");
    text += "# warning: " + note + "\n";
    r.warnings.push_back(note);
  }
  if (sym.b.cwiseAbs().maxCoeff() > 1800)  // AP_COMPASS_OFFSETS_MAX_DEFAULT (COMPASS_OFFS_MAX)
    r.out_of_range.push_back("an offset of " + num(sym.b.cwiseAbs().maxCoeff()) +
                             " mGauss exceeds 1800, the default COMPASS_OFFS_MAX: ArduPilot's arming check refuses it");
  if (opt.current_per_ampere) {
    // correct_field (ArduPilot ≥ 3.5) adds MOT·current after the matrix: MOT·I = −IRON·C·c·I.
    const Eigen::Vector3d mot = -sym.M * (C * (*opt.current_per_ampere * u));
    const char* axes[3] = {"X", "Y", "Z"};
    for (int k = 0; k < 3; ++k) params[ardupilot_compass_param("MOT", opt.instance, axes[k])] = mot[k];
    params["COMPASS_MOTCT"] = 2;  // AP_COMPASS_MOT_COMP_CURRENT
    text += "# COMPASS_MOT*: mGauss per ampere of battery current, added after the matrix (COMPASS_MOTCT = 2)\n";
  }
  for (const auto& [name, value] : params) text += name + "," + num(value) + "\n";
  r.text = text;
  return r;
}

void px4_range_check(const Symmetric& sym, ExportResult& r) {
  for (int k = 0; k < 3; ++k)
    if (!(sym.M(k, k) >= 0.1 && sym.M(k, k) <= 3.0))  // CAL_MAGn_*SCALE min/max, sensors/module.yaml
      r.out_of_range.push_back(std::string("CAL_MAG ") + char('X' + k) + "SCALE " + num(sym.M(k, k)) +
                           " is outside PX4's range 0.1 to 3.0");
}

ExportResult px4_text(const SymmetricSplit& s, const ExportOptions& opt, bool qgc) {
  const Symmetric sym = symmetric_part(s, unit_factor(opt.raw_units, FieldUnits::Gauss));
  ExportResult r;
  // CAL_MAGn_ROT takes the Rotation enum only (src/lib/conversion/rotation.h: no custom entry;
  // Magnetometer::ParametersUpdate resets values >= ROTATION_MAX), so R is left out.
  const std::string note = rotation_note(s, opt, "CAL_MAGn_ROT");
  if (s.rotation_deg > kRotationShownDeg) r.warnings.push_back(note);
  px4_range_check(sym, r);
  std::ostringstream o;
  if (qgc)  // QGroundControl ParameterManager::writeParametersToStream layout
    o << "# Onboard parameters for Vehicle 1\n#\n";
  o << header_lines("#", s, opt, FieldUnits::Gauss);
  o << "# order of calibration::Magnetometer::Correct: rotation * (scale * (raw - offset))\n";
  o << "# CAL_MAG" << opt.instance << "_ID must already hold this magnetometer's device id\n";
  if (s.rotation_deg > kRotationShownDeg) o << "# warning: " << note << "\n";
  ParamMap params = px4_params(sym, opt.instance);
  if (opt.current_per_ampere) {
    // Magnetometer::Correct adds power·COMP to the raw field, power = battery current in kA
    // (VehicleMagnetometer: current_a / 1000); type 2 = battery_status instance 0.
    const Eigen::Vector3d comp = -(*opt.current_per_ampere) * unit_factor(opt.raw_units, FieldUnits::Gauss) * 1000;
    params[px4_name(opt.instance, "XCOMP")] = comp.x();
    params[px4_name(opt.instance, "YCOMP")] = comp.y();
    params[px4_name(opt.instance, "ZCOMP")] = comp.z();
    params["CAL_MAG_COMP_TYP"] = 2;
    o << "# CAL_MAG" << opt.instance << "_*COMP: gauss per kA of battery current (CAL_MAG_COMP_TYP = 2)\n";
  }
  if (qgc) o << "#\n# Vehicle-Id Component-Id Name Value Type\n";
  for (const auto& [name, value] : params) {
    if (qgc)
      o << "1\t1\t" << name << "\t" << num(value) << "\t9\n";  // 9 = MAV_PARAM_TYPE_REAL32
    else
      o << "param set " << name << " " << num(value) << "\n";
  }
  r.text = o.str();
  return r;
}

std::string c_float(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.9ef", v);
  return buf;
}

ExportResult c_header_text(const Eigen::Matrix<double, 3, 4>& S, const ExportOptions& opt) {
  std::ostringstream o;
  o << "/* ironcal export of " << opt.source << ".\n"
    << " * m_body = S[:,0] + S[:,1:4] * m_raw (ironcal eq. 2), in the raw log's units ("
    << units_name(opt.raw_units) << "). The full S: no symmetric-matrix limitation. */\n"
    << "#ifndef IRONCAL_CALIBRATION_H\n#define IRONCAL_CALIBRATION_H\n\n"
    << "static const float ironcal_S[3][4] = {\n";
  for (int i = 0; i < 3; ++i) {
    o << "    {";
    for (int j = 0; j < 4; ++j) o << c_float(S(i, j)) << (j < 3 ? ", " : "");
    o << "}" << (i < 2 ? "," : "") << "\n";
  }
  o << "};\n\n"
    << "static inline void ironcal_apply(const float raw[3], float out[3]) {\n"
    << "    for (int i = 0; i < 3; ++i)\n"
    << "        out[i] = ironcal_S[i][0] + ironcal_S[i][1] * raw[0] + ironcal_S[i][2] * raw[1] + ironcal_S[i][3] * raw[2];\n"
    << "}\n";
  if (opt.current_per_ampere) {
    const Eigen::Vector3d& c = *opt.current_per_ampere;
    o << "\n/* b(t) = b + c*I(t): the raw field follows the battery current I (A); take c*I off first. */\n"
      << "static const float ironcal_c[3] = {" << c_float(c.x()) << ", " << c_float(c.y()) << ", " << c_float(c.z()) << "};\n\n"
      << "static inline void ironcal_apply_with_current(const float raw[3], float amps, float out[3]) {\n"
      << "    const float m[3] = {raw[0] - ironcal_c[0] * amps, raw[1] - ironcal_c[1] * amps, raw[2] - ironcal_c[2] * amps};\n"
      << "    ironcal_apply(m, out);\n"
      << "}\n";
  }
  o << "\n#endif /* IRONCAL_CALIBRATION_H */\n";
  return {o.str(), {}, {}};
}

}  // namespace

ExportResult export_calibration(const Eigen::Matrix<double, 3, 4>& S, const ExportOptions& opt) {
  if (opt.format == ExportFormat::CHeader) return c_header_text(S, opt);
  check_instance(opt);
  const SymmetricSplit s = split_symmetric(S);
  if (opt.format == ExportFormat::ArduPilot) return ardupilot_text(s, opt);
  return px4_text(s, opt, opt.format == ExportFormat::Qgc);
}

// PX4: EKF2_MAG_DELAY (ms, 0 to 300, float, reboot required; src/modules/ekf2/params_magnetometer.yaml)
// is subtracted from each sample's stamp (EstimatorInterface::setMagData, estimator_interface.cpp):
// the same sign as the offset. ArduPilot EKF3 has no parameter: magDelay_ms = 60 is a constant
// of NavEKF3 (AP_NavEKF3.h), subtracted in NavEKF3_core::readMagData.
void add_magnetometer_time_offset(ExportFormat format, double offset_s, ExportResult& r) {
  const double ms = offset_s * 1000, rounded = std::round(ms * 10) / 10;  // the parameter's one decimal
  char text[320];
  if (format == ExportFormat::Px4 || format == ExportFormat::Qgc) {
    const double delay = std::clamp(rounded, 0.0, 300.0);  // the parameter's range
    if (delay != rounded)
      r.warnings.push_back("the magnetometer time offset " + num(rounded) + " ms is outside EKF2_MAG_DELAY's 0 to 300 ms: " +
                           num(delay) + " written");
    std::snprintf(text, sizeof text, "# EKF2_MAG_DELAY: the magnetometer's time offset to the IMU, %.1f ms (reboot required)\n%s",
                  ms, format == ExportFormat::Qgc ? "1\t1\tEKF2_MAG_DELAY\t" : "param set EKF2_MAG_DELAY ");
    r.text += text + num(delay) + (format == ExportFormat::Qgc ? "\t9\n" : "\n");
  } else if (format == ExportFormat::ArduPilot) {
    std::snprintf(text, sizeof text,
                  "# magnetometer time offset to the IMU %.1f ms: ArduPilot's EKF3 has no parameter for it (its "
                  "magnetometer delay is a fixed 60 ms)\n",
                  ms);
    r.text += text;
  } else {  // C header: before its closing guard
    std::snprintf(text, sizeof text,
                  "/* The sample stamped t was measured at t - this (s): pair it with the attitude then. */\n"
                  "static const float ironcal_mag_time_offset_s = %.9ef;\n\n",
                  offset_s);
    const size_t end = r.text.rfind("#endif");
    r.text.insert(end == std::string::npos ? r.text.size() : end, text);
  }
}

Eigen::Vector3d px4_apply(const ParamMap& p, int i, const Eigen::Vector3d& raw) {
  const Eigen::Vector3d off(px4_value(p, i, "XOFF"), px4_value(p, i, "YOFF"), px4_value(p, i, "ZOFF"));
  const double xo = px4_value(p, i, "XODIAG"), yo = px4_value(p, i, "YODIAG"), zo = px4_value(p, i, "ZODIAG");
  Eigen::Matrix3d scale;
  scale << px4_value(p, i, "XSCALE"), xo, yo, xo, px4_value(p, i, "YSCALE"), zo, yo, zo, px4_value(p, i, "ZSCALE");
  return scale * (raw - off);
}

}  // namespace ironcal::app
