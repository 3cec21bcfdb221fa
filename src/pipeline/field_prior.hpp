// Where and when a log was recorded gives, through the World Magnetic Model, the field the
// calibration should find: the inclination (a prior that keeps the vertical axis determined on
// level, yaw-only logs, and gives the sign a mirrored magnetometer map leaves open) and the
// horizontal intensity (the scale of S, so the calibrated field is in real units).
#pragma once

#include "io/log.hpp"
#include "ironcal/conventions.hpp"
#include "pipeline/wmm.hpp"

#include <limits>
#include <optional>
#include <string>
#include <vector>

namespace ironcal::app {

struct FieldModelOptions {
  std::optional<GeodeticPosition> location;  ///< --location; else the log's GNSS fixes (median)
  std::optional<double> decimal_year;        ///< --date; else the fixes' UTC; else fallback_year
  double fallback_year = std::numeric_limits<double>::quiet_NaN();  ///< today, from the caller
  /// σ of the inclination prior: the model's own 0.2° (NOAA) plus the crustal and local
  /// disturbances a vehicle or a building adds (docs/wmm.md).
  double inclination_sigma_rad = deg2rad(1.0);
};

struct FieldPrior {
  MagneticField field;
  GeodeticPosition where;
  double decimal_year = 0;
  std::string source;  ///< "--location" or "the log's GNSS (N fixes)"
  /// The horizontal intensity in the log's field units; empty when the log does not say its unit.
  std::optional<double> horizontal_in_log_units;
  /// The date outside the model's validity, or no date known.
  std::vector<std::string> warnings;
};

/// Tesla per unit of Log::field_units (uT, gauss, mGauss, nT); NaN for "log" or an unknown one.
double tesla_per_field_unit(const std::string& field_units);

/// The model's field for the log, or nothing without a location (no --location, no fix).
/// Warns (FieldPrior::warnings) when the date is outside the model's validity or not known.
std::optional<FieldPrior> field_prior(const Log& log, const FieldModelOptions& opt);

/// A warning when the estimated inclination (rad, with its 1σ) is further from the model's than
/// the two can explain (3σ of both, and at least 2°): a disturbed site or the wrong location.
std::optional<std::string> inclination_disagreement(const FieldPrior& prior, double inclination_rad,
                                                    double inclination_sigma_rad);

}  // namespace ironcal::app
