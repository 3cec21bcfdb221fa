// `ironcal export`: each format is parsed back and THE FIRMWARE'S formula (src/io/export.hpp,
// from AP_Compass_Backend::correct_field and PX4 calibration::Magnetometer::Correct) is applied
// to raw samples, then compared with ironcal's compensate(S, m) up to the documented
// normalisation (determinant 1) and, for symmetric-matrix firmware, the residual rotation.
#include "io/export.hpp"
#include "ironcal/distortion.hpp"
#include "util/errors.hpp"

#include "cli_harness.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <regex>
#include <sstream>
#include <sys/wait.h>
#include <unistd.h>

namespace fs = std::filesystem;
using namespace ironcal;
using namespace ironcal::app;
using SMat = Eigen::Matrix<double, 3, 4>;

namespace {

constexpr double kPiT = 3.14159265358979323846;

Eigen::Matrix3d symmetric_soft_iron() {
  Eigen::Matrix3d P;
  P << 1.10, 0.05, -0.03, 0.05, 0.93, 0.02, -0.03, 0.02, 1.04;
  return 0.8 * P;  // S also rescales to the horizontal field: det ≠ 1
}
const Eigen::Vector3d kHardIron(0.12, -0.08, 0.21);  // gauss
// k⁻¹ = R0·P0 with R0 a 4° rotation: the rotated case with a known residual rotation.
const Eigen::Matrix3d kR0 = Eigen::AngleAxisd(4 * kPiT / 180, Eigen::Vector3d(0.3, -0.2, 1).normalized()).toRotationMatrix();

SMat make_S(const Eigen::Matrix3d& kinv) {
  SMat S;
  S.col(0) = -kinv * kHardIron;
  S.rightCols<3>() = kinv;
  return S;
}
SMat symmetric_S() { return make_S(symmetric_soft_iron()); }
SMat rotated_S() { return make_S(kR0 * symmetric_soft_iron()); }

/// Raw readings (gauss) of random body fields of 0.5 gauss under the distortion of S.
std::vector<Eigen::Vector3d> raw_samples(const SMat& S) {
  const Eigen::Matrix3d k = S.rightCols<3>().inverse();
  std::mt19937 rng(7);
  std::normal_distribution<double> n;
  std::vector<Eigen::Vector3d> out;
  for (int i = 0; i < 50; ++i) out.push_back(k * (0.5 * Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized()) + kHardIron);
  return out;
}

bool comment(const std::string& line) { return line.empty() || line[0] == '#'; }

// Mission Planner NAME,VALUE, read as the simulator's --prior-cal reads it.
ParamMap parse_ardupilot(const std::string& text) { return parse_ardupilot_param_file(text, "export.param"); }

ParamMap parse_px4_script(const std::string& text) {  // nsh: param set NAME VALUE
  ParamMap p;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) {
    if (comment(line)) continue;
    std::istringstream l(line);
    std::string param, set, name;
    double v;
    l >> param >> set >> name >> v;
    EXPECT_TRUE(param == "param" && set == "set" && l) << line;
    p[name] = v;
  }
  return p;
}

ParamMap parse_qgc(const std::string& text) {  // vehicle \t component \t name \t value \t type
  ParamMap p;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) {
    if (comment(line)) continue;
    std::vector<std::string> f;
    std::istringstream l(line);
    for (std::string cell; std::getline(l, cell, '\t');) f.push_back(cell);
    EXPECT_EQ(f.size(), 5u) << line;
    if (f.size() != 5) continue;
    EXPECT_EQ(f[0], "1");
    EXPECT_EQ(f[1], "1");
    EXPECT_EQ(f[4], "9");  // MAV_PARAM_TYPE_REAL32
    p[f[2]] = std::stod(f[3]);
  }
  return p;
}

SMat parse_c_header(const std::string& text) {
  const size_t at = text.find("static const float ironcal_S[3][4] = {");
  EXPECT_NE(at, std::string::npos);
  const std::string body = text.substr(at, text.find("};", at) - at);
  const std::regex number(R"([-+]?[0-9]\.[0-9]+e[-+][0-9]+f)");
  std::vector<double> v;
  for (auto it = std::sregex_iterator(body.begin(), body.end(), number); it != std::sregex_iterator(); ++it)
    v.push_back(std::stod(it->str()));
  EXPECT_EQ(v.size(), 12u);
  SMat S = SMat::Zero();
  for (size_t i = 0; i < v.size() && i < 12; ++i) S(i / 4, i % 4) = v[i];
  return S;
}

/// The header's ironcal_apply, transcribed.
Eigen::Vector3d c_header_apply(const SMat& S, const Eigen::Vector3d& raw) {
  return S.col(0) + S.rightCols<3>() * raw;
}

void expect_close(const Eigen::Vector3d& got, const Eigen::Vector3d& want, double rel) {
  EXPECT_LE((got - want).norm(), rel * want.norm()) << "got " << got.transpose() << " want " << want.transpose();
}

ExportResult run_export(const SMat& S, ExportFormat f, FieldUnits units, int instance = 0, bool custom_rotation = true) {
  ExportOptions opt;
  opt.format = f;
  opt.raw_units = units;
  opt.instance = instance;
  opt.ardupilot_custom_rotation = custom_rotation;
  return export_calibration(S, opt);
}

}  // namespace

TEST(ExportSplit, PolarDecompositionRecoversRotationAndHardIron) {
  const SymmetricSplit s = split_symmetric(rotated_S());
  EXPECT_NEAR(s.rotation_deg, 4.0, 1e-9);
  EXPECT_LE((s.R - kR0).norm(), 1e-12);
  EXPECT_LE((s.P - symmetric_soft_iron()).norm(), 1e-12);
  EXPECT_LE((s.hard_iron - kHardIron).norm(), 1e-12);
  EXPECT_NEAR((s.P / s.det_scale).determinant(), 1.0, 1e-12);
  EXPECT_LT(split_symmetric(symmetric_S()).rotation_deg, 1e-6);
}

TEST(ExportSplit, RefusesFlippedOrSingularMatrix) {
  SMat S = symmetric_S();
  S.col(1) *= -1;
  EXPECT_THROW(split_symmetric(S), InputError);
  S.col(1).setZero();
  EXPECT_THROW(split_symmetric(S), InputError);
}

// ArduPilot: AP_Compass_Backend::correct_field. Log in gauss, parameters in mGauss.
TEST(ExportArduPilot, SymmetricExactThroughFirmwareFormula) {
  const SMat S = symmetric_S();
  const ExportResult r = run_export(S, ExportFormat::ArduPilot, FieldUnits::Gauss);
  EXPECT_TRUE(r.warnings.empty());
  EXPECT_EQ(r.text.find("residual rotation"), std::string::npos);
  const ParamMap p = parse_ardupilot(r.text);
  EXPECT_EQ(p.size(), 10u);
  EXPECT_EQ(p.at("COMPASS_SCALE"), 1.0);
  const double c = split_symmetric(S).det_scale;
  for (const Eigen::Vector3d& m : raw_samples(S))
    expect_close(ardupilot_correct_field(ardupilot_compass(p, 0), 1000 * m, Eigen::Vector3d::Zero()), 1000 * compensate(S, m) / c, 1e-6);
}

// COMPASS_ORIENT2 = 102 (CUST_ROT2) holds the rotation: rotate_field's custom matrix, then correct_field,
// reproduce ironcal's field exactly.
TEST(ExportArduPilot, RotatedExactThroughTheCustomOrientation) {
  const SMat S = rotated_S();
  const ExportResult r = run_export(S, ExportFormat::ArduPilot, FieldUnits::Gauss, 1);
  ASSERT_EQ(r.warnings.size(), 1u);
  EXPECT_NE(r.warnings[0].find("COMPASS_ORIENT2 = 102 holds the magnetometer's rotation (CUST_ROT2_*)"), std::string::npos) << r.warnings[0];
  EXPECT_NE(r.text.find("load this file again"), std::string::npos);  // CUST_ROT_ENABLE needs a reboot first
  const ParamMap p = parse_ardupilot(r.text);
  EXPECT_EQ(p.at("COMPASS_ORIENT2"), kArduPilotCustomRotation1 + 1);  // its own slot, not compass 1's CUST_ROT1
  EXPECT_FALSE(p.count("CUST_ROT1_ROLL"));
  EXPECT_EQ(p.at("CUST_ROT_ENABLE"), 1);
  const SymmetricSplit s = split_symmetric(S);
  const Eigen::Matrix3d C = ardupilot_orientation(p, 1);
  EXPECT_LT((C - s.R).norm(), 1e-7);
  for (const Eigen::Vector3d& m : raw_samples(S))
    expect_close(ardupilot_correct_field(ardupilot_compass(p, 1), C * (1000 * m), Eigen::Vector3d::Zero()),
                 1000 * compensate(S, m) / s.det_scale, 1e-6);
}

// ArduPilot's Euler convention (Matrix3::from_euler, 321) and its inverse.
TEST(ExportArduPilot, EulerMatrixIsYawPitchRollAndInverts) {
  const double r = 0.1, p = -0.2, y = 2.5;
  const Eigen::Matrix3d want = (Eigen::AngleAxisd(y, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(p, Eigen::Vector3d::UnitY()) *
                                Eigen::AngleAxisd(r, Eigen::Vector3d::UnitX())).toRotationMatrix();
  EXPECT_LT((ardupilot_euler_matrix(r, p, y) - want).norm(), 1e-12);
  EXPECT_LT((ardupilot_euler_angles(want) - Eigen::Vector3d(r, p, y)).norm(), 1e-12);
  EXPECT_LT((ardupilot_orientation({{"COMPASS_ORIENT", 2}}, 0) -
             Eigen::AngleAxisd(kPiT / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix()).norm(), 1e-12);  // Yaw90
  EXPECT_THROW(ardupilot_orientation({{"COMPASS_ORIENT", 100}}, 0), InputError);  // the pre-4.2 custom: not modelled
  EXPECT_EQ(ardupilot_orientation({}, 0), Eigen::Matrix3d::Identity());
}

// With --no-custom-rotation the rotation is left out (no fixed step is near it) and reported.
TEST(ExportArduPilot, WithoutCustomRotationDiffersByTheReportedRotation) {
  const SMat S = rotated_S();
  const ExportResult r = run_export(S, ExportFormat::ArduPilot, FieldUnits::Gauss, 1, false);
  ASSERT_EQ(r.warnings.size(), 1u);
  EXPECT_NE(r.warnings[0].find("compass 2: a rotation of 4 deg is left out"), std::string::npos) << r.warnings[0];
  EXPECT_NE(r.warnings[0].find("deg of heading error level"), std::string::npos) << r.warnings[0];
  EXPECT_NE(r.text.find("# warning: compass 2: a rotation of 4 deg"), std::string::npos);
  const ParamMap p = parse_ardupilot(r.text);
  EXPECT_TRUE(p.count("COMPASS_OFS2_X") && p.count("COMPASS_DIA2_Z") && p.count("COMPASS_ODI2_Y") && p.count("COMPASS_SCALE2"));
  EXPECT_FALSE(p.count("COMPASS_ORIENT2"));
  const SymmetricSplit s = split_symmetric(S);
  double max_angle = 0;
  for (const Eigen::Vector3d& m : raw_samples(S)) {
    const Eigen::Vector3d fw = ardupilot_correct_field(ardupilot_compass(p, 1), 1000 * m, Eigen::Vector3d::Zero()), ic = 1000 * compensate(S, m) / s.det_scale;
    expect_close(s.R * fw, ic, 1e-6);  // the difference is exactly the residual rotation
    max_angle = std::max(max_angle, std::acos(std::min(1.0, fw.dot(ic) / (fw.norm() * ic.norm()))) * 180 / kPiT);
  }
  EXPECT_GT(max_angle, 1.0);  // the residual is real, not lost in the tolerance
  EXPECT_LE(max_angle, 4.0 + 1e-6);
}

// The heading error reported for a left-out rotation: a pure yaw of 3° leaves exactly 3°.
TEST(ExportSplit, HeadingErrorLeftByAYawIsTheYaw) {
  const Eigen::Matrix3d yaw = Eigen::AngleAxisd(3 * kPiT / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  EXPECT_NEAR(heading_error_left_deg(yaw, 1.0), 3.0, 1e-9);
  const Eigen::Matrix3d roll = Eigen::AngleAxisd(3 * kPiT / 180, Eigen::Vector3d::UnitX()).toRotationMatrix();
  EXPECT_GT(heading_error_left_deg(roll, 1.2), 3.0);  // a tilt of the sensor moves the vertical field into the heading
}

// PX4: calibration::Magnetometer::Correct, gauss.
TEST(ExportPx4, ScriptSymmetricExactAndRotatedByResidual) {
  for (const SMat& S : {symmetric_S(), rotated_S()}) {
    const ExportResult r = run_export(S, ExportFormat::Px4, FieldUnits::Gauss, 2);
    const ParamMap p = parse_px4_script(r.text);
    EXPECT_EQ(p.size(), 9u);
    EXPECT_TRUE(p.count("CAL_MAG2_XOFF") && p.count("CAL_MAG2_ZSCALE") && p.count("CAL_MAG2_YODIAG"));
    const SymmetricSplit s = split_symmetric(S);
    for (const Eigen::Vector3d& m : raw_samples(S))
      expect_close(s.R * px4_apply(p, 2, m), compensate(S, m) / s.det_scale, 1e-6);
  }
}

TEST(ExportQgc, TabSeparatedRowsThroughPx4Formula) {
  const SMat S = symmetric_S();
  const ExportResult r = run_export(S, ExportFormat::Qgc, FieldUnits::MilliGauss);
  EXPECT_NE(r.text.find("# Vehicle-Id Component-Id Name Value Type\n"), std::string::npos);
  const ParamMap p = parse_qgc(r.text);
  EXPECT_EQ(p.size(), 9u);
  const double c = split_symmetric(S).det_scale;
  for (const Eigen::Vector3d& m : raw_samples(S))  // log in mGauss, PX4 in gauss
    expect_close(px4_apply(p, 0, m), compensate(S, Eigen::Vector3d(1000 * m)) / 1000 / c, 1e-6);
}

TEST(ExportCHeader, FullMatrixExactEvenWhenRotated) {
  const SMat S = rotated_S();
  const ExportResult r = run_export(S, ExportFormat::CHeader, FieldUnits::Gauss);
  EXPECT_TRUE(r.warnings.empty());
  EXPECT_NE(r.text.find("static inline void ironcal_apply(const float raw[3], float out[3])"), std::string::npos);
  const SMat parsed = parse_c_header(r.text);
  for (const Eigen::Vector3d& m : raw_samples(S)) expect_close(c_header_apply(parsed, m), compensate(S, m), 1e-6);
}

TEST(ExportOptions, BadInstanceAndNames) {
  EXPECT_THROW(run_export(symmetric_S(), ExportFormat::ArduPilot, FieldUnits::MilliGauss, 3), InputError);
  EXPECT_THROW(run_export(symmetric_S(), ExportFormat::Px4, FieldUnits::Gauss, 4), InputError);
  EXPECT_THROW(parse_export_format("betaflight"), InputError);
  EXPECT_THROW(parse_field_units("tesla"), InputError);
  EXPECT_EQ(unit_factor(FieldUnits::MicroTesla, FieldUnits::MilliGauss), 10.0);
}

// ---- CLI ----
namespace {

using ironcal::test::slurp;



class ExportCli : public ironcal::test::CliTest {
 protected:
  void SetUp() override {
    CliTest::SetUp();
    const SMat S = rotated_S();
    std::ofstream cal(dir / "cal.json");
    cal.precision(17);
    cal << "{\"format\": \"ironcal.calibration.v1\", \"method\": \"test\", \"S\": [";
    for (int i = 0; i < 3; ++i) {
      cal << (i ? "," : "") << "[";
      for (int j = 0; j < 4; ++j) cal << (j ? "," : "") << S(i, j);
      cal << "]";
    }
    cal << "], \"horizontal_field\": 0.2, \"inclination_deg\": 60}\n";  // 0.4 gauss: an Earth field
  }
};

}  // namespace

TEST_F(ExportCli, WritesFileAtomicallyAndWarnsOfRotation) {
  const ironcal::test::CmdResult r = run("export " + p("cal.json") + " --format ardupilot --field-units gauss -o " + p("out.param"));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.err.find("warning: COMPASS_ORIENT = 101 holds the magnetometer's rotation (CUST_ROT1_*)"), std::string::npos) << r.err;
  EXPECT_EQ(parse_ardupilot(slurp(dir / "out.param")).size(), 15u);  // + ORIENT, CUST_ROT_ENABLE, CUST_ROT1_*
  const ironcal::test::CmdResult internal =
      run("export " + p("cal.json") + " --format ardupilot --field-units gauss --no-custom-rotation -o " + p("out.param"));
  ASSERT_EQ(internal.status, 0) << internal.err;
  EXPECT_NE(internal.err.find("warning: compass 1: a rotation of 4 deg"), std::string::npos) << internal.err;
  const ParamMap pm = parse_ardupilot(slurp(dir / "out.param"));
  EXPECT_EQ(pm.size(), 10u);
  for (const auto& e : fs::directory_iterator(dir))  // no temporary left beside the output
    EXPECT_TRUE(e.path().filename() == "cal.json" || e.path().filename() == "out.param" ||
                e.path().filename() == "stdout" || e.path().filename() == "stderr") << e.path();
}

TEST_F(ExportCli, StdoutByDefault) {
  const ironcal::test::CmdResult r = run("export " + p("cal.json") + " --format c-header");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("ironcal_S[3][4]"), std::string::npos);
}

TEST_F(ExportCli, UnknownFormatExit2AndOutputUntouched) {
  { std::ofstream(dir / "out.param") << "old\n"; }
  const ironcal::test::CmdResult r = run("export " + p("cal.json") + " --format betaflight -o " + p("out.param"));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("--format"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_EQ(slurp(dir / "out.param"), "old\n");
}

TEST_F(ExportCli, UnreadableCalibrationExit2) {
  const ironcal::test::CmdResult r = run("export " + p("missing.json") + " --format px4 -o " + p("out.txt"));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("missing.json"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir / "out.txt"));
}

TEST(ExportArduPilot, TakesANearby90DegreeStep) {
  const Eigen::Matrix3d Rz = Eigen::AngleAxisd(91 * kPiT / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const ExportResult r = run_export(make_S(Rz * symmetric_soft_iron()), ExportFormat::ArduPilot, FieldUnits::MilliGauss, 0, false);
  ASSERT_EQ(r.warnings.size(), 1u);
  EXPECT_EQ(parse_ardupilot(r.text).at("COMPASS_ORIENT"), 2);  // Yaw90, the fixed step nearest to 91°
  EXPECT_NE(r.warnings[0].find("compass 1: a rotation of 1 deg is left out"), std::string::npos) << r.warnings[0];
}

// An offset beyond COMPASS_OFFS_MAX (1800 mGauss): ArduPilot would not arm, so export refuses
// (exit 3, one line, no file) unless --force, which writes it with a warning.
TEST_F(ExportCli, OutOfRangeOffsetIsRefusedUnlessForced) {
  {
    std::ofstream cal(dir / "big.json");
    cal << "{\"format\": \"ironcal.calibration.v1\", \"method\": \"test\", \"field_units\": \"mGauss\", "
           "\"horizontal_field\": 200, \"inclination_deg\": 60, \"S\": [[-2500, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}\n";
  }
  const ironcal::test::CmdResult r = run("export " + p("big.json") + " --format ardupilot -o " + p("big.param"));
  EXPECT_EQ(r.status, 3) << r.err;
  EXPECT_NE(r.err.find("exceeds 1800, the default COMPASS_OFFS_MAX"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_FALSE(fs::exists(dir / "big.param"));
  const ironcal::test::CmdResult forced = run("export " + p("big.json") + " --format ardupilot --force -o " + p("big.param"));
  EXPECT_EQ(forced.status, 0) << forced.err;
  EXPECT_NE(forced.err.find("big.json: an offset of 2500 mGauss"), std::string::npos) << forced.err;
  EXPECT_EQ(parse_ardupilot(slurp(dir / "big.param")).at("COMPASS_OFS_X"), -2500);  // added: -b
}

// A calibration that does not say its unit: exit 2 naming --field-units, nothing written.
TEST_F(ExportCli, UnitlessCalibrationNeedsFieldUnits) {
  const ironcal::test::CmdResult r = run("export " + p("cal.json") + " --format px4 -o " + p("out.txt"));
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find("--field-units"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_FALSE(fs::exists(dir / "out.txt"));
  // Several calibrations: one per slot; the same one twice is refused.
  const ironcal::test::CmdResult two = run("export " + p("cal.json") + " " + p("cal.json") + " --format px4 --field-units gauss -o " + p("out.txt"));
  EXPECT_EQ(two.status, 2) << two.err;
  EXPECT_NE(two.err.find("both for compass slot 0"), std::string::npos) << two.err;
}

// The simulator's vehicle flags and a two-compass file through the CLI: compass 1 mounted Yaw90
// (external), compass 2 internal; each calibrated with --mag, both exported into one file.
TEST_F(ExportCli, TwoCompassesFromTheSimulatorInOneFile) {
  ASSERT_EQ(run("simulate --seed 12 --turn 20 --format bin --compasses 2 --compass-orient 2,0 --compass-external 1,0 -o " + p("two.bin")).status, 0);
  for (int i : {0, 1}) {
    const ironcal::test::CmdResult c = run("calibrate " + p("two.bin") + " --mag " + std::to_string(i) + " -o " + p("c" + std::to_string(i) + ".json"));
    ASSERT_EQ(c.status, 0) << c.err;
  }
  const ironcal::test::CmdResult r = run("export " + p("c0.json") + " " + p("c1.json") + " --format ardupilot -o " + p("two.param"));
  ASSERT_EQ(r.status, 0) << r.err;
  const ParamMap pm = parse_ardupilot(slurp(dir / "two.param"));
  EXPECT_EQ(pm.at("COMPASS_ORIENT"), kArduPilotCustomRotation1);
  EXPECT_GT(std::abs(pm.at("CUST_ROT1_YAW")), 80);
  EXPECT_FALSE(pm.count("COMPASS_ORIENT2"));  // internal: AHRS_ORIENTATION applies, not COMPASS_ORIENT2
  EXPECT_TRUE(pm.count("COMPASS_OFS2_X") && pm.count("COMPASS_OFS_X"));
  EXPECT_NE(r.err.find("compass 2: a rotation of"), std::string::npos) << r.err;
  EXPECT_EQ(run("simulate --compasses 2 -o " + p("x.csv")).status, 2);  // CSV has one magnetometer
}
