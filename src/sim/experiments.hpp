// The paper's experiments in simulation (section V): the three cases of initial-heading and
// inclination error, each method's heading test, estimates over time, and the with-each-axis-up
// rotations of Figs. 5–6. `ironcal reproduce` prints and writes what these compute.
#pragma once

#include "pipeline/calibrate.hpp"
#include "sim/evaluate.hpp"
#include "sim/simulate.hpp"

#include <string>
#include <vector>

namespace ironcal::app {

/// A case of section V.A: the guesses' errors against the truth (deg).
struct PaperCase {
  const char* name;
  double heading0_error_deg, inclination_error_deg;
};
inline constexpr PaperCase kPaperCases[3] = {{"case1", 0, 0}, {"case2", 3, -1}, {"case3", 10, -5}};

/// One method on one simulated log with the guesses of `c` (truth + the case's errors).
struct CaseRun {
  CalibrationResult calibration;
  HeadingTest heading;
  double heading0_error_deg = 0, inclination_error_deg = 0;  ///< estimate − truth
};
CaseRun run_case(const Log& log, const SimTruth& truth, Method method, const PaperCase& c);

/// The keys of Table I that `reproduce` reports, in order, with their method and case.
struct TableKey {
  std::string key;
  Method method;
  int case_index;
};
std::vector<TableKey> table1_keys();

/// `ironcal reproduce`: runs every key over `seeds` seeds; returns the JSON (shape of issue 6)
/// and, when `out_dir` is not empty, writes the per-seed-1 CSVs that scripts/figures.py plots.
std::string run_reproduce(int seeds, const std::string& out_dir, std::string* table_text);

/// Figs. 5–6: the horizontal components of the field while turning with each body axis up,
/// and the fitted ellipse of each curve.
struct AxisUpCurve {
  int up_axis = 0;
  std::vector<Eigen::Vector2d> points;
  Eigen::Vector2d center = Eigen::Vector2d::Zero();
  double axis_ratio = 1;  ///< minor/major of the fitted ellipse (1 = circle)
  double mean_radius = 0;
};
std::vector<AxisUpCurve> axis_up_curves(const Eigen::Matrix<double, 3, 4>& S, const SimTruth& truth, int points = 36);

/// Is the reported uncertainty honest? Over `seeds` simulations of the paper's procedure, the
/// calibration's (`opt`, the default) errors of ψ0 and θ against its own 1-σ (NEES, 1 when
/// consistent) and against the Cramér–Rao bound of the procedure (the Fisher information of eq. 12 at the truth, with
/// the true attitude and the true magnetometer noise).
struct UncertaintyStudy {
  int seeds = 0;
  double nees_heading0 = 0, nees_inclination = 0;     ///< mean of (error/σ)²
  double rms_error_heading0_deg = 0, rms_error_inclination_deg = 0;
  double crb_heading0_deg = 0, crb_inclination_deg = 0;  ///< √ of the bound, mean over seeds
  double reported_sigma_heading0_deg = 0, reported_sigma_inclination_deg = 0;
};
UncertaintyStudy uncertainty_study(int seeds, const SimConfig& base = SimConfig{}, const CalibrateOptions& opt = CalibrateOptions{});

}  // namespace ironcal::app
