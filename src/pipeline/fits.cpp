// The attitude-independent baselines (sphere, ellipsoid) behind the pipeline's result type.
#include "ironcal/ellipsoid_fit.hpp"
#include "pipeline/calibrate_internal.hpp"
#include "util/errors.hpp"

namespace ironcal::app::detail {

CalibrationResult run_attitude_free_fit(const Log& log, Method method, const CalibrateOptions& opt) {
  CalibrationResult r;
  r.method = method;
  r.log_path = log.path;
  r.warnings = log.warnings;
  double norm_sum = 0;
  for (const MagSample& m : log.mag) norm_sum += m.mag.norm();
  const double field_norm = log.mag.empty() ? 1.0 : norm_sum / log.mag.size();
  if (method == Method::Sphere) {
    SphereFitAccumulator<double> acc;
    for (const MagSample& m : log.mag) acc.add(m.mag);
    const SphereFitResult<double> fit = solve_sphere(acc);
    if (fit.status != FitStatus::Ok) throw DegenerateData(log.path + ": sphere fit failed (" + to_string(fit.status) + "): rotate the device through many orientations");
    r.S = fit.S;
  } else {
    EllipsoidFitAccumulator<double> acc;
    for (const MagSample& m : log.mag) acc.add(m.mag);
    const EllipsoidFitResult<double> fit = solve_ellipsoid(acc, field_norm);
    if (fit.status != FitStatus::Ok) throw DegenerateData(log.path + ": ellipsoid fit failed (" + to_string(fit.status) + "): rotate the device through many orientations, tilted as well as level");
    r.S = fit.S;
  }
  r.horizontal_field = opt.horizontal_field ? *opt.horizontal_field : field_norm;
  r.samples_used = static_cast<long>(log.mag.size());
  double ss = 0;
  for (const MagSample& m : log.mag) {
    const double e = compensate<double>(r.S, m.mag).norm() - field_norm;
    ss += e * e;
  }
  r.residual_rms = log.mag.empty() ? 0 : std::sqrt(ss / log.mag.size());
  fill_soft_hard(r);
  return r;
}

}  // namespace ironcal::app::detail
