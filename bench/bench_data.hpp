// Inputs shared by the benchmarks: the paper's procedure simulated once, turned into the
// attitude + raw-magnetometer stream the filters see, with the tuning calibrate() would derive.
// Everything is built lazily (function-local statics) so a filtered run builds only what it uses.
#pragma once

#include "io/log_csv.hpp"
#include "ironcal/ekf14.hpp"
#include "ironcal/kf12.hpp"
#include "ironcal/refine.hpp"
#include "pipeline/attitude.hpp"
#include "pipeline/calibrate_internal.hpp"
#include "sim/simulate.hpp"

#include <cmath>
#include <vector>

namespace ironcal::bench {

/// SimConfig of the paper's procedure with `samples` ≈ rate·(static + 2·turn + tilt + end):
/// 1 kHz, turns stretched to reach the count (100 000 → 42 s turns, 1 000 000 → 492 s turns).
inline app::SimConfig sim_config_for(long samples) {
  app::SimConfig c;
  c.rate_hz = 1000;
  c.turn_s = (double(samples - 1) / c.rate_hz - c.static_s - c.tilt_s - c.end_static_s) / 2;
  return c;
}

/// One filter's view of the stream, in Scalar.
template <typename Scalar> struct FilterStream {
  std::vector<Quat<Scalar>> q;     ///< strapdown attitude at each magnetometer sample
  std::vector<Vec3<Scalar>> m;     ///< raw magnetometer sample
  Ekf14Params<Scalar> ekf;
  Kf12Params<Scalar> kf;
  Vec3<Scalar> field_sd;           ///< kf12_field_in_strapdown_frame(kf), computed once as run_kf12 does
  Mat34<Scalar> S0;                ///< closed-form start of the EKF (as run_refined uses it)
  Scalar heading0 = 0, inclination = 0;
};

/// The double-precision pipeline data: the simulated log of the default SimConfig (100 Hz, 7 601
/// samples, the paper's procedure) and its observations.
struct PipelineData {
  app::Log log;
  app::Alignment al;
  std::vector<app::Observation> obs;
  GlobalInitResult<double> gi;
  app::detail::FilterSetup setup{};
};

inline const PipelineData& pipeline_data() {
  static const PipelineData d = [] {
    PipelineData p;
    p.log = app::simulate(app::SimConfig{}, nullptr);
    const app::AttitudeOptions ao;
    p.al = app::align_on_static_start(p.log, ao);
    p.obs = app::integrate_observations(p.log, p.al, p.al.gyro_bias, ao).obs;
    GlobalInitAccumulator<double> acc;
    for (const auto& o : p.obs) acc.add(o.q_b2t.toRotationMatrix(), o.m_raw);
    p.gi = solve_global_init(acc, 1.0);
    p.setup = app::detail::filter_setup(p.obs, app::CalibrateOptions{}, p.gi);
    return p;
  }();
  return d;
}

/// Refinement parameters at the closed-form start (as run_refined begins).
inline RefineVector<double> refine_start(const PipelineData& d) {
  RefineVector<double> p = RefineVector<double>::Zero();
  p.head<12>() = s_to_state<double>(d.setup.m0 * d.gi.S);
  p(kRefHeading0) = d.gi.heading0;
  p(kRefTanIncl) = d.gi.tan_incl;
  return p;
}

template <typename Scalar> FilterStream<Scalar> make_stream() {
  const PipelineData& d = pipeline_data();
  const auto& f = d.setup;
  FilterStream<Scalar> s;
  for (const auto& o : d.obs) {
    s.q.push_back(o.q_b2t.cast<Scalar>());
    s.m.push_back(o.m_raw.cast<Scalar>());
  }
  // The tuning of calibrate()'s filter passes (calibrate.cpp: run_kf12, run_ekf14_pass).
  s.ekf.horizontal_field = Scalar(f.m0);
  s.ekf.measurement_sigma = Scalar(f.sigma);
  s.ekf.prior_sigma_offset = Scalar(f.field_norm);
  s.kf.horizontal_field = Scalar(f.m0);
  s.kf.inclination = Scalar(f.inclination);
  s.kf.heading0 = Scalar(f.heading0);
  s.kf.measurement_sigma = Scalar(f.sigma);
  s.kf.prior_sigma_offset = Scalar(f.field_norm);
  s.field_sd = kf12_field_in_strapdown_frame(s.kf);
  s.S0 = (f.m0 * d.gi.S).cast<Scalar>();
  s.heading0 = Scalar(d.gi.heading0);
  s.inclination = Scalar(std::atan(d.gi.tan_incl));
  return s;
}

template <typename Scalar> const FilterStream<Scalar>& filter_stream() {
  static const FilterStream<Scalar> s = make_stream<Scalar>();
  return s;
}

/// Command-line modes of the bench executable (outside Google Benchmark).
int count_updates_main(int argc, char** argv);  ///< --count-updates NAME N (for callgrind)
int verify_dense_main();                        ///< --verify: dense reference == core
int verify_prototypes();                       ///< --verify: prototypes == core
template <typename Scalar> double run_pad16_updates(long count);  ///< ekf14 padded to 16 states

}  // namespace ironcal::bench
