#include "io/export.hpp"

#include "io/rotation_tables.hpp"
#include "ironcal/conventions.hpp"
#include "util/errors.hpp"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <sstream>

namespace ironcal::app {

namespace {

constexpr double kPi = 3.14159265358979323846;

std::string param_number(double v) {  // round-trips a float parameter, and an integer one exactly
  char buf[40];
  std::snprintf(buf, sizeof buf, v == std::round(v) && std::abs(v) < 1e15 ? "%.0f" : "%.9g", v);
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

std::string rotation_deg_text(const SymmetricSplit& s) { return param_number(std::round(s.rotation_deg * 1000) / 1000); }

/// The rotation a symmetric matrix drops, the heading error it leaves, and the nearest fixed
/// orientation step (both firmwares' enums hold 45°/90° steps only).
std::string rotation_note(const SymmetricSplit& s, const ExportOptions& opt, const char* orient_param) {
  std::ostringstream o;
  const Eigen::Vector3d& a = s.rotation_axis;
  const double inclination = opt.inclination.value_or(60 * kPi / 180);
  o << "residual rotation " << rotation_deg_text(s) << " deg about [" << param_number(a.x()) << " "
    << param_number(a.y()) << " " << param_number(a.z()) << "] is left out (the firmware's soft-iron matrix is symmetric): it leaves up to "
    << param_number(std::round(heading_error_left_deg(s.R, inclination) * 100) / 100) << " deg of heading error level (inclination "
    << param_number(std::round(inclination * 180 / kPi * 10) / 10) << " deg)";
  const double step = std::round(s.rotation_deg / 45.0) * 45.0;
  Eigen::Index axis;
  const bool principal = a.cwiseAbs().maxCoeff(&axis) > std::cos(5 * kPi / 180);
  if (step > 0 && std::abs(s.rotation_deg - step) < 3 && principal)
    o << "; it is within 3 deg of " << param_number(step) << " deg about " << (a(axis) < 0 ? "-" : "+") << char('x' + axis)
      << ": check " << orient_param << " (it holds 45/90 deg steps)";
  else
    o << "; " << orient_param << " holds only 45/90 deg steps, none close to it";
  return o.str();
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

/// One compass's part of a parameter file.
struct CompassPart {
  ParamMap params;
  std::vector<std::string> comments;  ///< header lines, without the comment mark
  bool custom = false;                ///< holds a CUST_ROTk rotation (needs CUST_ROT_ENABLE and reboots)
  ExportResult result;                ///< warnings and out_of_range (text unused)
};

double setting(const ExportOptions& opt, const std::string& name, double fallback) {
  if (!opt.firmware) return fallback;
  const auto it = opt.firmware->settings.find(name);
  return it == opt.firmware->settings.end() ? fallback : it->second;
}

void check_orientation_known(const ExportOptions& opt) {
  if (opt.firmware && !opt.firmware->unsupported.empty())
    throw InputError(opt.source + ": " + opt.firmware->unsupported + ": the exported rotation cannot be composed with it");
}

/// The rotation the firmware will leave between its field and ironcal's (body = Q·firmware's),
/// as a warning with the heading error it leaves.
void residual_warning(const Eigen::Matrix3d& Q, const std::string& what, const ExportOptions& opt, CompassPart& part) {
  const double deg = rotation_angle_deg(Q);
  if (deg <= kRotationShownDeg) return;
  const double inclination = opt.inclination.value_or(60 * kPi / 180);
  // A firmware log's body axes are FRD; heading_error_left_deg takes ironcal's (x right, y
  // forward, z up): v_frd = D·v, D a half turn about (1, 1, 0)/√2.
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  if (opt.firmware) D << 0, 1, 0, 1, 0, 0, 0, 0, -1;
  const double heading = heading_error_left_deg(D.transpose() * Q * D, inclination);
  const std::string w = what + ": a rotation of " + param_number(std::round(deg * 1000) / 1000) +
                        " deg is left out; it leaves up to " + param_number(std::round(heading * 100) / 100) +
                        " deg of heading error level (inclination " + param_number(std::round(inclination * 180 / kPi * 10) / 10) + " deg)";
  part.comments.push_back("warning: " + w);
  part.result.warnings.push_back(w);
}

}  // namespace

int ardupilot_custom_rotation_for(int slot, const ParamMap& log, const std::vector<int>& slots_in_file) {
  if (slot < 0 || slot > 1) return 0;
  const int value = kArduPilotCustomRotation1 + slot;
  const auto uses = [&](const std::string& name) {
    const auto it = log.find(name);
    return it != log.end() && it->second == value;
  };
  if (uses("AHRS_ORIENTATION")) return 0;
  for (int other = 0; other < 3; ++other)
    if (other != slot && std::find(slots_in_file.begin(), slots_in_file.end(), other) == slots_in_file.end() &&
        uses(ardupilot_compass_param("ORIENT", other, "")))
      return 0;
  return value;
}

int ardupilot_old_custom_rotation_for(int slot, const ParamMap& log, const std::vector<int>& slots_in_file) {
  if (!log.count("COMPASS_CUS_ROLL")) return 0;
  for (int s : slots_in_file)
    if (s < slot) return 0;
  for (int other = 0; other < 3; ++other) {
    const auto it = log.find(ardupilot_compass_param("ORIENT", other, ""));
    if (other != slot && it != log.end() && it->second == kArduPilotOldCustomRotation) return 0;
  }
  return kArduPilotOldCustomRotation;
}

namespace {

/// ArduPilot (AP_Compass_Backend::accumulate_sample: rotate_field, then correct_field). The log's
/// samples are r = A·m (A the rotation rotate_field applied last: COMPASS_ORIENTn, or
/// AHRS_ORIENTATION for an internal compass) and ironcal's field is k⁻¹(r − b), k⁻¹ = R·P. With
/// A' the exported last rotation and T = A'·Aᵀ the firmware gives IRON·(T·r + OFS); with
/// IRON = T·P·Tᵀ, OFS = −T·b that is ironcal's field turned by Qᵀ, Q = R·Tᵀ the residual (none
/// when A' = R·A, which a custom rotation holds).
CompassPart ardupilot_part(const SymmetricSplit& s, const ExportOptions& opt) {
  check_orientation_known(opt);
  const int slot = opt.instance;
  const std::string sfx = slot ? std::to_string(slot + 1) : "";
  const std::string orient = ardupilot_compass_param("ORIENT", slot, ""), ext = ardupilot_external_param(slot);
  CompassPart part;
  if (opt.firmware && opt.firmware->firmware != "ardupilot")
    throw InputError(opt.source + ": calibrated from a " + opt.firmware->firmware +
                     " log, whose magnetometer frame is not ArduPilot's: export it for that firmware");
  const Eigen::Matrix3d A = opt.firmware ? opt.firmware->logged : Eigen::Matrix3d::Identity();
  const int external = opt.firmware ? opt.firmware->external : -1;
  const bool internal = external == 0, forced = internal && opt.forced_external;
  if (!opt.firmware)
    part.comments.push_back("compass " + std::to_string(slot + 1) + ": the calibration records no orientation settings (a CSV log, or a calibration older than them): taken as an external compass logged with " + orient + " = 0");
  else if (external < 0)
    part.comments.push_back("compass " + std::to_string(slot + 1) + ": the log has no " + ext + ": taken as an external compass");
  Eigen::Matrix3d Anew = A;
  if (!internal || forced) {
    const Eigen::Matrix3d want = s.R * A;
    const NearestRotation fixed = nearest_rotation(ardupilot_fixed_rotations(), want);
    const ParamMap none;
    // A log with the custom rotation of before 4.2 (100) comes from a firmware without CUST_ROTk.
    bool old_firmware = false;
    for (const auto& [name, value] : opt.firmware ? opt.firmware->settings : none)
      old_firmware |= value == kArduPilotOldCustomRotation && (name == "AHRS_ORIENTATION" || name.rfind("COMPASS_ORIENT", 0) == 0);
    const ParamMap& settings = opt.firmware ? opt.firmware->settings : none;
    const int custom = !opt.ardupilot_custom_rotation ? 0
                       : old_firmware                  ? ardupilot_old_custom_rotation_for(slot, settings, opt.slots_in_file)
                                                       : ardupilot_custom_rotation_for(slot, settings, opt.slots_in_file);
    if (fixed.residual_deg <= kRotationShownDeg || custom == 0) {
      Anew = fixed.matrix;
      if (opt.firmware || fixed.id != 0) part.params[orient] = fixed.id;  // without a log's setting 0 is left as it is
      if (fixed.residual_deg > kRotationShownDeg)
        part.comments.push_back(orient + " = " + std::to_string(fixed.id) + ", the fixed orientation nearest to the " +
                                param_number(std::round(rotation_angle_deg(want) * 1000) / 1000) + " deg it needs" +
                                (!opt.ardupilot_custom_rotation ? " (--no-custom-rotation)"
                                 : old_firmware ? " (the log's firmware predates ArduPilot 4.2's CUST_ROTk, and its one custom rotation, COMPASS_CUS_*, "
                                                  "is not free: another compass uses it, or the log has no COMPASS_CUS_*)"
                                                : " (no custom rotation is free for compass " + std::to_string(slot + 1) +
                                                      ": AP_CustomRotations holds two, CUST_ROT1 for compass 1 and CUST_ROT2 for compass 2, unless AHRS_ORIENTATION or another compass uses them)"));
    } else {
      const Eigen::Vector3d rpy = ardupilot_euler_angles(want) * (180 / kPi);
      const bool old = custom == kArduPilotOldCustomRotation;
      const std::string k = old ? "COMPASS_CUS_" : "CUST_ROT" + std::to_string(custom - kArduPilotCustomRotation1 + 1) + "_";
      part.params[orient] = custom;
      part.params[k + "ROLL"] = rpy.x();
      part.params[k + (old ? "PIT" : "PITCH")] = rpy.y();
      part.params[k + "YAW"] = rpy.z();
      part.custom = !old;
      Anew = ardupilot_euler_matrix(rpy.x() * kPi / 180, rpy.y() * kPi / 180, rpy.z() * kPi / 180);
      part.comments.push_back(orient + " = " + std::to_string(custom) + " holds the magnetometer's orientation composed with ironcal's " +
                              rotation_deg_text(s) + " deg rotation (" + k +
                              (old ? "*, ArduPilot before 4.2: one custom rotation for every external compass set to 100"
                                   : "*, ArduPilot 4.2 or later") + "); the log had " +
                              (internal ? "AHRS_ORIENTATION = " + param_number(setting(opt, "AHRS_ORIENTATION", 0))
                                        : orient + " = " + param_number(setting(opt, orient, 0))));
      part.result.warnings.push_back(orient + " = " + std::to_string(custom) + " holds the magnetometer's rotation (" + k + "*): " +
                                     (old ? "reboot after loading (@RebootRequired)" : "load the file, reboot, load it again, reboot (CUST_ROT_ENABLE)"));
    }
    if (forced) {
      part.params[ext] = 2;
      part.comments.push_back(ext + " = 2 (ForcedExternal): rotate_field then applies " + orient +
                              " instead of AHRS_ORIENTATION, so it holds the board orientation too");
    }
  } else {
    part.comments.push_back("compass " + std::to_string(slot + 1) + " is internal (" + ext + " = 0): rotate_field applies AHRS_ORIENTATION to it and ignores " +
                            orient + ", so " + orient + " is not written; --forced-external holds the rotation (" + ext + " = 2)");
  }
  const Eigen::Matrix3d T = Anew * A.transpose();
  residual_warning(s.R * T.transpose(), "compass " + std::to_string(slot + 1), opt, part);
  const double u = unit_factor(opt.raw_units, FieldUnits::MilliGauss);
  Symmetric sym = symmetric_part(s, u);
  sym.M = T * sym.M * T.transpose();
  sym.b = T * sym.b;
  for (const auto& [k, v] : ardupilot_params(sym, slot)) part.params[k] = v;
  // AP_Arming::compass_checks: "Compass offsets too high" when |offsets| > COMPASS_OFFS_MAX.
  const double offs_max = setting(opt, "COMPASS_OFFS_MAX", 1800);  // AP_COMPASS_OFFSETS_MAX_DEFAULT
  if (sym.b.norm() > offs_max)
    part.result.out_of_range.push_back("an offset of " + param_number(std::round(sym.b.norm())) + " mGauss (compass " + std::to_string(slot + 1) +
                                       ", length) exceeds " + param_number(offs_max) + (opt.firmware && opt.firmware->settings.count("COMPASS_OFFS_MAX") ? ", the log's" : ", the default") +
                                       " COMPASS_OFFS_MAX: ArduPilot's arming check refuses it");
  if (opt.current_per_ampere) {
    // correct_field (ArduPilot ≥ 3.5) adds MOT·current after the matrix: MOT·I = −IRON·T·c·I.
    const Eigen::Vector3d mot = -sym.M * (T * (*opt.current_per_ampere * u));
    const char* axes[3] = {"X", "Y", "Z"};
    for (int k = 0; k < 3; ++k) part.params[ardupilot_compass_param("MOT", slot, axes[k])] = mot[k];
    part.params["COMPASS_MOTCT"] = 2;  // AP_COMPASS_MOT_COMP_CURRENT
    part.comments.push_back("COMPASS_MOT" + sfx + "_*: mGauss per ampere of battery current, added after the matrix (COMPASS_MOTCT = 2)");
  }
  return part;
}

void px4_range_check(const Symmetric& sym, int slot, CompassPart& part) {
  for (int k = 0; k < 3; ++k)
    if (!(sym.M(k, k) >= 0.1 && sym.M(k, k) <= 3.0))  // CAL_MAGn_*SCALE min/max, sensors/module.yaml
      part.result.out_of_range.push_back(px4_name(slot, "") + char('X' + k) + "SCALE " + param_number(sym.M(k, k)) +
                                         " is outside PX4's range 0.1 to 3.0");
  // commander/mag_calibration.cpp MAG_MAX_OFFSET_LEN: "the mag will saturate in some directions".
  if (sym.b.cwiseAbs().maxCoeff() > 1.3)
    part.result.out_of_range.push_back("an offset of " + param_number(sym.b.cwiseAbs().maxCoeff()) + " gauss (" + px4_name(slot, "*OFF") +
                                       ") exceeds 1.3, PX4's MAG_MAX_OFFSET_LEN (its own calibration warns of large offsets)");
}

/// PX4 calibration::Magnetometer::Correct: Rot·(scale·(x − off)), Rot = Dcm(level)·CAL_MAGn_ROT
/// (external) or Dcm(level)·SENS_BOARD_ROT (internal), x the logged sensor_mag (A = identity)
/// or Aᵀ·r for a field logged after a rotation A. k⁻¹(r − b) = (R·A)·(Aᵀ·P·A)·(x − Aᵀ·b): scale =
/// AᵀPA, off = Aᵀb, and Rot ≈ R·A leaves the residual Q = R·A·Rotᵀ.
CompassPart px4_part(const SymmetricSplit& s, const ExportOptions& opt) {
  check_orientation_known(opt);
  const int slot = opt.instance;
  CompassPart part;
  const bool px4_log = opt.firmware && opt.firmware->firmware == "px4";
  if (opt.firmware && !px4_log)
    throw InputError(opt.source + ": calibrated from an " + opt.firmware->firmware +
                     " log, whose magnetometer frame is not PX4's: export it for that firmware");
  const Eigen::Matrix3d A = px4_log ? opt.firmware->logged : Eigen::Matrix3d::Identity();
  Symmetric sym = symmetric_part(s, unit_factor(opt.raw_units, FieldUnits::Gauss));
  sym.M = A.transpose() * sym.M * A;
  sym.b = A.transpose() * sym.b;
  const std::string rot = px4_name(slot, "ROT");
  if (!px4_log) {
    // CAL_MAGn_ROT takes the Rotation enum only (rotation.h: no custom entry), so R is left out.
    const std::string note = rotation_note(s, opt, "CAL_MAGn_ROT");
    if (s.rotation_deg > kRotationShownDeg) {
      part.result.warnings.push_back(note);
      part.comments.push_back("warning: " + note);
    }
    part.comments.push_back(px4_name(slot, "ID") + " must already hold this magnetometer's device id");
  } else {
    const Eigen::Matrix3d L = px4_level_adjustment(opt.firmware->settings);
    Eigen::Matrix3d Rot;
    if (opt.firmware->external == 0) {
      const FixedRotation* b = find_rotation(px4_fixed_rotations(), static_cast<int>(setting(opt, "SENS_BOARD_ROT", 0)));
      if (!b) throw InputError(opt.source + ": SENS_BOARD_ROT = " + param_number(setting(opt, "SENS_BOARD_ROT", 0)) + " is not a PX4 rotation (0-41)");
      Rot = L * rotation_matrix(*b);
      part.comments.push_back("magnetometer " + std::to_string(slot) + " is internal (" + rot +
                              " = -1): Magnetometer::ParametersUpdate gives it SENS_BOARD_ROT, so " + rot + " is not written");
    } else {
      const NearestRotation e = nearest_rotation(px4_fixed_rotations(), L.transpose() * s.R * A);
      Rot = L * e.matrix;
      part.params[rot] = e.id;
      part.comments.push_back(rot + " = " + std::to_string(e.id) + ", the rotation nearest to the " +
                              param_number(std::round(rotation_angle_deg(L.transpose() * s.R * A) * 1000) / 1000) +
                              " deg the magnetometer needs (the log had " + rot + " = " + param_number(setting(opt, rot, 0)) + ")");
    }
    residual_warning(s.R * A * Rot.transpose(), "magnetometer " + std::to_string(slot), opt, part);
    // PX4 keeps the uint32 device id in an int32 parameter (FindCurrentCalibrationIndex compares
    // (uint32_t)CAL_MAGn_ID with it).
    if (opt.device_id) part.params[px4_name(slot, "ID")] = static_cast<double>(static_cast<std::int32_t>(*opt.device_id));
  }
  px4_range_check(sym, slot, part);
  for (const auto& [k, v] : px4_params(sym, slot)) part.params[k] = v;
  if (opt.current_per_ampere) {
    // Magnetometer::Correct adds power·COMP to the raw field, power = battery current in kA
    // (VehicleMagnetometer: current_a / 1000); type 2 = battery_status instance 0.
    const Eigen::Vector3d comp = -(A.transpose() * *opt.current_per_ampere) * unit_factor(opt.raw_units, FieldUnits::Gauss) * 1000;
    part.params[px4_name(slot, "XCOMP")] = comp.x();
    part.params[px4_name(slot, "YCOMP")] = comp.y();
    part.params[px4_name(slot, "ZCOMP")] = comp.z();
    part.params["CAL_MAG_COMP_TYP"] = 2;
    part.comments.push_back(px4_name(slot, "*COMP") + ": gauss per kA of battery current (CAL_MAG_COMP_TYP = 2)");
  }
  return part;
}

void check_slot(const ExportOptions& opt) {
  const int max = opt.format == ExportFormat::ArduPilot ? 2 : 3;  // COMPASS_OFS..OFS3; CAL_MAG0..3
  if (opt.instance < 0 || opt.instance > max)
    throw InputError("--instance " + std::to_string(opt.instance) + ": expected 0 to " + std::to_string(max));
}

bool ends_with(const std::string& s, const std::string& end) {
  return s.size() >= end.size() && s.compare(s.size() - end.size(), end.size(), end) == 0;
}

/// PX4's int32 parameters among those exported: QGroundControl's type 6 (MAV_PARAM_TYPE_INT32), else 9 (REAL32).
bool integer_param(const std::string& name) { return ends_with(name, "_ID") || ends_with(name, "_ROT") || name == "CAL_MAG_COMP_TYP"; }

ExportResult assemble(const std::vector<ExportItem>& items, const std::vector<CompassPart>& parts) {
  const ExportFormat f = items.front().opt.format;
  const bool ardupilot = f == ExportFormat::ArduPilot, qgc = f == ExportFormat::Qgc;
  ExportResult r;
  ParamMap params;
  bool custom = false;
  std::ostringstream o;
  if (qgc) o << "# Onboard parameters for Vehicle 1\n#\n";  // QGroundControl ParameterManager::writeParametersToStream
  std::string sources;
  for (const ExportItem& it : items) sources += (sources.empty() ? "" : ", ") + it.opt.source;
  o << "# ironcal export of " << sources << "\n";
  const FieldUnits fw = native_units(f);
  for (size_t i = 0; i < items.size(); ++i) {
    const SymmetricSplit s = split_symmetric(items[i].S);
    o << "# " << (ardupilot ? "compass " + std::to_string(items[i].opt.instance + 1) : "CAL_MAG" + std::to_string(items[i].opt.instance))
      << ": soft-iron matrix scaled to determinant 1 (divided by " << param_number(s.det_scale)
      << "), so the corrected field keeps the raw magnitude; offsets in " << units_name(fw) << " (raw log in "
      << units_name(items[i].opt.raw_units) << ")\n";
  }
  o << (ardupilot ? "# order of AP_Compass_Backend: rotate_field (COMPASS_ORIENTn, or AHRS_ORIENTATION for an internal compass), then correct_field: offsets added, SCALE, the matrix\n"
                  : "# order of calibration::Magnetometer::Correct: rotation * (scale * (raw - offset))\n");
  for (const CompassPart& part : parts) {
    for (const std::string& c : part.comments) o << "# " << c << "\n";
    for (const auto& [k, v] : part.params) params[k] = v;
    r.warnings.insert(r.warnings.end(), part.result.warnings.begin(), part.result.warnings.end());
    r.out_of_range.insert(r.out_of_range.end(), part.result.out_of_range.begin(), part.result.out_of_range.end());
    custom |= part.custom;
  }
  if (custom) {
    params["CUST_ROT_ENABLE"] = 1;
    o << "# loading (CUST_ROT_ENABLE = 1): 1) load this file; 2) reboot: the CUST_ROT1_*/CUST_ROT2_* parameters exist only "
         "after a boot with CUST_ROT_ENABLE = 1 (AP_CustomRotations, @RebootRequired); 3) load this file again; 4) reboot: "
         "the custom rotation matrices are built at boot\n";
  } else if (ardupilot) {
    o << "# loading: load this file, then reboot\n";
  }
  if (qgc) o << "#\n# Vehicle-Id Component-Id Name Value Type\n";
  for (const auto& [name, value] : params) {
    if (ardupilot) o << name << "," << param_number(value) << "\n";
    else if (qgc) o << "1\t1\t" << name << "\t" << param_number(value) << "\t" << (integer_param(name) ? 6 : 9) << "\n";
    else o << "param set " << name << " " << param_number(value) << "\n";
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
    << (opt.raw_units_known ? units_name(opt.raw_units) : std::string("which the log did not say")) << "). The full S: no symmetric-matrix limitation. */\n"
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
  return export_calibrations({{S, opt}});
}

ExportResult export_calibrations(const std::vector<ExportItem>& items) {
  if (items.empty()) throw InputError("export: no calibration given");
  const ExportFormat f = items.front().opt.format;
  if (f == ExportFormat::CHeader) {
    if (items.size() > 1) throw InputError("--format c-header: one calibration per header (got " + std::to_string(items.size()) + ")");
    return c_header_text(items.front().S, items.front().opt);
  }
  std::vector<CompassPart> parts;
  for (size_t i = 0; i < items.size(); ++i) {
    const ExportOptions& opt = items[i].opt;
    if (opt.format != f) throw InputError("export: all calibrations of one file take one --format");
    check_slot(opt);
    for (size_t j = 0; j < i; ++j)
      if (items[j].opt.instance == opt.instance)
        throw InputError(items[j].opt.source + " and " + opt.source + " are both for compass slot " + std::to_string(opt.instance) +
                         ": one calibration per slot");
    const SymmetricSplit s = split_symmetric(items[i].S);
    parts.push_back(f == ExportFormat::ArduPilot ? ardupilot_part(s, opt) : px4_part(s, opt));
  }
  return assemble(items, parts);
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
      r.warnings.push_back("the magnetometer time offset " + param_number(rounded) + " ms is outside EKF2_MAG_DELAY's 0 to 300 ms: " +
                           param_number(delay) + " written");
    std::snprintf(text, sizeof text, "# EKF2_MAG_DELAY: the magnetometer's time offset to the IMU, %.1f ms (reboot required)\n%s",
                  ms, format == ExportFormat::Qgc ? "1\t1\tEKF2_MAG_DELAY\t" : "param set EKF2_MAG_DELAY ");
    r.text += text + param_number(delay) + (format == ExportFormat::Qgc ? "\t9\n" : "\n");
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
