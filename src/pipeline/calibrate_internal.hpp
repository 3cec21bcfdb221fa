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

/// The attitude-independent baselines, sphere and ellipsoid (fits.cpp).
CalibrationResult run_attitude_free_fit(const Log& log, Method method, const CalibrateOptions& opt);

}  // namespace ironcal::app::detail
