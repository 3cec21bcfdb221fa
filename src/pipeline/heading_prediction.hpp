// The heading error a calibration's covariance predicts (docs/accuracy.md, "predicted error"):
// stored once in CalibrationResult::prediction by calibrate(), read by the reports. Every term is
// a 1-σ RMS over the 12 points of the heading test per tilt (0/30/60°), at a field (m0, θ).
#pragma once

#include "pipeline/calibrate.hpp"

#include <initializer_list>

namespace ironcal::app {

/// Propagates S's covariance to the heading at the 12 points of the heading test per tilt
/// (0/30/60°) at the estimated field, tilted from r.prediction_up. Not available without a
/// covariance or a field.
HeadingPrediction predict_heading_error(const CalibrationResult& r);

/// The same from S, its covariance and a field (m0 in S's units, inclination rad); `up_body`:
/// the body axis that is up at tilt 0 (the paper's body frame: +z; an FRD log's: −z). Linear in
/// S's error; where that exceeds 10° at any tilt (the field's error a large part of its horizontal
/// component, where the heading is far from linear), the larger of it and drawn_heading_error.
HeadingPrediction predict_heading_error(const Eigen::Matrix<double, 3, 4>& S, const Eigen::Matrix<double, 12, 12>& S_cov,
                                        double m0, double inclination, const Eigen::Vector3d& up_body = Eigen::Vector3d::UnitZ());

/// The RMS heading error at the same test points over 2000 draws of S from N(S, S_cov) (a fixed
/// seed: reproducible, the same draws to rounding on every platform), each draw's heading
/// against S's, wrapped to ±180°.
HeadingPrediction drawn_heading_error(const Eigen::Matrix<double, 3, 4>& S, const Eigen::Matrix<double, 12, 12>& S_cov,
                                      double m0, double inclination, const Eigen::Vector3d& up_body = Eigen::Vector3d::UnitZ());

/// RMS of the heading difference between S and S_ref at the test points, the raw readings made
/// by S_ref's distortion: the error of S if S_ref were right.
HeadingPrediction heading_difference(const Eigen::Matrix<double, 3, 4>& S, const Eigen::Matrix<double, 3, 4>& S_ref,
                                     double m0, double inclination);

/// The heading error of a field c·I left in the raw readings (c per A, I of mean square
/// amps_mean_square A², about 0 A or Ī), through S at the test points.
HeadingPrediction current_heading_error(const Eigen::Matrix<double, 3, 4>& S, const Eigen::Vector3d& c,
                                        double amps_mean_square, double m0, double inclination);

/// Root of the sum of squares per tilt of the available terms; available when any is.
HeadingPrediction combine_rss(std::initializer_list<HeadingPrediction> terms);

}  // namespace ironcal::app
