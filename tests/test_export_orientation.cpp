// Issue 24 on the export side: a simulated vehicle's log (its compass mounted with an orientation,
// internal, a second compass, a unit-less log, a wrong unit, large offsets, a poor calibration)
// is written by the project's DataFlash/ULog writers, calibrated, exported, and the export run
// through THE FIRMWARE'S CHAIN on the sensor's raw field: ArduPilot rotate_field (external:
// COMPASS_ORIENTn, internal: AHRS_ORIENTATION) then correct_field; PX4 Rot·scale·(raw − off).
// The heading that chain gives must match ironcal's own and stay within 1.15× of the true
// calibration's heading RMS against the simulator's attitude.
#include "io/calibration_json.hpp"
#include "io/dataflash.hpp"
#include "io/export_file.hpp"
#include "io/rotation_tables.hpp"
#include "io/ulog.hpp"
#include "ironcal/distortion.hpp"
#include "pipeline/calibrate.hpp"
#include "sim/evaluate.hpp"
#include "sim/vehicle_log.hpp"
#include "util/errors.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <iterator>
#include <sstream>

using namespace ironcal;
using namespace ironcal::app;
using SMat = Eigen::Matrix<double, 3, 4>;

namespace {

/// The procedure, shortened.
SimConfig procedure(std::uint64_t seed) {
  SimConfig c;
  c.seed = seed;
  c.turn_s = 20;
  return c;
}

struct Vehicle {
  Log sim;         ///< the simulator's log (its axes, gauss)
  SimTruth truth;  ///< of the written file
  std::string bytes;
};

Vehicle vehicle(const SimConfig& cfg, SimFormat f, const VehicleCompasses& v, const DataflashWriteOptions& d = {}) {
  Vehicle out;
  SimTruth t;
  out.sim = simulate(cfg, &t);
  const SimulatedFile file = write_simulated(out.sim, t, f, d, v);
  out.truth = file.truth;
  out.bytes = file.bytes;
  return out;
}

CalibrationFile calibrated(const Vehicle& v, SimFormat f, int mag_instance = -1, CalibrateOptions opt = {}) {
  LogOptions lo;
  lo.mag_instance = mag_instance;
  const Log log = f == SimFormat::Ulog ? parse_ulog(v.bytes, "v.ulg", lo) : parse_dataflash(v.bytes, "v.bin", lo);
  return calibration_from_json(calibration_to_json(calibrate(log, opt)), "cal.json");
}

ParamMap parse_params(const std::string& text, bool px4) {
  ParamMap p;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) {
    if (line.empty() || line[0] == '#') continue;
    if (px4) {
      std::istringstream l(line);
      std::string param, set, name;
      double v = 0;
      l >> param >> set >> name >> v;
      p[name] = v;
    } else {
      p[line.substr(0, line.find(','))] = std::stod(line.substr(line.find(',') + 1));
    }
  }
  return p;
}

/// The parameters the vehicle holds after loading: the log's, then the file's.
ParamMap merged(const ParamMap& log, const ParamMap& file) {
  ParamMap p = log;
  for (const auto& [k, v] : file) p[k] = v;
  return p;
}

/// AP_Compass_Backend::rotate_field's last step for compass `slot`, transcribed: external
/// (COMPASS_EXTERNALn ≠ 0) COMPASS_ORIENTn, internal AHRS_ORIENTATION.
Eigen::Matrix3d rotate_field(const ParamMap& p, int slot) {
  const auto it = p.find(ardupilot_external_param(slot));
  const bool external = it == p.end() || it->second != 0;
  const auto value = [&](const std::string& n) { return p.count(n) ? static_cast<int>(p.at(n)) : 0; };
  const std::optional<Eigen::Matrix3d> m =
      ardupilot_rotation(p, external ? value(ardupilot_compass_param("ORIENT", slot, "")) : value("AHRS_ORIENTATION"));
  EXPECT_TRUE(m.has_value());
  return m.value_or(Eigen::Matrix3d::Identity());
}

/// An affine map from the log's field r (the file's axes and unit) to the firmware's output.
template <typename F> SMat affine(F f, double scale) {
  SMat S;
  S.col(0) = f(Eigen::Vector3d::Zero());
  for (int k = 0; k < 3; ++k) S.col(k + 1) = (f(Eigen::Vector3d::Unit(k) * scale) - S.col(0)) / scale;
  return S;
}

/// ArduPilot: the sensor's field is m = Aᵀ·r (A the rotation the log was recorded with), the
/// firmware gives correct_field(rotate_field(m)).
SMat ardupilot_chain(const ParamMap& fw, int slot, const Eigen::Matrix3d& A_log) {
  const ArduPilotCompass c = ardupilot_compass(fw, slot);
  const Eigen::Matrix3d rot = rotate_field(fw, slot);
  return affine([&](const Eigen::Vector3d& r) { return ardupilot_correct_field(c, rot * (A_log.transpose() * r), Eigen::Vector3d::Zero()); },
                100.0);
}

/// PX4 Magnetometer::Correct on sensor_mag x (the log's own field): Rot·scale·(x − off).
SMat px4_chain(const ParamMap& fw, int slot, bool external) {
  const std::string rot = "CAL_MAG" + std::to_string(slot) + "_ROT";
  const int id = external ? static_cast<int>(fw.at(rot)) : static_cast<int>(fw.count("SENS_BOARD_ROT") ? fw.at("SENS_BOARD_ROT") : 0);
  const Eigen::Matrix3d Rot = px4_level_adjustment(fw) * rotation_matrix(*find_rotation(px4_fixed_rotations(), id));
  return affine([&](const Eigen::Vector3d& x) { return Eigen::Vector3d(Rot * px4_apply(fw, slot, x)); }, 0.1);
}

/// A calibration of the file's magnetometer field m_log = u·M·m_sim (M its axes) with body
/// axes B as one of the simulator's, up to the scale 1/u: S = [Bᵀ·S₀/u | Bᵀ·S₁·M].
SMat in_sim_axes(const SMat& S, const Eigen::Matrix3d& B, const Eigen::Matrix3d& M, double u) {
  SMat out;
  out.col(0) = B.transpose() * S.col(0) / u;
  out.rightCols<3>() = B.transpose() * S.rightCols<3>() * M;
  return out;
}

struct Headings {
  double firmware_rms = 0, ironcal_rms = 0, truth_rms = 0;
  double max_diff_deg = 0;  ///< firmware against ironcal, per sample
};

/// Against the simulator's attitude, the magnetometer `mag` (simulator axes, gauss).
Headings headings(const SMat& fw_sim, const SMat& ironcal_sim, const SMat& truth_S, const Log& sim) {
  Headings h;
  h.firmware_rms = evaluate_against_ground_truth(fw_sim, sim).rms_deg;
  h.ironcal_rms = evaluate_against_ground_truth(ironcal_sim, sim).rms_deg;
  h.truth_rms = evaluate_against_ground_truth(truth_S, sim).rms_deg;
  for (size_t i = 0; i < sim.mag.size(); i += 7) {
    const Eigen::Vector3d a = compensate<double>(fw_sim, sim.mag[i].mag), b = compensate<double>(ironcal_sim, sim.mag[i].mag);
    h.max_diff_deg = std::max(h.max_diff_deg, std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0)) * 180 / M_PI);
  }
  return h;
}

void report(const char* name, const Headings& h) {
  std::printf("%s: heading RMS through the firmware %.4f deg, ironcal %.4f deg, true calibration %.4f deg; "
              "largest firmware-ironcal angle %.4f deg\n", name, h.firmware_rms, h.ironcal_rms, h.truth_rms, h.max_diff_deg);
}

ExportRequest request(const char* format) {
  ExportRequest r;
  r.format = format;
  return r;
}

const Eigen::Matrix3d kI = Eigen::Matrix3d::Identity();

}  // namespace

// Each table entry against the firmware's own definition: the angles its rotations.h name gives,
// through from_euler (ardupilot_euler_matrix), and a few of vector3.cpp's hand-written cases.
TEST(RotationTables, EntriesAreTheFirmwaresRotations) {
  const char* ap_names[] = {"NONE", "YAW_45", "YAW_90", "YAW_135", "YAW_180", "YAW_225", "YAW_270", "YAW_315", "ROLL_180",
                            "ROLL_180_YAW_45", "ROLL_180_YAW_90", "ROLL_180_YAW_135", "PITCH_180", "ROLL_180_YAW_225",
                            "ROLL_180_YAW_270", "ROLL_180_YAW_315", "ROLL_90", "ROLL_90_YAW_45", "ROLL_90_YAW_90",
                            "ROLL_90_YAW_135", "ROLL_270", "ROLL_270_YAW_45", "ROLL_270_YAW_90", "ROLL_270_YAW_135", "PITCH_90",
                            "PITCH_270", "PITCH_180_YAW_90", "PITCH_180_YAW_270", "ROLL_90_PITCH_90", "ROLL_180_PITCH_90",
                            "ROLL_270_PITCH_90", "ROLL_90_PITCH_180", "ROLL_270_PITCH_180", "ROLL_90_PITCH_270",
                            "ROLL_180_PITCH_270", "ROLL_270_PITCH_270", "ROLL_90_PITCH_180_YAW_90", "ROLL_90_YAW_270",
                            "ROLL_90_PITCH_68_YAW_293", "PITCH_315", "ROLL_90_PITCH_315", "PITCH_7", "ROLL_45", "ROLL_315"};
  const auto angles = [](const std::string& name) {
    Eigen::Vector3d rpy = Eigen::Vector3d::Zero();
    std::istringstream in(name);
    for (std::string axis, value; std::getline(in, axis, '_') && axis != "NONE" && std::getline(in, value, '_');)
      rpy(axis == "ROLL" ? 0 : axis == "PITCH" ? 1 : 2) = std::stod(value);
    return rpy;
  };
  const auto& ap = ardupilot_fixed_rotations();
  ASSERT_EQ(ap.size(), std::size(ap_names));
  for (size_t i = 0; i < ap.size(); ++i) {
    EXPECT_EQ(ap[i].id, static_cast<int>(i));
    const Eigen::Vector3d rpy = angles(ap_names[i]) * M_PI / 180;
    // 38 is from_euler(90, 68.8, 293.3) (vector3.cpp lists its matrix, checked below): the
    // name rounds it.
    const double tol = i == 38 ? 0.03 : 1e-12;
    EXPECT_LT((rotation_matrix(ap[i]) - ardupilot_euler_matrix(rpy.x(), rpy.y(), rpy.z())).norm(), tol) << ap_names[i];
  }
  const Eigen::Vector3d v(0.3, -0.7, 0.5);
  const double h = std::sqrt(0.5);
  const auto ap_rot = [&](int id) { return Eigen::Vector3d(rotation_matrix(*find_rotation(ap, id)) * v); };
  // vector3.cpp Vector3<T>::rotate, transcribed.
  EXPECT_LT((ap_rot(1) - Eigen::Vector3d(h * (v.x() - v.y()), h * (v.x() + v.y()), v.z())).norm(), 1e-12);  // YAW_45
  EXPECT_LT((ap_rot(2) - Eigen::Vector3d(-v.y(), v.x(), v.z())).norm(), 1e-12);                                // YAW_90
  EXPECT_LT((ap_rot(16) - Eigen::Vector3d(v.x(), -v.z(), v.y())).norm(), 1e-12);                               // ROLL_90
  EXPECT_LT((ap_rot(24) - Eigen::Vector3d(v.z(), v.y(), -v.x())).norm(), 1e-12);                               // PITCH_90
  EXPECT_LT((ap_rot(26) - Eigen::Vector3d(-v.y(), -v.x(), -v.z())).norm(), 1e-12);                             // PITCH_180_YAW_90
  EXPECT_LT((ap_rot(43) - Eigen::Vector3d(v.x(), h * (v.y() + v.z()), h * (v.z() - v.y()))).norm(), 1e-12);    // ROLL_315
  const double sp = 0.1218693434051474899781908334262, cp = 0.99254615164132198312785249072476;                 // PITCH_7
  EXPECT_LT((ap_rot(41) - Eigen::Vector3d(cp * v.x() + sp * v.z(), v.y(), -sp * v.x() + cp * v.z())).norm(), 1e-12);
  const Eigen::Vector3d r38(0.14303897231223747 * v.x() + 0.36877648650320383 * v.y() - 0.91844638134308709 * v.z(),
                            -0.33213277779664740 * v.x() - 0.85628942146641884 * v.y() - 0.39554550256296522 * v.z(),
                            -0.93232380121551217 * v.x() + 0.36162457008209242 * v.y());
  EXPECT_LT((ap_rot(38) - r38).norm(), 1e-6);
  // PX4: rot_lookup (integer degrees), the same names up to 40; 38 is (90, 68, 293) and 41
  // ROLL_270_YAW_180, which rotate_swap treats as ROLL_90_PITCH_180.
  const auto& px = px4_fixed_rotations();
  ASSERT_EQ(px.size(), 42u);
  for (int i = 0; i <= 40; ++i)
    if (i != 38) EXPECT_LT((rotation_matrix(px[i]) - rotation_matrix(ap[i])).norm(), 1e-12) << i;
  EXPECT_LT((rotation_matrix(px[41]) - rotation_matrix(ap[31])).norm(), 1e-12);
  const Eigen::Vector3d p38 = rotation_matrix(px[38]) * v;  // rotation.cpp's hand-written 38 of v1.12
  EXPECT_LT((p38 - Eigen::Vector3d(0.146371 * v.x() + 0.362280 * v.y() - 0.920505 * v.z(),
                                   -0.344827 * v.x() - 0.853477 * v.y() - 0.390731 * v.z(), -0.927184 * v.x() + 0.374607 * v.y()))
                .norm(), 1e-5);
  const NearestRotation n = nearest_rotation(ap, Eigen::AngleAxisd(93 * M_PI / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix());
  EXPECT_EQ(n.id, 2);
  EXPECT_NEAR(n.residual_deg, 3, 1e-9);
}

// The issue's case: COMPASS_ORIENT = 2 (Yaw90) on an external compass. MAG is logged after
// rotate_field, so the export must hold R·Yaw90 in CUST_ROT1, not R alone.
TEST(ExportOrientation, ArduPilotExternalCompassOrient2) {
  VehicleCompasses v;
  v.orientations = {2};
  const Vehicle veh = vehicle(procedure(3), SimFormat::Dataflash, v);
  const CalibrationFile cal = calibrated(veh, SimFormat::Dataflash);
  ASSERT_TRUE(cal.firmware.has_value());
  EXPECT_EQ(cal.firmware->external, 1);
  EXPECT_EQ(cal.firmware->settings.at("COMPASS_ORIENT"), 2);
  const Eigen::Matrix3d A = rotation_matrix(*find_rotation(ardupilot_fixed_rotations(), 2));
  EXPECT_LT((cal.firmware->logged - A).norm(), 1e-12);
  const ExportResult r = export_calibration_file(cal, "cal.json", request("ardupilot"));
  EXPECT_NE(r.text.find("load this file again"), std::string::npos);
  const ParamMap file = parse_params(r.text, false);
  EXPECT_EQ(file.at("COMPASS_ORIENT"), 101);
  EXPECT_EQ(file.at("CUST_ROT_ENABLE"), 1);
  EXPECT_GT(std::abs(file.at("CUST_ROT1_YAW")), 80);  // the 90° of the mounting, not ironcal's few degrees
  const ParamMap fw = merged(cal.firmware->settings, file);
  const SMat chain = ardupilot_chain(fw, 0, A);
  const Eigen::Matrix3d B = sim_to_frd();
  const Headings h = headings(in_sim_axes(chain, B, B, 1000), in_sim_axes(cal.S, B, B, 1000), veh.truth.S, veh.sim);
  report("ArduPilot COMPASS_ORIENT 2", h);
  EXPECT_LT(h.max_diff_deg, 0.01);
  EXPECT_LT(h.firmware_rms, 1.15 * h.truth_rms);
  // What the issue saw: the custom rotation without the mounting turns the compass by 90°.
  ParamMap naive = fw;
  const Eigen::Vector3d rpy = ardupilot_euler_angles(split_symmetric(cal.S).R) * 180 / M_PI;
  naive["CUST_ROT1_ROLL"] = rpy.x(), naive["CUST_ROT1_PITCH"] = rpy.y(), naive["CUST_ROT1_YAW"] = rpy.z();
  const double naive_rms = evaluate_against_ground_truth(in_sim_axes(ardupilot_chain(naive, 0, A), B, B, 1000), veh.sim).rms_deg;
  std::printf("  CUST_ROT1 holding ironcal's rotation alone (the mounting dropped): heading RMS %.2f deg\n", naive_rms);
  EXPECT_GT(naive_rms, 20);
}

// COMPASS_EXTERNAL = 0: rotate_field applies AHRS_ORIENTATION and ignores COMPASS_ORIENT. The
// export leaves COMPASS_ORIENT out and states the heading error of the rotation it cannot hold;
// --forced-external (COMPASS_EXTERNAL = 2) holds it with the board orientation composed in.
TEST(ExportOrientation, ArduPilotInternalCompass) {
  VehicleCompasses v;
  v.external = {0};
  v.board_orientation = 4;  // AHRS_ORIENTATION Yaw180: the board turned
  const Vehicle veh = vehicle(procedure(4), SimFormat::Dataflash, v);
  const CalibrationFile cal = calibrated(veh, SimFormat::Dataflash);
  ASSERT_TRUE(cal.firmware.has_value());
  EXPECT_EQ(cal.firmware->external, 0);
  const Eigen::Matrix3d A = rotation_matrix(*find_rotation(ardupilot_fixed_rotations(), 4));
  const Eigen::Matrix3d B = sim_to_frd();
  const ExportResult r = export_calibration_file(cal, "cal.json", request("ardupilot"));
  const ParamMap file = parse_params(r.text, false);
  EXPECT_FALSE(file.count("COMPASS_ORIENT"));
  EXPECT_NE(r.text.find("is internal (COMPASS_EXTERNAL = 0)"), std::string::npos) << r.text;
  ASSERT_EQ(r.warnings.size(), 1u);
  const double stated = std::stod(r.warnings[0].substr(r.warnings[0].find("up to ") + 6));
  const Headings h = headings(in_sim_axes(ardupilot_chain(merged(cal.firmware->settings, file), 0, A), B, B, 1000),
                              in_sim_axes(cal.S, B, B, 1000), veh.truth.S, veh.sim);
  report("ArduPilot internal compass", h);
  std::printf("  stated heading error of the rotation left out: %.3f deg\n", stated);
  EXPECT_GT(h.max_diff_deg, 0.1);  // the rotation is real
  EXPECT_LT(h.max_diff_deg, stated + 0.05);

  ExportRequest forced = request("ardupilot");
  forced.forced_external = true;
  const ParamMap ff = parse_params(export_calibration_file(cal, "cal.json", forced).text, false);
  EXPECT_EQ(ff.at("COMPASS_EXTERNAL"), 2);
  EXPECT_EQ(ff.at("COMPASS_ORIENT"), 101);
  const Headings hf = headings(in_sim_axes(ardupilot_chain(merged(cal.firmware->settings, ff), 0, A), B, B, 1000),
                               in_sim_axes(cal.S, B, B, 1000), veh.truth.S, veh.sim);
  report("ArduPilot internal compass, --forced-external", hf);
  EXPECT_LT(hf.max_diff_deg, 0.01);
  EXPECT_LT(hf.firmware_rms, 1.15 * hf.truth_rms);
}

// Two compasses (the second mounted Roll180) in one file: COMPASS_ORIENT = 101 with CUST_ROT1,
// COMPASS_ORIENT2 = 102 with CUST_ROT2; both through the firmware's chain. A third compass has
// no custom rotation left: the nearest fixed one, the rest stated.
TEST(ExportOrientation, ArduPilotThreeCompassesInOneFile) {
  SimConfig cfg = procedure(5);
  VehicleCompasses v;
  v.orientations = {0, 8, 2};
  for (std::uint64_t k : {1, 2}) {
    SimConfig other = cfg;
    other.seed = cfg.seed + 1000 * k;
    v.extra_mags.push_back(simulate(other, nullptr).mag);
  }
  const Vehicle veh = vehicle(cfg, SimFormat::Dataflash, v);
  std::vector<std::pair<CalibrationFile, std::string>> cals;
  for (int i = 0; i < 3; ++i) cals.emplace_back(calibrated(veh, SimFormat::Dataflash, i), "cal" + std::to_string(i) + ".json");
  for (int i = 0; i < 3; ++i) EXPECT_EQ(cals[i].first.firmware->slot, i);
  const ExportResult r = export_calibration_files(cals, request("ardupilot"));
  const ParamMap file = parse_params(r.text, false);
  EXPECT_EQ(file.at("COMPASS_ORIENT"), 101);
  EXPECT_EQ(file.at("COMPASS_ORIENT2"), 102);
  EXPECT_TRUE(file.count("CUST_ROT2_ROLL") && file.count("COMPASS_OFS3_X"));
  EXPECT_EQ(file.at("COMPASS_ORIENT3"), 2);  // the fixed rotation nearest to its own
  const Eigen::Matrix3d B = sim_to_frd();
  for (int i = 0; i < 3; ++i) {
    SimConfig other = cfg;
    other.seed = cfg.seed + 1000 * i;
    SimTruth t;
    Log sim = simulate(other, &t);
    const ParamMap fw = merged(cals[i].first.firmware->settings, file);
    const Headings h = headings(in_sim_axes(ardupilot_chain(fw, i, cals[i].first.firmware->logged), B, B, 1000),
                                in_sim_axes(cals[i].first.S, B, B, 1000), t.S, sim);
    report(("ArduPilot compass " + std::to_string(i + 1)).c_str(), h);
    if (i < 2) {
      EXPECT_LT(h.max_diff_deg, 0.01);
      EXPECT_LT(h.firmware_rms, 1.15 * h.truth_rms);
    }
  }
  bool third_stated = false;
  for (const std::string& w : r.warnings) third_stated |= w.rfind("compass 3: a rotation of", 0) == 0;
  EXPECT_TRUE(third_stated);
  // One slot twice is refused.
  EXPECT_THROW(export_calibration_files({cals[0], cals[0]}, request("ardupilot")), InputError);
}

// PX4: the second magnetometer mounted Yaw90 (CAL_MAG1_ROT = 2): sensor_mag is logged before the
// rotation; the export writes the nearest CAL_MAG1_ROT, CAL_MAG1_ID from the device id, in the slot
// whose CAL_MAGn_ID is that device.
TEST(ExportOrientation, Px4SecondMagnetometerRotated) {
  SimConfig cfg = procedure(6);
  VehicleCompasses v;
  v.orientations = {0, 2};
  SimConfig other = cfg;
  other.seed = cfg.seed + 1000;
  SimTruth t2;
  const Log sim2 = simulate(other, &t2);
  v.extra_mags.push_back(sim2.mag);
  const Vehicle veh = vehicle(cfg, SimFormat::Ulog, v);
  const CalibrationFile cal = calibrated(veh, SimFormat::Ulog, 1);
  ASSERT_TRUE(cal.firmware && cal.device_id);
  EXPECT_EQ(cal.firmware->slot, 1);
  const ExportResult r = export_calibration_file(cal, "cal.json", request("px4"));
  const ParamMap file = parse_params(r.text, true);
  EXPECT_EQ(file.at("CAL_MAG1_ROT"), 2);
  EXPECT_EQ(static_cast<std::uint32_t>(static_cast<std::int32_t>(file.at("CAL_MAG1_ID"))), *cal.device_id);
  const Eigen::Matrix3d B = sim_to_frd(), M = rotation_matrix(*find_rotation(px4_fixed_rotations(), 2)).transpose() * B;
  const SMat chain = px4_chain(merged(cal.firmware->settings, file), 1, true);
  const Headings h = headings(in_sim_axes(chain, B, M, 1), in_sim_axes(cal.S, B, M, 1), t2.S, sim2);
  report("PX4 magnetometer 1, CAL_MAG1_ROT 2", h);
  // CAL_MAGn_ROT holds 45/90° steps: ironcal's few degrees of misalignment stay, and are stated.
  ASSERT_FALSE(r.warnings.empty());
  const double stated = std::stod(r.warnings[0].substr(r.warnings[0].find("up to ") + 6));
  EXPECT_LT(h.max_diff_deg, stated + 0.05);
}

// PX4 with a magnetometer mounted Yaw90 and no misalignment: CAL_MAG0_ROT holds the rotation
// S needs, and the firmware's heading is ironcal's.
TEST(ExportOrientation, Px4RotatedMagnetometerWithoutMisalignment) {
  SimConfig cfg = procedure(11);
  cfg.misalignment_max_deg = 0;
  VehicleCompasses v;
  v.orientations = {2};
  const Vehicle veh = vehicle(cfg, SimFormat::Ulog, v);
  const CalibrationFile cal = calibrated(veh, SimFormat::Ulog);
  const ParamMap file = parse_params(export_calibration_file(cal, "cal.json", request("px4")).text, true);
  EXPECT_EQ(file.at("CAL_MAG0_ROT"), 2);
  EXPECT_EQ(static_cast<std::uint32_t>(static_cast<std::int32_t>(file.at("CAL_MAG0_ID"))), *cal.device_id);
  const Eigen::Matrix3d B = sim_to_frd(), M = rotation_matrix(*find_rotation(px4_fixed_rotations(), 2)).transpose() * B;
  const Headings h = headings(in_sim_axes(px4_chain(merged(cal.firmware->settings, file), 0, true), B, M, 1),
                              in_sim_axes(cal.S, B, M, 1), veh.truth.S, veh.sim);
  report("PX4 magnetometer 0, CAL_MAG0_ROT 2, no misalignment", h);
  EXPECT_LT(h.firmware_rms, 1.15 * h.truth_rms);
}

// Units: a unit-less log needs --field-units (exit 2); a field of 43 "gauss" is not the Earth's
// (exit 3, naming the flag); the flag contradicting the calibration's unit is refused.
TEST(ExportChecks, UnitsAreDeclaredAndAnEarthField) {
  SimConfig cfg = procedure(7);
  SimTruth t;
  Log log = simulate(cfg, &t);
  log.field_units = "log";
  CalibrationFile cal = calibration_from_json(calibration_to_json(calibrate(log, {})), "unitless.json");
  try {
    export_calibration_file(cal, "unitless.json", request("ardupilot"));
    ADD_FAILURE() << "a unit-less calibration was exported";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("--field-units"), std::string::npos) << e.what();
  }
  ExportRequest gauss = request("ardupilot");
  gauss.field_units = "gauss";
  EXPECT_NO_THROW(export_calibration_file(cal, "unitless.json", gauss));
  ExportRequest ut = request("px4");
  ut.field_units = "uT";  // 0.55 "µT": not an Earth field
  EXPECT_THROW(export_calibration_file(cal, "unitless.json", ut), DegenerateData);
  EXPECT_NO_THROW(export_calibration_file(cal, "unitless.json", request("c-header")));

  // The same flight logged in µT but labelled gauss: 43 "gauss".
  SimConfig micro = cfg;
  micro.horizontal_field = 23.8;
  micro.mag_noise = 0.08;
  Log wrong = simulate(micro, &t);
  wrong.field_units = "gauss";
  const CalibrationFile w = calibration_from_json(calibration_to_json(calibrate(wrong, {})), "wrong.json");
  try {
    export_calibration_file(w, "wrong.json", request("px4"));
    ADD_FAILURE() << "43 gauss was exported";
  } catch (const DegenerateData& e) {
    EXPECT_NE(std::string(e.what()).find("not an Earth field"), std::string::npos) << e.what();
    EXPECT_EQ(std::string(e.what()).find('\n'), std::string::npos);
  }
  ExportRequest contradict = request("px4");
  contradict.field_units = "uT";
  EXPECT_THROW(export_calibration_file(w, "wrong.json", contradict), InputError);
  ExportRequest forced = request("px4");
  forced.force = true;
  EXPECT_NO_THROW(export_calibration_file(w, "wrong.json", forced));

  // Where the calibration knows the World Magnetic Model's intensity, the field must be near it.
  CalibrationFile far = calibration_from_json(calibration_to_json(calibrate(log, {})), "far.json");
  far.model_total_field_tesla = 25e-6;  // the simulated field is 55 µT
  EXPECT_THROW(export_calibration_file(far, "far.json", gauss), DegenerateData);
  far.model_total_field_tesla = 50e-6;
  EXPECT_NO_THROW(export_calibration_file(far, "far.json", gauss));
}

// Offsets beyond the firmware's own limits: the log's COMPASS_OFFS_MAX (ArduPilot's arming check
// takes the offsets' length), PX4's 1.3 gauss per axis.
TEST(ExportChecks, OffsetsWithinTheFirmwaresLimits) {
  SimConfig cfg = procedure(8);
  cfg.hard_iron_max = 3.0;  // up to 1.6 gauss per axis
  DataflashWriteOptions d;
  d.parameters["COMPASS_OFFS_MAX"] = 1000;
  const Vehicle bin = vehicle(cfg, SimFormat::Dataflash, {}, d);
  const CalibrationFile cal = calibrated(bin, SimFormat::Dataflash);
  ASSERT_GT(1000 * bin.truth.b.norm(), 1000);  // the case is the one tested
  EXPECT_NO_THROW(export_calibration_file(cal, "big.json", request("c-header")));
  try {
    export_calibration_file(cal, "big.json", request("ardupilot"));
    ADD_FAILURE() << "offsets beyond COMPASS_OFFS_MAX were exported";
  } catch (const DegenerateData& e) {
    EXPECT_NE(std::string(e.what()).find("exceeds 1000, the log's COMPASS_OFFS_MAX"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("--force"), std::string::npos) << e.what();
  }
  const Vehicle ulg = vehicle(cfg, SimFormat::Ulog, {});
  ASSERT_GT(bin.truth.b.cwiseAbs().maxCoeff(), 1.3);
  try {
    export_calibration_file(calibrated(ulg, SimFormat::Ulog), "big.json", request("px4"));
    ADD_FAILURE() << "offsets beyond 1.3 gauss were exported";
  } catch (const DegenerateData& e) {
    EXPECT_NE(std::string(e.what()).find("MAG_MAX_OFFSET_LEN"), std::string::npos) << e.what();
  }
  ExportRequest forced = request("px4");
  forced.force = true;
  EXPECT_FALSE(export_calibration_file(calibrated(ulg, SimFormat::Ulog), "big.json", forced).out_of_range.empty());
}

// A calibration delivered "marginal" (the log's calibration as the prior, beyond
// --max-predicted-error) is written without --force, with one warning naming its predicted error
// at 0/30/60°; "poor" still needs --force.
TEST(ExportChecks, MarginalCalibrationIsWrittenWithItsPredictedError) {
  VehicleCompasses v;
  const Vehicle veh = vehicle(procedure(9), SimFormat::Dataflash, v);
  CalibrationFile cal = calibrated(veh, SimFormat::Dataflash);
  cal.quality = "marginal";
  cal.predicted_heading_error_deg = std::array<double, 3>{6.3, 7.5, 9.7};
  const ExportResult r = export_calibration_file(cal, "marginal.json", request("ardupilot"));
  EXPECT_NE(r.text.find("COMPASS_OFS_X"), std::string::npos) << r.text;
  const auto warned = std::count_if(r.warnings.begin(), r.warnings.end(),
                                    [](const std::string& w) { return w.find("\"marginal\"") != std::string::npos; });
  EXPECT_EQ(warned, 1);
  for (const std::string& w : r.warnings)
    if (w.find("\"marginal\"") != std::string::npos) EXPECT_NE(w.find("6.3 / 7.5 / 9.7° at tilt 0/30/60°"), std::string::npos) << w;
  cal.quality = "poor";
  EXPECT_THROW(export_calibration_file(cal, "poor.json", request("ardupilot")), DegenerateData);
}

// A calibration delivered "poor" (--accept-poor beyond --max-predicted-error) needs --force.
TEST(ExportChecks, PoorCalibrationNeedsForce) {
  VehicleCompasses v;
  SimConfig weak = procedure(9);  // hardly tilted, noisy: the motion leaves the calibration loose
  weak.tilt_deg = 12;
  weak.mag_noise = 0.02;
  const Vehicle veh = vehicle(weak, SimFormat::Dataflash, v);
  CalibrateOptions opt;
  opt.max_predicted_error = 1e-9;
  opt.accept_poor = true;
  const CalibrationFile cal = calibrated(veh, SimFormat::Dataflash, -1, opt);
  ASSERT_EQ(cal.quality, "poor");
  try {
    export_calibration_file(cal, "poor.json", request("ardupilot"));
    ADD_FAILURE() << "a poor calibration was exported";
  } catch (const DegenerateData& e) {
    EXPECT_NE(std::string(e.what()).find("\"poor\""), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("--force"), std::string::npos) << e.what();
  }
  ExportRequest forced = request("ardupilot");
  forced.force = true;
  EXPECT_NO_THROW(export_calibration_file(cal, "poor.json", forced));
}

TEST(ExportChecks, FirmwareSettingsRoundTripInTheJson) {
  VehicleCompasses v;
  v.orientations = {101};
  DataflashWriteOptions d;
  d.parameters = {{"CUST_ROT1_ROLL", 10}, {"CUST_ROT1_PITCH", -5}, {"CUST_ROT1_YAW", 80}};
  const Vehicle veh = vehicle(procedure(10), SimFormat::Dataflash, v, d);
  const CalibrationFile cal = calibrated(veh, SimFormat::Dataflash);
  ASSERT_TRUE(cal.firmware.has_value());
  EXPECT_EQ(cal.firmware->firmware, "ardupilot");
  EXPECT_EQ(cal.firmware->settings.at("CUST_ROT1_YAW"), 80);
  EXPECT_LT((cal.firmware->logged - ardupilot_euler_matrix(10 * M_PI / 180, -5 * M_PI / 180, 80 * M_PI / 180)).norm(), 1e-6);
  const CalibrationFile fm = calibration_from_json(
      R"({"format": "ironcal.calibration.v1", "S": [[0,1,0,0],[0,0,1,0],[0,0,0,1]], "field_model": {"total_intensity_uT": 48.5}})", "fm.json");
  EXPECT_NEAR(*fm.model_total_field_tesla, 48.5e-6, 1e-15);
  EXPECT_THROW(calibration_from_json(R"({"format": "ironcal.calibration.v1", "S": [[0,1,0,0],[0,0,1,0],[0,0,0,1]],
                                        "firmware": {"name": "ardupilot", "slot": 0, "logged_orientation": [[2,0,0],[0,1,0],[0,0,1]]}})",
                                     "bad.json"),
               InputError);
}

// A device id above 2^31 (the device type in the top byte): PX4's int32 CAL_MAGn_ID holds its bit
// pattern, written exactly (no float rounding).
TEST(ExportChecks, LargeDeviceIdWrittenAsPx4sInt32) {
  ExportOptions opt;
  opt.format = ExportFormat::Px4;
  opt.raw_units = FieldUnits::Gauss;
  FirmwareOrientation f;
  f.firmware = "px4";
  f.external = 1;
  opt.firmware = f;
  opt.device_id = 0xE1234567u;
  SMat S;
  S << -0.1, 1, 0, 0, 0.05, 0, 1, 0, 0.02, 0, 0, 1;
  const std::string text = export_calibration(S, opt).text;
  EXPECT_NE(text.find("param set CAL_MAG0_ID " + std::to_string(static_cast<std::int32_t>(0xE1234567u)) + "\n"), std::string::npos) << text;
  EXPECT_NE(text.find("param set CAL_MAG0_ROT 0\n"), std::string::npos) << text;
}

// PX4 internal magnetometer (CAL_MAG0_ROT = -1): Magnetometer::ParametersUpdate gives it
// SENS_BOARD_ROT, so no CAL_MAG0_ROT is written and the rest is stated.
TEST(ExportOrientation, Px4InternalMagnetometerFollowsTheBoard) {
  VehicleCompasses v;
  v.external = {0};
  v.board_orientation = 2;  // SENS_BOARD_ROT Yaw90
  const Vehicle veh = vehicle(procedure(13), SimFormat::Ulog, v);
  const CalibrationFile cal = calibrated(veh, SimFormat::Ulog);
  ASSERT_TRUE(cal.firmware.has_value());
  EXPECT_EQ(cal.firmware->external, 0);
  const ExportResult r = export_calibration_file(cal, "cal.json", request("px4"));
  const ParamMap file = parse_params(r.text, true);
  EXPECT_FALSE(file.count("CAL_MAG0_ROT"));
  const Eigen::Matrix3d B = sim_to_frd(), M = rotation_matrix(*find_rotation(px4_fixed_rotations(), 2)).transpose() * B;
  const Headings h = headings(in_sim_axes(px4_chain(merged(cal.firmware->settings, file), 0, false), B, M, 1),
                              in_sim_axes(cal.S, B, M, 1), veh.truth.S, veh.sim);
  report("PX4 internal magnetometer, SENS_BOARD_ROT 2", h);
  ASSERT_EQ(r.warnings.size(), 1u);
  EXPECT_LT(h.max_diff_deg, std::stod(r.warnings[0].substr(r.warnings[0].find("up to ") + 6)) + 0.05);
}

// Custom rotation slots: compass 1 takes CUST_ROT1, compass 2 CUST_ROT2, compass 3 none; one that
// AHRS_ORIENTATION or a compass outside the file uses is not taken.
TEST(ExportOrientation, CustomRotationSlots) {
  EXPECT_EQ(ardupilot_custom_rotation_for(0, {}, {}), 101);
  EXPECT_EQ(ardupilot_custom_rotation_for(1, {}, {}), 102);
  EXPECT_EQ(ardupilot_custom_rotation_for(2, {}, {}), 0);
  EXPECT_EQ(ardupilot_custom_rotation_for(0, {{"AHRS_ORIENTATION", 101}}, {}), 0);
  EXPECT_EQ(ardupilot_custom_rotation_for(0, {{"COMPASS_ORIENT2", 101}}, {0}), 0);     // compass 2 keeps its CUST_ROT1
  EXPECT_EQ(ardupilot_custom_rotation_for(0, {{"COMPASS_ORIENT2", 101}}, {0, 1}), 101);  // compass 2 is re-exported too
}

// ArduPilot before 4.2: COMPASS_ORIENT = 100 (ROTATION_CUSTOM) turns an external compass by
// from_euler(COMPASS_CUS_ROLL/PIT/YAW) in degrees (AP_Compass_Backend::set_rotation). That
// firmware has no CUST_ROTk: the export holds the rotation in COMPASS_CUS_* (one for every
// compass set to 100), exact through the firmware's chain (rotate_field by the exported
// orientation, then correct_field). When another compass of the log uses 100, the nearest fixed
// orientation is written and the rest stated.
TEST(ExportOrientation, ArduPilotOldCustomRotation) {
  VehicleCompasses v;
  v.orientations = {100};
  DataflashWriteOptions d;
  d.firmware = "ArduCopter V4.1.5 (ironcal simulate)";
  d.parameters = {{"COMPASS_CUS_ROLL", 10}, {"COMPASS_CUS_PIT", -5}, {"COMPASS_CUS_YAW", 80}};
  const Vehicle veh = vehicle(procedure(12), SimFormat::Dataflash, v, d);
  const CalibrationFile cal = calibrated(veh, SimFormat::Dataflash);
  ASSERT_TRUE(cal.firmware.has_value());
  EXPECT_EQ(cal.firmware->unsupported, "");
  const Eigen::Matrix3d A = ardupilot_euler_matrix(10 * M_PI / 180, -5 * M_PI / 180, 80 * M_PI / 180);
  EXPECT_LT((cal.firmware->logged - A).norm(), 1e-12);
  const ExportResult r = export_calibration_file(cal, "cal.json", request("ardupilot"));
  const ParamMap file = parse_params(r.text, false);
  EXPECT_EQ(file.at("COMPASS_ORIENT"), 100);
  EXPECT_FALSE(file.count("CUST_ROT1_ROLL") || file.count("CUST_ROT_ENABLE"));
  EXPECT_GT(std::abs(file.at("COMPASS_CUS_YAW")), 70);  // the mounting's 80°, with ironcal's few degrees
  const ParamMap fw = merged(cal.firmware->settings, file);
  const Eigen::Matrix3d B = sim_to_frd();
  const Headings h = headings(in_sim_axes(ardupilot_chain(fw, 0, A), B, B, 1000), in_sim_axes(cal.S, B, B, 1000), veh.truth.S, veh.sim);
  report("ArduPilot COMPASS_ORIENT 100 (before 4.2)", h);
  EXPECT_LT(h.max_diff_deg, 0.01);
  EXPECT_LT(h.firmware_rms, 1.15 * h.truth_rms);

  // A second compass of the log set to 100 (not in this file) holds COMPASS_CUS_*: compass 1 gets
  // the nearest fixed orientation, and the rest is stated.
  CalibrationFile shared = cal;
  shared.firmware->settings["COMPASS_ORIENT2"] = 100;
  const ExportResult f = export_calibration_file(shared, "cal.json", request("ardupilot"));
  const ParamMap ff = parse_params(f.text, false);
  EXPECT_NE(ff.at("COMPASS_ORIENT"), 100);
  EXPECT_FALSE(ff.count("COMPASS_CUS_ROLL"));
  EXPECT_NE(f.text.find("predates ArduPilot 4.2's CUST_ROTk"), std::string::npos) << f.text;
  ASSERT_FALSE(f.warnings.empty());
  const double stated = std::stod(f.warnings[0].substr(f.warnings[0].find("up to ") + 6));
  const Headings hf = headings(in_sim_axes(ardupilot_chain(merged(shared.firmware->settings, ff), 0, A), B, B, 1000),
                               in_sim_axes(cal.S, B, B, 1000), veh.truth.S, veh.sim);
  report("ArduPilot COMPASS_ORIENT 100, COMPASS_CUS_* taken", hf);
  EXPECT_LT(hf.max_diff_deg, stated + 0.05);

  // Without the angles in the log the orientation is unknown, and the export refuses.
  const Vehicle bare = vehicle(procedure(12), SimFormat::Dataflash, v);
  const CalibrationFile unknown = calibrated(bare, SimFormat::Dataflash);
  EXPECT_NE(unknown.firmware->unsupported.find("COMPASS_CUS_ROLL/PIT/YAW"), std::string::npos) << unknown.firmware->unsupported;
  EXPECT_THROW(export_calibration_file(unknown, "cal.json", request("ardupilot")), InputError);
}

// AHRS_ORIENTATION = 100 turns an internal compass by from_euler(AHRS_CUSTOM_ROLL/PIT/YAW):
// degrees from ArduPilot 4.0, radians before (AP_AHRS::set_orientation; ArduPilot issue 12000,
// fixed by pull request 12323); a log that names no version leaves it unknown.
TEST(ExportOrientation, ArduPilotOldBoardCustomRotationFollowsTheVersion) {
  Log log;
  log.firmware = "ardupilot";
  log.parameters = {{"AHRS_ORIENTATION", 100}, {"COMPASS_EXTERNAL", 0}, {"AHRS_CUSTOM_ROLL", 0.2}, {"AHRS_CUSTOM_PIT", -0.1}, {"AHRS_CUSTOM_YAW", 1.5}};
  log.firmware_version = "ArduCopter V3.6.9 (abc)";
  EXPECT_LT((firmware_orientation(log)->logged - ardupilot_euler_matrix(0.2, -0.1, 1.5)).norm(), 1e-12);
  log.firmware_version = "ArduPlane V4.0.3 (abc)";
  EXPECT_LT((firmware_orientation(log)->logged - ardupilot_euler_matrix(0.2 * M_PI / 180, -0.1 * M_PI / 180, 1.5 * M_PI / 180)).norm(), 1e-12);
  log.firmware_version = "";
  EXPECT_NE(firmware_orientation(log)->unsupported.find("firmware version"), std::string::npos) << firmware_orientation(log)->unsupported;
}
