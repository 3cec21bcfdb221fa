// Evaluations of a calibration: the paper's rotation-table heading test (section V.C) against a
// simulation's truth, and the heading error against a real log's ground-truth attitude.
#pragma once

#include "io/log.hpp"
#include "sim/simulate.hpp"

#include <Eigen/Core>
#include <vector>

namespace ironcal::app {

struct TiltResult {
  double tilt_deg = 0;
  double max_abs_deg = 0;  ///< largest |heading error| of the points
  double std_deg = 0;      ///< standard deviation about the mean (the paper's Table I)
  double rms_deg = 0;
  std::vector<double> errors_deg;
};

struct HeadingTest {
  std::vector<TiltResult> tilts;
  double worst_max_abs_deg() const;
};

/// Section V.C: at each tilt (about the body `tilt_axis`), `points` headings over one turn; the
/// raw reading is the truth's noise-free distortion of the field, the error is the azimuth of
/// R·S·φ (conventions.hpp). S = identity_calibration() gives the "before compensation" curve.
/// S is of the log as written (a ULog or DataFlash file's FRD axes and unit, SimTruth::log_axes).
HeadingTest heading_test(const Eigen::Matrix<double, 3, 4>& S, const SimTruth& truth,
                         const std::vector<double>& tilts_deg = {0, 30, 60}, int points = 12,
                         TiltAxis tilt_axis = TiltAxis::X);

struct GroundTruthEvaluation {
  long samples = 0;
  double offset_deg = 0;  ///< circular mean of the error (the field's azimuth in the reference frame)
  double rms_deg = 0, p95_deg = 0, max_deg = 0;  ///< of the error less the offset
};

/// Heading error of S against the log's gt_q* attitude at each magnetometer sample (over the
/// `moving` samples where the log has that column), of every `mag_stride`-th sample. Throws
/// InputError when the log has no truth.
GroundTruthEvaluation evaluate_against_ground_truth(const Eigen::Matrix<double, 3, 4>& S, const Log& log, std::size_t mag_stride = 1);

}  // namespace ironcal::app
