// Every method's predicted heading error (docs/derivation.md, "The honest prediction"): its own
// covariance, then what the check against the log's own attitude adds (consistency.hpp), and the
// refusals when the check says the calibration cannot be trusted.
#include "pipeline/calibrate_internal.hpp"
#include "pipeline/consistency.hpp"
#include "pipeline/heading_prediction.hpp"
#include "util/errors.hpp"

#include <cmath>
#include <cstdio>

namespace ironcal::app::detail {

namespace {

/// A residual about the fitted field above this many times the noise at rest (or, without a rest,
/// above this share of the field) is no calibration: the model does not describe the data.
constexpr double kFarNoiseRatio = 10;
constexpr double kFarFieldShare = 0.05;

std::string fmt3(const HeadingPrediction& p) {
  char b[64];
  std::snprintf(b, sizeof b, "%.2f / %.2f / %.2f°", p.rms_deg[0], p.rms_deg[1], p.rms_deg[2]);
  return b;
}

/// Refuses (or with accept_poor marks poor) a result the check finds far off its model.
void judge_misfit(const AttitudeCheck& c, double raw_norm, const CalibrateOptions& opt, CalibrationResult& r,
                  std::vector<std::string>& warnings) {
  const double comp_norm = c.m0 / std::cos(c.inclination);
  const double residual_raw = c.residual_rms * raw_norm / comp_norm;  // in the log's units
  const double ratio = residual_raw / r.noise_at_rest;
  const bool far = std::isfinite(ratio) ? ratio > kFarNoiseRatio : residual_raw > kFarFieldShare * raw_norm;
  if (!far) return;
  char msg[520];
  std::snprintf(msg, sizeof msg,
                "%s's calibration does not fit the log's own attitude: with S fixed, the compensated field scatters "
                "%.3g about the best-fitting field (%s), a heading scatter of %.1f° along the log: the method cannot "
                "model what the data hold (the magnetometer-to-IMU rotation, the soft iron, a trusted heading or "
                "inclination); --method refined models them",
                to_string(r.method), residual_raw,
                std::isfinite(ratio) ? (std::to_string(static_cast<int>(std::lround(ratio))) + "× the noise at rest").c_str()
                                     : "no rest to measure the noise; over 5 % of the field",
                rad2deg(c.heading_residual_rms));
  if (!opt.accept_poor) throw DegenerateData(r.log_path + ": no trustworthy calibration: " + msg + "; --accept-poor writes it anyway");
  r.poor = true;
  warnings.push_back(std::string("poor (written because of --accept-poor): ") + msg);
}

}  // namespace

HonestVerdict honest_prediction(const Log& log, const Alignment& al, const std::vector<Observation>& obs,
                                const CalibrateOptions& opt, CalibrationResult& r, std::vector<std::string>& warnings) {
  HonestVerdict v;
  const bool refined = opt.method == Method::Refined;
  AttitudeCheckOptions co;
  co.current_modelled = r.current.has_value();
  const bool unmodelled_current = !co.current_modelled && current_field_visible(log);
  if (refined && !unmodelled_current) return v;  // refined is its own reference
  co.reference = true;
  // The reference estimates the gyro bias as refined does, unless the attitude is given.
  if (opt.attitude_source == AttitudeSource::Strapdown) co.gyro_bias_sigma = gyro_bias_prior_sigma(al);
  const AttitudeCheck c = check_against_attitude(log, obs, r.S, co);
  HeadingPrediction own = r.prediction, sys, ref, cur;
  if (c.current_per_ampere) cur = current_heading_error(r.S, *c.current_per_ampere, c.amps_mean_square, c.m0, c.inclination);
  if (c.S_ref) {  // what S absorbed of what the attitude explains, and the reference's own error
    sys = heading_difference(r.S, *c.S_ref, c.ref_m0, c.ref_inclination);
    ref = predict_heading_error(*c.S_ref, c.S_ref_cov, c.ref_m0, c.ref_inclination);
  }
  char note[400];
  if (!refined) {
    if (c.degenerate || !c.S_ref)
      throw DegenerateData(r.log_path + ": " + to_string(r.method) + ": the log's attitude does not determine the calibration "
                           "(its information matrix is singular): turn one full turn level, tilt about 30° and turn again");
    if (!r.S_covariance)
      throw DegenerateData(r.log_path + ": " + to_string(r.method) + ": the fit's information matrix is singular: rotate the "
                           "device through many orientations, tilted as well as level");
    own = predict_heading_error(r.S, *r.S_covariance, c.m0, c.inclination);
    judge_misfit(c, mean_field_norm(obs), opt, r, warnings);
    std::snprintf(note, sizeof note,
                  "predicted heading error (1σ at tilt 0/30/60°) of %s: its own covariance %s; against the log's attitude "
                  "(S fixed, field fitted: residual %.3g, heading scatter %.2f°) it differs from the attitude's best S by %s, "
                  "whose own uncertainty is %s",
                  to_string(r.method), fmt3(own).c_str(), c.residual_rms, rad2deg(c.heading_residual_rms), fmt3(sys).c_str(),
                  fmt3(ref).c_str());
    r.notes.push_back(note);
    if (sys.rms_deg[1] * sys.rms_deg[1] > 0.5 * (own.rms_deg[1] * own.rms_deg[1] + sys.rms_deg[1] * sys.rms_deg[1] +
                                                 ref.rms_deg[1] * ref.rms_deg[1] + cur.rms_deg[1] * cur.rms_deg[1])) {
      v.limited_by = "method";
      v.cause = std::string(to_string(r.method)) + "'s calibration differs from what the log's own attitude supports by " +
                fmt3(sys) + " (what the method does not model: the magnetometer-to-IMU rotation, the soft iron, a trusted "
                "heading or inclination): --method refined models them";
    } else if (r.method == Method::Kf12 && own.rms_deg[1] > sys.rms_deg[1]) {
      v.limited_by = "trusted guess";
      v.cause = "kf12 is as good as the heading0 and inclination it trusts (their σ enter: --heading0-sigma, "
                "--inclination-sigma); the default method estimates them";
    }
  }
  if (cur.available) {
    std::snprintf(note, sizeof note,
                  "the battery current varies (σ %.1f A) and %s does not model its field (%.3g, %.3g, %.3g per A from the "
                  "residual): %s of heading at tilt 0/30/60° between 0 A and the log's currents",
                  c.amps_sigma, to_string(r.method), c.current_per_ampere->x(), c.current_per_ampere->y(),
                  c.current_per_ampere->z(), fmt3(cur).c_str());
    r.notes.push_back(note);
    if (refined || (cur.rms_deg[1] > sys.rms_deg[1] && cur.rms_deg[1] > own.rms_deg[1])) {
      v.limited_by = "current";
      v.cause = "the battery current's field is not modelled (" + fmt3(cur) + "): " +
                (refined ? std::string("drop --no-current") : std::string("--method refined estimates it"));
    }
  }
  r.prediction = combine_rss({own, sys, ref, cur});
  return v;
}

}  // namespace ironcal::app::detail
