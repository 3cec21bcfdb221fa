#include "pipeline/field_prior.hpp"

#include "ironcal/conventions.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace ironcal::app {

namespace {

double median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

std::string deg(double rad, const char* f = "%.2f") {
  char b[32];
  std::snprintf(b, sizeof b, f, rad2deg(rad));
  return b;
}

}  // namespace

double tesla_per_field_unit(const std::string& u) {
  if (u == "uT") return 1e-6;
  if (u == "gauss") return 1e-4;
  if (u == "mGauss") return 1e-7;
  if (u == "nT") return 1e-9;
  return std::numeric_limits<double>::quiet_NaN();
}

std::optional<FieldPrior> field_prior(const Log& log, const FieldModelOptions& opt) {
  FieldPrior p;
  std::vector<double> utc;
  for (const PositionFix& f : log.position)
    if (std::isfinite(f.unix_s)) utc.push_back(f.unix_s);
  if (opt.location) {
    p.where = *opt.location;
    p.source = "--location";
  } else if (!log.position.empty()) {
    std::vector<double> lat, lon, alt;
    for (const PositionFix& f : log.position) {
      lat.push_back(f.lat_rad);
      lon.push_back(f.lon_rad);
      alt.push_back(f.alt_m);
    }
    // A flight spans kilometres; the main field does not change at that scale.
    p.where = {median(lat), median(lon), median(alt)};
    p.source = "the log's GNSS (" + std::to_string(log.position.size()) + " fixes)";
  } else {
    return std::nullopt;
  }
  if (opt.decimal_year) p.decimal_year = *opt.decimal_year;
  else if (!utc.empty()) p.decimal_year = decimal_year_from_unix_seconds(median(utc));
  else p.decimal_year = opt.fallback_year;
  if (!std::isfinite(p.decimal_year)) {
    p.decimal_year = wmm2025().epoch_year;
    p.warnings.push_back("World Magnetic Model: no date (no --date, no GNSS time in the log): the model's epoch " +
                       std::to_string(p.decimal_year).substr(0, 6) + " is used");
  }
  p.field = magnetic_field(wmm2025(), p.where, p.decimal_year);
  if (!p.field.date_in_validity)
    p.warnings.push_back("World Magnetic Model: the date " + std::to_string(p.decimal_year).substr(0, 7) +
                       " is outside WMM2025's validity (2025.0-2030.0); its field is extrapolated");
  const double per_unit = tesla_per_field_unit(log.field_units);
  if (std::isfinite(per_unit)) p.horizontal_in_log_units = p.field.horizontal_tesla / per_unit;
  return p;
}

std::optional<std::string> inclination_disagreement(const FieldPrior& prior, double incl, double sigma) {
  const double model_sigma = deg2rad(0.2);  // NOAA's stated 1σ of I (docs/wmm.md)
  const double diff = incl - prior.field.inclination_rad;
  const double allowed = std::max(deg2rad(2.0), 3 * std::hypot(sigma, model_sigma));
  if (std::abs(diff) <= allowed) return std::nullopt;
  return "the inclination found (" + deg(incl) + "°) differs from the World Magnetic Model's at " + prior.source + " (" +
         deg(prior.field.inclination_rad) + "°) by " + deg(diff, "%+.2f") +
         "°: the field where the log was recorded is disturbed (steel, a building, the vehicle itself), or the location is wrong";
}

}  // namespace ironcal::app
