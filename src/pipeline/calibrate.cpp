#include "pipeline/calibrate.hpp"

#include "ironcal/ekf14.hpp"
#include "ironcal/kf12.hpp"
#include "ironcal/refine.hpp"
#include "io/text.hpp"
#include "pipeline/attitude_choice.hpp"
#include "pipeline/calibrate_internal.hpp"
#include "pipeline/calibration_prior.hpp"
#include "pipeline/chains.hpp"
#include "pipeline/current_comp.hpp"
#include "pipeline/gyro_gravity.hpp"
#include "pipeline/heading_prediction.hpp"
#include "pipeline/motion.hpp"
#include "util/errors.hpp"
#include "util/parallel.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <exception>
#include <optional>
#include <utility>

namespace ironcal::app {

namespace detail {

void keep_time_window(std::vector<Observation>& obs, const TimeWindow& w) {
  obs.erase(std::remove_if(obs.begin(), obs.end(), [&](const Observation& o) { return !w.contains(o.t); }), obs.end());
}

double mean_field_norm(const std::vector<Observation>& obs) {
  double sum = 0;
  for (const Observation& o : obs) sum += o.m_raw.norm();
  return obs.empty() ? 1.0 : sum / static_cast<double>(obs.size());
}

void fill_soft_hard(CalibrationResult& r) {
  bool ok = false;
  r.k = soft_iron_of<double>(r.S, &ok);
  if (!ok) throw DegenerateData(r.log_path + ": the estimated calibration is singular: the motion does not "
                                "determine all axes (turn one full turn level, tilt about 30°, turn again)");
  r.b = hard_iron_of<double>(r.S);
}

FilterSetup filter_setup(const std::vector<Observation>& obs, const CalibrateOptions& opt,
                         const GlobalInitResult<double>& gi) {
  FilterSetup f;
  f.field_norm = mean_field_norm(obs);
  f.heading0 = opt.heading0 ? *opt.heading0 : gi.heading0;
  f.inclination = opt.inclination ? *opt.inclination : std::atan(gi.tan_incl);
  f.m0 = opt.horizontal_field ? *opt.horizontal_field : f.field_norm * std::cos(f.inclination);
  // 0.2 % of the field: the paper's 1 mGauss on a 0.5 G field.
  f.sigma = std::isnan(opt.filter.measurement_sigma) ? 0.002 * f.field_norm : opt.filter.measurement_sigma;
  return f;
}

namespace {

Kf12State<double> run_kf12_pass(const std::vector<Observation>& obs, const FilterSetup& f, double heading0, double inclination) {
  Kf12Params<double> p;
  p.horizontal_field = f.m0;
  p.inclination = inclination;
  p.heading0 = heading0;
  p.measurement_sigma = f.sigma;
  p.prior_sigma_offset = f.field_norm;
  Kf12State<double> s = kf12_init(p);
  const Eigen::Vector3d field_sd = kf12_field_in_strapdown_frame(p);
  for (const Observation& o : obs) kf12_step<double>(s, p, field_sd, o.q_b2t, o.m_raw);
  return s;
}

}  // namespace

CalibrationResult run_kf12(const std::vector<Observation>& obs, const FilterSetup& f, const CalibrateOptions& opt) {
  const Kf12State<double> s = run_kf12_pass(obs, f, f.heading0, f.inclination);
  CalibrationResult r;
  r.S = kf12_calibration(s);
  r.has_field = true;
  r.heading0 = f.heading0;
  r.inclination = f.inclination;
  r.horizontal_field = f.m0;
  r.samples_used = s.counters.updated;
  r.samples_rejected = s.counters.refused;
  const Eigen::Matrix<double, 12, 12> P = covariance_of(kf12_sqrt_covariance(s));
  Eigen::Matrix<double, 3, 4> sig;
  for (int i = 0; i < 12; ++i) sig(i / 4, i % 4) = std::sqrt(P(i, i));
  r.S_sigma = sig;
  // kf12 trusts ψ0 and θ: their errors move S by dS/dψ0·δψ0 + dS/dθ·δθ (central differences of
  // the filter run again), added to its covariance (docs/derivation.md, "The honest prediction").
  const double h = 1e-3;
  const Eigen::Matrix<double, 12, 1> dpsi =
      (run_kf12_pass(obs, f, f.heading0 + h, f.inclination).x -
       run_kf12_pass(obs, f, f.heading0 - h, f.inclination).x) / (2 * h);
  const Eigen::Matrix<double, 12, 1> dtheta =
      (run_kf12_pass(obs, f, f.heading0, f.inclination + h).x -
       run_kf12_pass(obs, f, f.heading0, f.inclination - h).x) / (2 * h);
  r.S_covariance = P + dpsi * dpsi.transpose() * (opt.heading0_sigma * opt.heading0_sigma) +
                   dtheta * dtheta.transpose() * (opt.inclination_sigma * opt.inclination_sigma);
  return r;
}

Ekf14State<double> run_ekf14_pass(const std::vector<Observation>& obs, const FilterSetup& f,
                                  const Eigen::Matrix<double, 3, 4>& S0, double heading0, double inclination) {
  Ekf14Params<double> p;
  p.horizontal_field = f.m0;
  p.measurement_sigma = f.sigma;
  p.prior_sigma_offset = f.field_norm;
  Ekf14State<double> s = ekf14_init<double>(p, heading0, inclination, S0);
  for (const Observation& o : obs) ekf14_step<double>(s, p, o.q_b2t, o.m_raw);
  return s;
}

CalibrationResult ekf14_result(const Ekf14State<double>& s, const FilterSetup& f) {
  CalibrationResult r;
  r.S = ekf14_calibration(s);
  r.has_field = true;
  r.heading0 = wrap_pi(s.x(kHeading0));
  r.inclination = ekf14_inclination(s);
  r.horizontal_field = f.m0;
  const Ekf14Matrix<double> P = ekf14_covariance(s);
  r.heading0_sigma = std::sqrt(P(kHeading0, kHeading0));
  r.inclination_sigma = std::sqrt(P(kTanIncl, kTanIncl)) / (1 + s.x(kTanIncl) * s.x(kTanIncl));
  r.S_covariance = P.topLeftCorner<12, 12>();
  r.samples_used = s.counters.updated;
  r.samples_rejected = s.counters.refused + s.counters.gated;
  Eigen::Matrix<double, 3, 4> sig;
  for (int i = 0; i < 12; ++i) sig(i / 4, i % 4) = std::sqrt(P(i, i));
  r.S_sigma = sig;
  return r;
}

}  // namespace detail

using namespace detail;

namespace {

void append(std::vector<std::string>& to, const std::vector<std::string>& from) {
  to.insert(to.end(), from.begin(), from.end());
}

/// The log's calibration, where the refinement takes it as a prior (RefinedOptions::log_prior).
std::optional<CalibrationPrior> used_prior(const Log& log, const CalibrateOptions& opt) {
  return opt.method == Method::Refined && opt.refined.log_prior ? calibration_prior(log) : std::nullopt;
}

GlobalInitResult<double> global_init(const std::string& path, const std::vector<Observation>& obs,
                                     const CalibrateOptions& opt, const std::optional<CalibrationPrior>& prior = std::nullopt) {
  GlobalInitAccumulator<double> acc;
  for (const Observation& o : obs) acc.add(o.q_b2t.toRotationMatrix(), o.m_raw);
  GlobalInitResult<double> gi = solve_global_init(acc, 1.0);
  // ±S fit equally; the closed form keeps the axes' handedness. A mirrored magnetometer map
  // breaks that rule, and the sign of an inclination guess decides instead (docs/logs.md).
  if (gi.ok && opt.inclination && std::abs(*opt.inclination) > deg2rad(5.0) && gi.tan_incl * *opt.inclination < 0) {
    gi.S = -gi.S;
    gi.tan_incl = -gi.tan_incl;
    gi.heading0 = wrap_pi(gi.heading0 + M_PI);
  }
  if (!gi.ok && prior) return prior_start(obs, prior->S);  // the motion leaves the closed form open
  if (!gi.ok) {
    const std::string missing = describe_missing_motion(obs);
    throw DegenerateData(path + ": " + (missing.empty() ? "the magnetometer readings do not follow the rotation the gyros "
                                                          "measured (the closed-form fit is singular): check the magnetometer "
                                                          "columns, their axis map and units (or, near a magnetic pole, there is no "
                                                          "horizontal field to give a heading)"
                                                        : missing));
  }
  return gi;
}

std::string times_of(const std::vector<double>& ts) {
  std::string out;
  char b[32];
  for (size_t i = 0; i < ts.size(); ++i) {
    std::snprintf(b, sizeof b, "%.1f s", ts[i]);
    out += (i == 0 ? "" : i + 1 == ts.size() ? " and " : ", ") + std::string(b);
  }
  return out;
}

/// What split_on_change found and chose: the detection, and when it narrowed the log to one
/// segment, that segment with its observations and closed-form start; the whole-log refined
/// calibration when the confirmation computed one and no change survived (the answer then).
struct SegmentChoice {
  SegmentDetection distortion;
  std::optional<TimeRange> segment_used;
  std::vector<Observation> obs;
  GlobalInitResult<double> gi;
  std::optional<CalibrationResult> whole;
  std::vector<std::string> warnings;
};

/// The detection and, when it had to calibrate the whole log to confirm it, that calibration.
struct ConfirmedChanges {
  SegmentDetection detection;
  std::optional<CalibrationResult> whole;
};

/// The detection, confirmed against a drifting strapdown: a wrong gyro bias also looks like a
/// change, so keep only what survives the attitude re-expressed at the bias the refinement
/// estimates on the whole log.
ConfirmedChanges confirmed_changes(const Log& log, const Alignment& al, const std::vector<Observation>& obs,
                                   const CalibrateOptions& opt, const GlobalInitResult<double>& gi) {
  ConfirmedChanges out;
  SegmentDetection found = detect_distortion_changes(obs);
  out.detection = found;
  if (!found.found() || opt.attitude_source != AttitudeSource::Strapdown) return out;
  const CalibrationResult& w = out.whole.emplace(run_refined(log, al, obs, opt, gi));
  if (!w.gyro_bias) return out;
  // The attitude at the refined bias, re-expressed without re-integrating (strapdown.hpp).
  const std::vector<Eigen::Quaterniond> again = attitude_at_bias(obs, *w.gyro_bias - al.gyro_bias,
                                                                    w.gyro_correction.value_or(GyroCorrection<double>::Zero()));
  SegmentDetection confirmed = detect_distortion_changes(obs, SegmentOptions{}, &again);
  // The first pass's attitude is the better one near the static start, and the refined bias of a
  // blended log is itself biased: keep the first pass when the second finds all its changes;
  // take the second when it only drops some (drift).
  auto covers = [](const SegmentDetection& a, const SegmentDetection& b) {  // every change of b in a
    for (double t : b.changes) {
      bool hit = false;
      for (double u : a.changes) hit |= std::abs(t - u) <= SegmentOptions{}.margin_s;
      if (!hit) return false;
    }
    return true;
  };
  if (!covers(confirmed, found) && covers(found, confirmed)) out.detection = std::move(confirmed);
  return out;
}

/// A distortion that changes mid-log: blending two hard irons ruins the calibration, so without
/// a window chosen by the user, calibrate on the segment with the most rotation and say so.
SegmentChoice split_on_change(const Log& log, const Alignment& al, std::vector<Observation> obs, const CalibrateOptions& opt,
                              GlobalInitResult<double> gi) {
  SegmentChoice c;
  ConfirmedChanges confirmed = confirmed_changes(log, al, obs, opt, gi);
  c.distortion = std::move(confirmed.detection);
  c.whole = std::move(confirmed.whole);
  const SegmentDetection& d = c.distortion;
  c.obs = std::move(obs);
  c.gi = gi;
  if (!d.found()) return c;
  c.whole.reset();
  const bool user_window = opt.window.has_value();
  const std::string cause = log.current.empty() || opt.refined.current_compensation
                                ? " (a magnet attached or removed?)"
                                : " (a magnet attached or removed, or the battery current's field: try --current)";
  const std::string what = "the distortion changes at " + times_of(d.changes) + cause + ": segments " + describe_segments(d);
  if (user_window) {
    c.warnings.push_back(what + "; calibrated on the whole --from/--to window as asked, blending them: narrow it, e.g. " +
                         window_flags(d, d.chosen));
    return c;
  }
  std::string others;  // only segments with the turn and the tilt a calibration needs
  for (int i = 0; i < static_cast<int>(d.segments.size()); ++i)
    if (i != d.chosen && d.segments[i].calibratable) others += (others.empty() ? "" : " or ") + window_flags(d, i);
  char used[96];
  std::snprintf(used, sizeof used, "%.1f–%.1f s", d.use_from, d.use_to);
  c.warnings.push_back(what + "; calibrated on " + used + " only (the segment with the most rotation); " +
                       (others.empty() ? std::string("no other segment has the motion to calibrate") : "to calibrate another, pass " + others) +
                       "; --no-split blends them");
  keep_time_window(c.obs, TimeWindow{d.use_from, d.use_to});
  c.segment_used = TimeRange{d.use_from, d.use_to, static_cast<int>(c.obs.size())};
  try {
    const std::optional<CalibrationPrior> prior = used_prior(log, opt);
    require_calibration_motion(log.path, c.obs, prior.has_value(), opt.inclination.has_value());
    c.gi = global_init(log.path, c.obs, opt, prior);
  } catch (const DegenerateData& e) {
    throw DegenerateData(std::string(e.what()) + " (in " + used + ", the segment with the most rotation between changes of the distortion at " +
                         times_of(d.changes) + "; --no-split uses the whole log)");
  }
  return c;
}

/// Judges the calibration by the heading error (1σ) its covariance predicts at tilts 0/30/60°,
/// and names what limits it: the motion (what the information matrix leaves undetermined) or the
/// fit (residuals above the magnetometer's noise at rest: the field, a magnet, an axis map). Beyond
/// kMarginalDeg a warning; beyond opt.max_predicted_error at 30° a refusal (exit 3) unless
/// opt.accept_poor.
constexpr double kMarginalDeg = 2;
/// Residuals up to this many times the noise at rest count as fitting (real sensors: 1–3×).
constexpr double kFitsNoiseRatio = 3;

struct PrecisionVerdict {
  std::string limited_by;  ///< CalibrationResult::limited_by
  bool poor = false;       ///< CalibrationResult::poor
  bool marginal = false;   ///< CalibrationResult::marginal
  std::optional<std::string> warning;
};

PrecisionVerdict judge_precision(const CalibrationResult& r, const CalibrateOptions& opt, const HonestVerdict& honest) {
  PrecisionVerdict v;
  const HeadingPrediction& p = r.prediction;
  if (!p.available) return v;
  int t = 0;
  for (int i = 1; i < 3; ++i) t = p.rms_deg[i] > p.rms_deg[t] ? i : t;
  if (!(p.rms_deg[t] > kMarginalDeg)) return v;  // NaN counts as beyond
  const double ratio = r.residual_rms / r.noise_at_rest;  // NaN without a rest
  // The prediction scales with the residual: with residuals at the noise it would be this.
  const double if_fitting = std::isfinite(ratio) && ratio > 1 ? p.rms_deg[t] / ratio : p.rms_deg[t];
  const bool fit_limits = std::isfinite(ratio) && ratio > kFitsNoiseRatio && !(if_fitting > kMarginalDeg);
  v.limited_by = honest.cause ? honest.limited_by : fit_limits ? "fit" : "motion";
  const bool tilt_matters = p.rms_deg[2] > 1.5 * p.rms_deg[0];
  char cause[480];
  if (honest.cause)
    std::snprintf(cause, sizeof cause, "%s", honest.cause->c_str());
  else if (fit_limits)
    std::snprintf(cause, sizeof cause,
                  "the data do not fit the model: the residual %.3g is %.1f× the magnetometer's noise at rest (%.3g), and "
                  "with residuals at the noise the motion would give %.2f°: the field is not the same everywhere the device "
                  "went (iron nearby; calibrate away from it, turning in place), or a magnet or battery moved, or the "
                  "magnetometer is not read at the gyro's times",
                  r.residual_rms, ratio, r.noise_at_rest, if_fitting);
  else
    std::snprintf(cause, sizeof cause, "the motion leaves %s undetermined (information condition %.1e): %s%s",
                  r.weakest_parameters.empty() ? "part of the calibration" : r.weakest_parameters.c_str(),
                  r.information_condition,
                  tilt_matters ? "tilt about 30° and turn one more full turn" : "turn one full turn level, then tilt about 30° and turn again",
                  std::isfinite(ratio) ? "" : " (no rest in the log to tell the sensor's noise from a misfit)");
  char msg[640];
  std::snprintf(msg, sizeof msg, "predicted heading error (1σ) %.2f / %.2f / %.2f° at tilt 0/30/60°: %s",
                p.rms_deg[0], p.rms_deg[1], p.rms_deg[2], cause);
  if (p.rms_deg[1] <= rad2deg(opt.max_predicted_error)) {
    v.warning = std::string("marginal: ") + msg;
    return v;
  }
  char limit[160];
  std::snprintf(limit, sizeof limit, "beyond the %.1f° limit at 30° tilt (--max-predicted-error)", rad2deg(opt.max_predicted_error));
  // The vehicle flies with the log's calibration: the answer keeps it where the flight is silent
  // and moves it where the flight determines it, with the prior's σ counted (widened where the
  // flight contradicts it, refined.cpp), so it is the user's best and never worse than the prior:
  // delivered (exit 0), marked marginal, naming what the flight changed and what would determine
  // the rest.
  if (r.prior) {
    std::string moved;
    for (const std::string& c : r.prior->contradicted) moved += (moved.empty() ? "" : ", ") + c;
    char what[300];
    std::snprintf(what, sizeof what, "%s%.120s", moved.empty() ? "the flight agrees with it" : "the flight contradicts it in ",
                  moved.c_str());
    v.marginal = true;
    v.warning = std::string("quality marginal: ") + msg + "; " + limit + "; the log's calibration as the prior (" + what +
                ") is kept where the flight does not determine it, so the answer is never worse than it: check the heading "
                "at the tilts you fly before trusting it there";
    return v;
  }
  if (!opt.accept_poor) throw DegenerateData(r.log_path + ": no trustworthy calibration: " + msg + "; " + limit + "; --accept-poor writes it anyway");
  v.poor = true;
  v.warning = std::string("poor (written because of --accept-poor): ") + msg + "; " + limit;
  return v;
}

/// A prior stands in for motion the log lacks only where something independent of the log's own
/// field checks the answer: the inclination (GNSS or --location through the WMM, or
/// --inclination). Without it the field the fit follows may change along the path (BROAD's
/// translation trials: 17–61° off at 30–60° tilt with the data counted as usual), which
/// neither the prior nor the covariance sees. So the data must hold alone, judged as any log
/// without a prior; where they do not, why (the refusal's reason), and the answer then weighs
/// them by their misfit (RefinedOptions::weigh_by_misfit).
std::optional<std::string> data_alone_refused(const Log& log, const Alignment& al, const std::vector<Observation>& obs,
                                              const CalibrateOptions& opt, const GlobalInitResult<double>& gi,
                                              double noise_at_rest) {
  CalibrateOptions alone = opt;
  alone.refined.log_prior = false;
  alone.accept_poor = false;
  try {
    CalibrationResult data = run_refined(log, al, obs, alone, gi);
    data.log_path = log.path;
    data.noise_at_rest = noise_at_rest;
    data.prediction = predict_heading_error(data);
    judge_precision(data, alone, HonestVerdict{});
    return std::nullopt;
  } catch (const DegenerateData& e) {
    const std::string what = e.what();
    const std::string why = what.rfind(log.path + ": ", 0) == 0 ? what.substr(log.path.size() + 2) : what;
    return why.substr(0, why.find("; --accept-poor"));
  }
}

}  // namespace

namespace {
CalibrationResult calibrate_attitude_based(const Log& log, const CalibrateOptions& opt_in);

bool is_fit(Method m) { return m == Method::Sphere || m == Method::Ellipsoid; }

/// A fit on a log without gyros cannot be checked against an attitude, and its own information
/// cannot see the magnetometer-to-IMU rotation: refused, or with accept_poor delivered poor.
void refuse_unchecked_fit(CalibrationResult& r, const CalibrateOptions& opt, const std::string& why) {
  const std::string msg = std::string(to_string(r.method)) + ": " + why +
                          ", so nothing checks the fit, whose own residual cannot see the magnetometer-to-IMU rotation "
                          "nor its heading error";
  if (!opt.accept_poor) throw DegenerateData(r.log_path + ": no trustworthy calibration: " + msg + "; log the IMU with the magnetometer, or --accept-poor writes it anyway");
  r.poor = true;
  r.warnings.push_back("poor (written because of --accept-poor): " + msg);
}

/// Sets opt.attitude_source to the source used (Auto: choose_attitude's) and says which, and why.
AttitudeChoice resolve_attitude_source(const Log& log, CalibrateOptions& opt) {
  if (opt.attitude_source == AttitudeSource::Auto) {
    AttitudeChoice c = choose_attitude(log);
    opt.attitude_source = c.use_log ? AttitudeSource::FlightController : AttitudeSource::Strapdown;
    return c;
  }
  AttitudeChoice c;
  c.use_log = opt.attitude_source == AttitudeSource::FlightController;
  c.record.chosen = c.use_log ? "log" : opt.attitude_source == AttitudeSource::GroundTruth ? "ground-truth" : "gyro";
  c.record.reason = "--attitude " + c.record.chosen;
  if (c.use_log) c.warnings.push_back("--attitude log: the flight controller's attitude; " + fc_attitude_heading_caveat());
  return c;
}
/// calibrate() without the rate's advice on a refusal.
CalibrationResult calibrate_as_read(const Log& log, const CalibrateOptions& opt_in) {
  check_time_window(opt_in.window);
  CalibrateOptions opt = opt_in;
  if (opt.forward_from_log) opt.attitude.forward_body = parse_forward(log.reading.forward);
  const std::optional<FieldPrior> prior = field_prior(log, opt.field_model);
  std::vector<std::string> model_warnings = prior ? prior->warnings : std::vector<std::string>(), model_notes;
  if (prior) {
    if (!opt.inclination) {
      opt.inclination = prior->field.inclination_rad;
      opt.inclination_sigma = opt.field_model.inclination_sigma_rad;
    }
    if (!opt.horizontal_field && prior->horizontal_in_log_units) opt.horizontal_field = prior->horizontal_in_log_units;
  }
  if (opt.refined.current_auto && !opt.refined.current_compensation && opt.method == Method::Refined && current_varies(log, 1.0)) {
    opt.refined.current_compensation = true;
    model_notes.push_back("the battery current varies in this log: its field is estimated with the calibration "
                          "(b + c·I; --no-current turns this off)");
  }
  const AttitudeChoice choice = resolve_attitude_source(log, opt);
  CalibrationResult r;
  const bool has_attitude = opt.attitude_source != AttitudeSource::Strapdown || log.imu.size() >= 2;
  if (is_fit(opt.method) && !has_attitude) {
    r = run_attitude_free_fit(opt.window ? with_magnetometer_in(log, *opt.window) : log, opt.method, opt);
    refuse_unchecked_fit(r, opt, "the log has no gyro");
  } else if (is_fit(opt.method)) {
    try {
      r = calibrate_attitude_based(log, opt);
    } catch (const DegenerateData& e) {  // the log's attitude cannot check the fit
      const std::string why = e.what();
      if (why.find("--accept-poor") != std::string::npos) throw;  // the check's own verdict
      if (!opt.accept_poor)
        throw DegenerateData(why + " (" + to_string(opt.method) + " needs no gyro itself, but nothing would check it: "
                             "--accept-poor writes it unchecked, marked poor)");
      r = run_attitude_free_fit(opt.window ? with_magnetometer_in(log, *opt.window) : log, opt.method, opt);
      refuse_unchecked_fit(r, opt, std::string("the log's attitude cannot check it (") + e.what() + ")");
    }
  } else if (opt.refined.current_compensation && opt.split_on_change) {
    // The current's field looks like changes of the distortion: find c on the whole log first,
    // then look for changes in the field without it.
    CalibrateOptions whole = opt;
    whole.split_on_change = false;
    const CurrentCoupling first = *calibrate_attitude_based(log, whole).current;
    r = calibrate_attitude_based(without_current_field(log, first.per_ampere), opt);
    r.current->per_ampere += first.per_ampere;
    r.current->iterations += first.iterations;
  } else {
    r = calibrate_attitude_based(log, opt);
  }
  r.warnings.insert(r.warnings.begin(), choice.warnings.begin(), choice.warnings.end());
  r.warnings.insert(r.warnings.end(), model_warnings.begin(), model_warnings.end());
  r.notes.insert(r.notes.end(), choice.notes.begin(), choice.notes.end());
  r.notes.insert(r.notes.end(), model_notes.begin(), model_notes.end());
  r.attitude_source = choice.record;
  if (prior) {
    char b[200];
    std::snprintf(b, sizeof b, "World Magnetic Model at %s (%.4f°, %.4f°, %.0f m, %.2f): inclination %.2f°, horizontal field %.3f µT",
                  prior->source.c_str(), rad2deg(prior->where.latitude_rad), rad2deg(prior->where.longitude_rad),
                  prior->where.height_m, prior->decimal_year, rad2deg(prior->field.inclination_rad),
                  prior->field.horizontal_tesla * 1e6);
    r.notes.push_back(b);
    const bool guess_given = opt_in.inclination.has_value();
    if (r.has_field && !guess_given && opt.method != Method::Kf12)
      if (auto w = inclination_disagreement(*prior, r.inclination, r.inclination_sigma.value_or(0))) r.warnings.push_back(*w);
  }
  r.field_units = log.field_units;
  r.source = log.source;
  r.instance = log.mag_instance;
  r.device_id = log.mag_device_id;
  r.reading = log.reading;
  r.reading.forward = forward_to_string(opt.attitude.forward_body);
  r.firmware = firmware_orientation(log);
  if (prior) r.model_total_field_tesla = prior->field.total_tesla;
  return r;
}
}  // namespace

// A slow magnetometer is not refused for its rate: what its samples determine is judged like any
// log's, and a refusal then says how to log it faster.
CalibrationResult calibrate(const Log& log, const CalibrateOptions& opt) {
  try {
    return calibrate_as_read(log, opt);
  } catch (const DegenerateData& e) {
    if (log.slow_magnetometer.empty()) throw;
    throw DegenerateData(std::string(e.what()) + "; " + log.slow_magnetometer);
  }
}

namespace {

/// The refinement with current compensation (current_comp.hpp): alternate the linear step for
/// c with the attitude held and the refinement on the field corrected by c. The warnings are the
/// last refinement's.
CalibrationResult refine_with_current(const Log& log, const Alignment& al, std::vector<Observation> obs,
                                      const CalibrateOptions& opt, const GlobalInitResult<double>& gi,
                                      CalibrationResult r) {
  constexpr int kMaxRefinements = 8;
  constexpr double kStepTolerance = 1e-3;  // of |c|: the field it leaves is far below the noise
  const std::vector<double> amps = current_at(log, obs);
  std::vector<Eigen::Vector3d> raw;
  raw.reserve(obs.size());
  for (const Observation& o : obs) raw.push_back(o.m_raw);
  CurrentCoupling cc;
  cc.amps_min = *std::min_element(amps.begin(), amps.end());
  cc.amps_max = *std::max_element(amps.begin(), amps.end());
  for (int it = 1; it <= kMaxRefinements; ++it) {
    const Eigen::Vector3d db = r.gyro_bias ? Eigen::Vector3d(*r.gyro_bias - al.gyro_bias) : Eigen::Vector3d::Zero();
    const std::vector<Eigen::Quaterniond> q = attitude_at_bias(obs, db, r.gyro_correction.value_or(GyroCorrection<double>::Zero()));
    const Eigen::Vector3d nav_field = heading_rotation(r.heading0).transpose() * earth_field(r.horizontal_field, r.inclination);
    std::vector<Eigen::Vector3d> target;
    target.reserve(obs.size());
    for (const Eigen::Quaterniond& qi : q) target.push_back(qi.conjugate() * nav_field);
    const CurrentStep step = fit_current_step(obs, amps, target, r.S, log.path);
    cc.per_ampere += step.c;
    cc.sigma = step.sigma;
    for (size_t i = 0; i < obs.size(); ++i) obs[i].m_raw = raw[i] - cc.per_ampere * amps[i];
    r = run_refined(log, al, obs, opt, gi);
    cc.iterations = it;
    if (step.c.norm() <= kStepTolerance * cc.per_ampere.norm()) break;
  }
  r.current = cc;
  return r;
}

/// The default method on a long log calibrates every k-th magnetometer sample (k = ⌈N / thin_above⌉):
/// neighbouring samples of a fast magnetometer share nearly one attitude and one spot of the
/// field, and each observation costs memory and time in every pass (docs/performance.md).
std::size_t observation_stride(const Log& log, const CalibrateOptions& opt) {
  const std::size_t n = log.mag.size(), most = std::max<std::size_t>(opt.refined.thin_above, 1);
  return opt.method == Method::Refined && n > most ? (n + most - 1) / most : 1;
}

CalibrationResult calibrate_attitude_based(const Log& log, const CalibrateOptions& opt) {
  std::vector<std::string> warnings = log.warnings;
  const bool use_truth = opt.attitude_source != AttitudeSource::Strapdown;  // an attitude given, no gyro in the loop
  const bool use_fc = opt.attitude_source == AttitudeSource::FlightController;
  if (opt.attitude_source == AttitudeSource::GroundTruth && log.truth.size() < 2)
    throw InputError(log.path + ": --attitude ground-truth needs the gt_qw, gt_qx, gt_qy, gt_qz columns");
  if (use_fc && log.fc_attitude.size() < 2)
    throw InputError(log.path + ": --attitude log: the log has no attitude estimate (ULog vehicle_attitude, DataFlash XKQ, NKQ or ATT)");
  Alignment al;
  std::vector<Observation> obs;
  AttitudeOptions integration = opt.attitude;
  if (use_fc) {
    obs = given_attitude_observations(log, log.fc_attitude, kFcAttitudeMaxGap);
  } else if (use_truth) {
    obs = ground_truth_observations(log);
  } else {
    integration.mag_stride = observation_stride(log, opt);
    IntegratedObservations integrated;
    // The gyro–gravity check and the integration read the log only: on a long log they run side
    // by side, and the check's verdict comes first as when they ran in turn.
    std::exception_ptr check_error, plan_error;
    const auto check = [&] {
      try {
        require_gyro_follows_gravity(log, opt.attitude);
      } catch (...) {
        check_error = std::current_exception();
      }
    };
    const auto plan_and_integrate = [&] {
      try {
        al = plan_attitude(log, opt.attitude);
        integrated = integrate_observations(log, al, al.gyro_bias, integration);
      } catch (...) {
        plan_error = std::current_exception();
      }
    };
    if (log.imu.size() >= kSideBySideSamples) {
      run_in_parallel(check, plan_and_integrate);
    } else {
      check();
      if (!check_error) plan_and_integrate();
    }
    if (check_error) std::rethrow_exception(check_error);
    if (plan_error) std::rethrow_exception(plan_error);
    append(warnings, al.warnings);
    obs = std::move(integrated.obs);
    append(warnings, integrated.warnings);
  }
  if (opt.window) keep_time_window(obs, *opt.window);
  const int main = main_chain(obs);
  const std::optional<CalibrationPrior> prior = used_prior(log, opt);
  // The main chain's samples; no copy of a log of one chain (a ?: of a copy and obs would copy obs).
  std::vector<Observation> main_only = chain_count(obs) > 1 ? chain_subset(obs, main) : std::vector<Observation>();
  const std::vector<Observation>& main_obs = main_only.empty() ? obs : main_only;
  require_calibration_motion(log.path, main_obs, prior.has_value(), opt.inclination.has_value());
  if (!use_truth) require_magnetometer_follows(log, al, obs);
  GlobalInitResult<double> gi = global_init(log.path, main_obs, opt, prior);
  std::vector<Observation>().swap(main_only);
  align_chain_headings(obs, gi, main);
  SegmentChoice seg;
  const bool split = opt.split_on_change && !is_fit(opt.method);  // the fits take every sample
  if (split) {
    seg = split_on_change(log, al, std::move(obs), opt, gi);
    obs = std::move(seg.obs);
    gi = seg.gi;
    append(warnings, seg.warnings);
  }
  std::optional<CalibrationResult>& whole = seg.whole;

  CalibrationResult r;
  if (opt.refined.current_compensation && opt.method != Method::Refined)
    throw InputError("--current: only the refined method estimates the current's field");
  if (whole && opt.method == Method::Refined) {  // the confirmation already calibrated the whole log
    r = std::move(*whole);
    append(warnings, std::exchange(r.warnings, {}));
    if (opt.refined.current_compensation) r = refine_with_current(log, al, obs, opt, gi, std::move(r));
    append(warnings, std::exchange(r.warnings, {}));
  } else if (opt.method == Method::Refined) {
    CalibrateOptions refined_opt = opt;
    if (use_truth) refined_opt.refined.estimate_gyro_bias = refined_opt.refined.estimate_gyro_scale =
                                     refined_opt.refined.estimate_gyro_shape = false;  // no gyro in the loop
    r = run_refined(log, al, obs, refined_opt, gi);
    if (opt.refined.current_compensation) r = refine_with_current(log, al, obs, refined_opt, gi, std::move(r));
    append(warnings, std::exchange(r.warnings, {}));
  } else if (is_fit(opt.method)) {
    r = run_attitude_free_fit(opt.window ? with_magnetometer_in(log, *opt.window) : log, opt.method, opt);
    r.warnings.clear();  // the log's, already in `warnings`
  } else {
    if (chain_count(obs) > 1) {  // the paper's filters follow one continuous attitude
      obs = chain_subset(obs, main);
      warnings.push_back(std::string(to_string(opt.method)) + ": uses the longest attitude piece only (" +
                         std::to_string(obs.size()) + " samples); the default method uses them all");
    }
    const FilterSetup f = filter_setup(obs, opt, gi);
    if (opt.method == Method::Kf12) {
      r = run_kf12(obs, f, opt);
    } else {
      r = ekf14_result(run_ekf14_pass(obs, f, identity_calibration<double>(), f.heading0, f.inclination), f);
    }
    if (!opt.heading0 || !opt.inclination)
      warnings.push_back(std::string(to_string(opt.method)) +
                         ": no --heading0/--inclination given: the closed-form estimate stands in for the guess");
    r.residual_rms = model_residual_rms(obs, r.S, r.heading0, r.inclination, r.horizontal_field);
  }
  if (opt.method == Method::Refined && !use_truth && r.prior && !opt.inclination)
    if (const std::optional<std::string> why = data_alone_refused(log, al, obs, opt, gi, magnetometer_noise_at_rest(log, al))) {
      CalibrateOptions by_misfit = opt;
      by_misfit.refined.weigh_by_misfit = true;
      r = run_refined(log, al, obs, by_misfit, gi);
      if (opt.refined.current_compensation) r = refine_with_current(log, al, obs, by_misfit, gi, std::move(r));
      append(warnings, std::exchange(r.warnings, {}));
      r.notes.push_back("the data alone give " + *why + ", and nothing independent of the log's field checks the prior (no GNSS, "
                        "--location or --inclination): the data are weighed by their misfit, so the answer stays at the "
                        "prior where the flight does not determine a coefficient against it, and the inclination and the "
                        "tilt behaviour rest on the prior; --location LAT,LON,HEIGHT (or --inclination) would check them");
    }
  r.method = opt.method;
  r.log_path = log.path;
  r.static_period_s = al.static_start ? al.t_static_end - al.t_start : 0.0;
  r.change_detection_ran = split;
  r.distortion = seg.distortion;
  r.segment_used = seg.segment_used;
  fill_soft_hard(r);
  if (!use_truth) r.noise_at_rest = magnetometer_noise_at_rest(log, al);
  r.prediction = predict_heading_error(r);
  const HonestVerdict honest = honest_prediction(log, al, obs, opt, r, warnings);
  PrecisionVerdict verdict = judge_precision(r, opt, honest);  // with a prior: never refused here
  r.limited_by = std::move(verdict.limited_by);
  r.poor = r.poor || verdict.poor;
  r.marginal = verdict.marginal && !r.poor;
  if (verdict.warning) warnings.push_back(std::move(*verdict.warning));
  append(warnings, r.warnings);
  r.warnings = std::move(warnings);
  r.notes.insert(r.notes.begin(), log.notes.begin(), log.notes.end());
  if (integration.mag_stride > 1)
    r.notes.push_back(std::to_string(log.mag.size()) + " magnetometer samples (more than " + std::to_string(opt.refined.thin_above) +
                      "): 1 in " + std::to_string(integration.mag_stride) +
                      " calibrated, the gyro integrated at every IMU sample");
  return r;
}

}  // namespace

}  // namespace ironcal::app
