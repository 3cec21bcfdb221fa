// Parameter exports of a calibration S (DESIGN.md eq. 2) for flight firmware (docs/export.md):
// ArduPilot .param, PX4 nsh `param set` script, QGroundControl .params, and a C header.
// Each *_apply function is the firmware's own correction formula on the exported values; the
// tests use them to check an export against compensate(S, m).
#pragma once

#include "io/ardupilot_compass.hpp"  // ParamMap, the ArduPilot formula
#include "io/firmware_orientation.hpp"

#include <Eigen/Core>

#include <map>
#include <optional>
#include <string>
#include <vector>

namespace ironcal::app {

enum class ExportFormat { ArduPilot, Px4, Qgc, CHeader };
enum class FieldUnits { MilliGauss, Gauss, MicroTesla };

/// Parses "ardupilot|px4|qgc|c-header" / "mGauss|gauss|uT"; throws InputError naming the flag.
ExportFormat parse_export_format(const std::string& s);
FieldUnits parse_field_units(const std::string& s);
/// The firmware's own unit: mGauss for ArduPilot (COMPASS_OFS_*), gauss for PX4 (sensor_mag).
FieldUnits native_units(ExportFormat f);
/// Multiplier from `from` to `to` (1 gauss = 1000 mGauss = 100 µT).
double unit_factor(FieldUnits from, FieldUnits to);

/// k⁻¹ = R·P (right polar decomposition): P symmetric positive definite, R a rotation.
/// Firmware with a symmetric soft-iron matrix can hold P only: its output is Rᵀ·(ironcal's).
struct SymmetricSplit {
  Eigen::Matrix3d P, R;
  Eigen::Vector3d hard_iron;   ///< b = -k·S[:,0], raw units
  double det_scale = 1;        ///< cbrt(det k⁻¹): P/det_scale has determinant 1
  double rotation_deg = 0;     ///< angle of R
  Eigen::Vector3d rotation_axis = Eigen::Vector3d::UnitZ();
};
/// Throws InputError when k⁻¹ is singular or has a negative determinant (an axis flipped).
SymmetricSplit split_symmetric(const Eigen::Matrix<double, 3, 4>& S);

/// Largest heading error, degrees, over all headings of a level device, of a field seen
/// through Rᵀ (what a firmware holding only P gives) at inclination `inclination` (rad).
double heading_error_left_deg(const Eigen::Matrix3d& R, double inclination);

struct ExportOptions {
  ExportFormat format = ExportFormat::ArduPilot;
  FieldUnits raw_units = FieldUnits::MilliGauss;  ///< units of the log S was estimated from
  bool raw_units_known = true;                    ///< c-header: false names no unit
  int instance = 0;                               ///< PX4 CAL_MAGn; ArduPilot 0,1,2 → COMPASS_OFS, OFS2, OFS3
  std::string source = "calibration";             ///< named in the header comment
  /// c of b(t) = b + c·I(t) in raw units per A (the calibration's current_coupling), exported as
  /// ArduPilot COMPASS_MOT* with COMPASS_MOTCT = 2 and PX4 CAL_MAGn_*COMP with CAL_MAG_COMP_TYP = 2.
  std::optional<Eigen::Vector3d> current_per_ampere;
  /// ArduPilot: hold the rotation of k⁻¹ in COMPASS_ORIENTn = 101 (CUST_ROT1_*), which the
  /// firmware applies to external compasses only; false leaves it out (an internal compass).
  bool ardupilot_custom_rotation = true;
  /// Local inclination (rad) for the heading error a left-out rotation leaves; 60° when unknown.
  std::optional<double> inclination;
  /// The orientation settings the calibration's log was recorded with (CalibrationFile::firmware):
  /// the export composes its rotation with them. Without them (a CSV log) the samples are taken
  /// as logged by an external compass with no orientation (ArduPilot), and PX4's CAL_MAGn_ROT is
  /// not written.
  std::optional<FirmwareOrientation> firmware;
  /// ArduPilot, internal compass: write COMPASS_EXTERNALn = 2 (ForcedExternal, which makes
  /// rotate_field apply COMPASS_ORIENTn instead of AHRS_ORIENTATION) and hold the rotation
  /// composed with AHRS_ORIENTATION in the compass's custom rotation.
  bool forced_external = false;
  std::optional<std::uint32_t> device_id;  ///< PX4: written as CAL_MAGn_ID
  /// ArduPilot: the other compass slots this file exports (their custom rotations are theirs).
  std::vector<int> slots_in_file;
};

struct ExportResult {
  std::string text;
  std::vector<std::string> warnings;  ///< the residual rotation; a marginal calibration's predicted error (export_file.cpp)
  /// Values the firmware would reject or refuse to arm with (its documented ranges): the CLI
  /// exits 3 with the first unless --force.
  std::vector<std::string> out_of_range;
};

/// The file text for `opt.format`. Throws InputError for a bad --instance or S.
ExportResult export_calibration(const Eigen::Matrix<double, 3, 4>& S, const ExportOptions& opt);

struct ExportItem {
  Eigen::Matrix<double, 3, 4> S;
  ExportOptions opt;  ///< all of one format; opt.instance is the compass slot
};
/// One parameter file holding every item's compass slot (ArduPilot COMPASS_*, *2, *3 and their
/// custom rotations; PX4 CAL_MAGn_*). Throws InputError for two items of one slot, or more than
/// one for c-header.
ExportResult export_calibrations(const std::vector<ExportItem>& items);

/// ArduPilot's custom rotation for compass `slot` (101 = CUST_ROT1 for slot 0, 102 = CUST_ROT2 for
/// slot 1; none for slot 2: AP_CustomRotations has two), or 0 when none is free: AHRS_ORIENTATION
/// or a compass not in `slots_in_file` already uses it (`log` holds their settings).
int ardupilot_custom_rotation_for(int slot, const ParamMap& log, const std::vector<int>& slots_in_file);
/// Before ArduPilot 4.2 (a log with an orientation of 100): one custom rotation, COMPASS_CUS_ROLL/
/// PIT/YAW, for every external compass set to 100 (AP_Compass_Backend::set_rotation). 100 for the
/// file's lowest slot when the log has COMPASS_CUS_* and no other compass of the log is set to 100,
/// else 0.
int ardupilot_old_custom_rotation_for(int slot, const ParamMap& log, const std::vector<int>& slots_in_file);

// ArduPilot's formula on an exported .param: ardupilot_correct_field (io/ardupilot_compass.hpp).
/// PX4 calibration::Magnetometer::Correct (rotation none, no power compensation):
/// scale·(raw − OFF), scale = [XSCALE XODIAG YODIAG; XODIAG YSCALE ZODIAG; YODIAG ZODIAG ZSCALE].
Eigen::Vector3d px4_apply(const ParamMap& p, int instance, const Eigen::Vector3d& raw);

/// Adds the magnetometer's time offset (s; the sample stamped t was measured at t − offset) to an
/// export where the firmware has a parameter for it (PX4 EKF2_MAG_DELAY), else says it has none.
void add_magnetometer_time_offset(ExportFormat format, double offset_s, ExportResult& r);

}  // namespace ironcal::app
