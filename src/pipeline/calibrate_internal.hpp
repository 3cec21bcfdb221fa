// Pieces of the calibration pipeline shared by its source files (not a public API).
#pragma once

#include "ironcal/ekf14.hpp"
#include "ironcal/refine.hpp"
#include "pipeline/calibrate.hpp"

namespace ironcal::app::detail {

/// The data-derived defaults shared by the estimators (docs/derivation.md).
struct FilterSetup {
  double m0, heading0, inclination, sigma, field_norm;
};

/// Drops the observations outside [from, to] (s).
void keep_time_window(std::vector<Observation>& obs, const TimeWindow& w);
double mean_field_norm(const std::vector<Observation>& obs);
void fill_soft_hard(CalibrationResult& r);
FilterSetup filter_setup(const std::vector<Observation>& obs, const CalibrateOptions& opt,
                         const GlobalInitResult<double>& gi);
Ekf14State<double> run_ekf14_pass(const std::vector<Observation>& obs, const FilterSetup& f,
                                  const Eigen::Matrix<double, 3, 4>& S0, double heading0, double inclination);
CalibrationResult ekf14_result(const Ekf14State<double>& s, const FilterSetup& f);

/// The default method: closed-form start, EKF pass, Gauss–Newton with the gyro bias (refined.cpp).
/// Its own warnings (the χ² gate's) are in the result's.
CalibrationResult run_refined(const Log& log, const Alignment& al, const std::vector<Observation>& obs,
                              const CalibrateOptions& opt, const GlobalInitResult<double>& gi);

/// The σ of the refinement's prior on the gyro-bias change: the alignment's, clamped (refined.cpp).
Eigen::Vector3d gyro_bias_prior_sigma(const Alignment& al);

/// The attitude-independent baselines, sphere and ellipsoid (fits.cpp).
CalibrationResult run_attitude_free_fit(const Log& log, Method method, const CalibrateOptions& opt);

/// What the check against the log's attitude (honest.cpp) says limits a result, for the verdict:
/// a cause and CalibrationResult::limited_by, empty when the motion or the fit does.
struct HonestVerdict {
  std::optional<std::string> cause;
  std::string limited_by;
};

/// Sets r.prediction of a non-default method from its own covariance (r.S_covariance) and the
/// check against the log's attitude, and for any method adds the unmodelled current's heading
/// error. Throws DegenerateData when the check finds no information or, unless accept_poor (then
/// r.poor and a warning), a residual far above the noise.
HonestVerdict honest_prediction(const Log& log, const Alignment& al, const std::vector<Observation>& obs,
                                const CalibrateOptions& opt, CalibrationResult& r, std::vector<std::string>& warnings);

}  // namespace ironcal::app::detail
