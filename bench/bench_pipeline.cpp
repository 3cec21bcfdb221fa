// Cost of the pipeline's stages per sample (strapdown, one refinement pass), of log parsing
// (MB/s) and of a whole calibrate() on 100 000 and 1 000 000 simulated samples.
#include "bench_data.hpp"
#include "pipeline/chains.hpp"
#include "io/dataflash.hpp"
#include "io/dataflash_write.hpp"
#include "io/ulog.hpp"
#include "io/ulog_write.hpp"

#include <benchmark/benchmark.h>

#include <charconv>
#include <map>
#include <memory>
#include <string>

namespace ironcal::bench {
namespace {

// strapdown_step on the simulated gyro stream, cycled; time keeps increasing so dt > 0 always.
void BM_strapdown_step_double(benchmark::State& st) {
  const app::Log& log = pipeline_data().log;
  const size_t n = log.imu.size();
  const double dt = log.imu[1].t - log.imu[0].t;
  StrapdownState<double> sd =
      strapdown_start<double>(0.0, pipeline_data().al.q0, pipeline_data().al.gyro_bias, log.imu[0].gyro);
  double t = 0;
  size_t i = 1;
  for (auto _ : st) {
    t += dt;
    strapdown_step<double>(sd, t, log.imu[i].gyro);
    if (++i == n) i = 0;
  }
  benchmark::DoNotOptimize(sd.q_b2t.coeffs().data());
  benchmark::DoNotOptimize(sd.bias_sensitivity.data());
  st.SetItemsProcessed(st.iterations());
}
BENCHMARK(BM_strapdown_step_double)->Name("strapdown_step_double");

/// Items and the time per sample of a benchmark that streams n samples per iteration.
void report_per_sample(benchmark::State& st, double n) {
  st.SetItemsProcessed(int64_t(double(st.iterations()) * n));
  st.counters["time_per_sample"] =
      benchmark::Counter(double(st.iterations()) * n, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}

// One Gauss–Newton pass as refined.cpp's accumulate() does it: rotation matrix, linearisation,
// RefineNormalEquations::add (the Kronecker structure). One iteration = the whole stream.
void BM_refine_pass(benchmark::State& st) {
  const PipelineData& d = pipeline_data();
  const RefineVector<double> p = refine_start(d);
  const double w = 1.0 / (d.setup.sigma * d.setup.sigma);
  const RefineModel<double> model(p, d.setup.m0);
  for (auto _ : st) {
    RefineNormalEquations<double> ne;
    for (const app::Observation& o : d.obs)
      ne.add(refine_linearize<double>(model, o.q_b2t.toRotationMatrix(), o.bias_sensitivity, o.m_raw), w);
    benchmark::DoNotOptimize(ne.C.data());
    benchmark::DoNotOptimize(ne.Jtr.data());
  }
  const double n = double(d.obs.size());
  report_per_sample(st, n);
}
BENCHMARK(BM_refine_pass)->Name("refine_pass_double")->Unit(benchmark::kMicrosecond);

// The same pass with the dense 3×18 Jacobian and an 18×18 rank-3 update (the reference).
void BM_refine_pass_dense(benchmark::State& st) {
  const PipelineData& d = pipeline_data();
  const RefineVector<double> p = refine_start(d);
  const double w = 1.0 / (d.setup.sigma * d.setup.sigma);
  RefineJacobian<double> J;
  for (auto _ : st) {
    NormalEquations<double, kRefSize> ne;
    for (const app::Observation& o : d.obs) {
      const Vec3<double> r =
          refine_residual<double>(p, d.setup.m0, o.q_b2t.toRotationMatrix(), o.bias_sensitivity, o.m_raw, &J);
      ne.add(J, r, w);
    }
    benchmark::DoNotOptimize(ne.JtJ.data());
    benchmark::DoNotOptimize(ne.Jtr.data());
  }
  const double n = double(d.obs.size());
  report_per_sample(st, n);
}
BENCHMARK(BM_refine_pass_dense)->Name("refine_pass_dense_reference_double")->Unit(benchmark::kMicrosecond);

// The bias chain of each pass (strapdown.hpp): the attitude re-expressed for a changed bias.
void BM_bias_chain(benchmark::State& st) {
  const PipelineData& d = pipeline_data();
  for (auto _ : st) {
    BiasCorrectionChain<double> chain(Vec3<double>(1e-3, -2e-3, 5e-4));
    for (const app::Observation& o : d.obs) chain.next(o.q_b2t, o.bias_sensitivity);
    benchmark::DoNotOptimize(chain.G.data());
  }
  const double n = double(d.obs.size());
  report_per_sample(st, n);
}
BENCHMARK(BM_bias_chain)->Name("bias_chain_double")->Unit(benchmark::kMicrosecond);

// refine_attitude_noise on one thread: Arg 0 the two passes (each chain's total, then B; logs
// below the thinning), Arg 1 the one pass of the thinned logs (each sample linearized once), its
// two parts run in turn.
void BM_attitude_noise(benchmark::State& st) {
  const PipelineData& d = pipeline_data();
  const size_t n = d.obs.size();
  std::vector<Vec3<double>> r(n);
  std::vector<double> r2(n), scratch(n);
  std::vector<char> rejected(n, 0);
  std::vector<float> weight(n, 1.0f);
  std::vector<RefineChain<double>> chains(size_t(app::chain_count(d.obs)));
  const RefineWorkspace<double> ws{{r.data(), n}, {r2.data(), n}, {scratch.data(), n}, {rejected.data(), n},
                                   {weight.data(), n}, {chains.data(), chains.size()}, 0};
  RefineEstimate<double> est;
  est.p = refine_start(d);
  RefineParams<double> par;
  if (st.range(0) == 1) par.attitude_noise_parallel_samples = 0;
  for (auto _ : st) {
    const RefineMatrix<double> B = refine_attitude_noise(ws, Span<const app::Observation>{d.obs.data(), n}, est, d.setup.m0,
                                                         d.setup.sigma * d.setup.sigma, par);
    benchmark::DoNotOptimize(B.data());
  }
  report_per_sample(st, double(n));
}
BENCHMARK(BM_attitude_noise)->Name("attitude_noise_double")->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

// The attitude stream of the pipeline: strapdown at every IMU sample, interpolation to each
// magnetometer sample, a fresh Observation vector (once per calibrate(); the bias chain replaces re-integration).
void BM_integrate_observations(benchmark::State& st) {
  const PipelineData& d = pipeline_data();
  const app::AttitudeOptions ao;
  for (auto _ : st) {
    std::vector<app::Observation> obs = app::integrate_observations(d.log, d.al, d.al.gyro_bias, ao).obs;
    benchmark::DoNotOptimize(obs.data());
  }
  const double n = double(d.log.mag.size());
  report_per_sample(st, n);
}
BENCHMARK(BM_integrate_observations)->Name("integrate_observations_double")->Unit(benchmark::kMicrosecond);

// Simulated logs and their CSV text, made once per size (they are large: keep them).
const app::Log& sim_log(long samples) {
  static std::map<long, std::unique_ptr<app::Log>> cache;
  auto& slot = cache[samples];
  if (!slot) slot = std::make_unique<app::Log>(app::simulate(sim_config_for(samples), nullptr));
  return *slot;
}
const std::string& sim_csv(long samples) {
  static std::map<long, std::unique_ptr<std::string>> cache;
  auto& slot = cache[samples];
  if (!slot) slot = std::make_unique<std::string>(app::format_log_csv(sim_log(samples)));
  return *slot;
}

// The same log as a flight controller writes it: float32 sensor values in their shortest form
// (≈ 9 digits, not a double's 17) and no ground-truth columns. Rows pair IMU and magnetometer
// samples of equal time, as the simulation makes them.
const std::string& sim_csv_float(long samples) {
  static std::map<long, std::unique_ptr<std::string>> cache;
  auto& slot = cache[samples];
  if (slot) return *slot;
  const app::Log& log = sim_log(samples);
  auto text = std::make_unique<std::string>("t,gx,gy,gz,ax,ay,az,mx,my,mz\n");
  text->reserve(log.imu.size() * 110);
  char b[32];
  for (size_t i = 0; i < log.imu.size() && i < log.mag.size() && log.imu[i].t == log.mag[i].t; ++i) {
    text->append(b, std::to_chars(b, b + sizeof b, log.imu[i].t).ptr);
    for (const Eigen::Vector3d* v : {&log.imu[i].gyro, &log.imu[i].accel, &log.mag[i].mag})
      for (int a = 0; a < 3; ++a) {
        *text += ',';
        text->append(b, std::to_chars(b, b + sizeof b, static_cast<float>((*v)[a])).ptr);
      }
    *text += '\n';
  }
  slot = std::move(text);
  return *slot;
}

// Log parsing in MB/s: the default (two parts on two threads above 8 MB) and one thread.
void BM_parse_log(benchmark::State& st) {
  const std::string& text = sim_csv(st.range(0));
  const size_t split_above = st.range(1) ? app::detail::kParseInPartsBytes : 0;
  for (auto _ : st) {
    app::Log log = app::detail::parse_log_in_parts(text, "bench.csv", app::LogOptions{}, split_above);
    benchmark::DoNotOptimize(log.mag.data());
  }
  st.SetBytesProcessed(int64_t(st.iterations()) * int64_t(text.size()));
  st.SetItemsProcessed(int64_t(st.iterations()) * st.range(0));
  st.counters["MB"] = double(text.size()) / 1e6;
}
BENCHMARK(BM_parse_log)->Name("parse_log")->UseRealTime()->Args({100000, 1})->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_parse_log)->Name("parse_log_one_thread")->UseRealTime()->Args({100000, 0})->Unit(benchmark::kMillisecond)->Iterations(3);

// The binary readers on the same simulated log (items = IMU samples): the ULog and DataFlash
// files `simulate --format ulg|bin` writes, parsed from memory as read_log parses a mapped file.
const std::string& sim_binary(long samples, bool ulog) {
  static std::map<std::pair<long, bool>, std::unique_ptr<std::string>> cache;
  auto& slot = cache[{samples, ulog}];
  if (!slot)
    slot = std::make_unique<std::string>(ulog ? app::format_ulog(sim_log(samples), app::UlogWriteOptions{})
                                              : app::format_dataflash(sim_log(samples), app::DataflashWriteOptions{}));
  return *slot;
}
void BM_parse_binary(benchmark::State& st) {
  const bool ulog = st.range(1) != 0;
  const std::string& bytes = sim_binary(st.range(0), ulog);
  for (auto _ : st) {
    app::Log log = ulog ? app::parse_ulog(bytes, "bench.ulg", app::LogOptions{})
                        : app::parse_dataflash(bytes, "bench.bin", app::LogOptions{});
    benchmark::DoNotOptimize(log.mag.data());
  }
  st.SetBytesProcessed(int64_t(st.iterations()) * int64_t(bytes.size()));
  st.SetItemsProcessed(int64_t(st.iterations()) * st.range(0));
  st.counters["MB"] = double(bytes.size()) / 1e6;
}
BENCHMARK(BM_parse_binary)->Name("parse_ulog")->UseRealTime()->Args({100000, 1})->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_parse_binary)->Name("parse_dataflash")->UseRealTime()->Args({100000, 0})->Unit(benchmark::kMillisecond)->Iterations(3);

// The default method (refined) end to end on an in-memory log; items = magnetometer samples.
// Wall time (UseRealTime): the passes and the parse run on two threads.
void BM_calibrate(benchmark::State& st) {
  const app::Log& log = sim_log(st.range(0));
  const app::CalibrateOptions opt;
  long used = 0;
  int iterations = 0;
  for (auto _ : st) {
    const app::CalibrationResult r = app::calibrate(log, opt);
    used = r.samples_used;
    iterations = r.iterations;
    benchmark::DoNotOptimize(r.S.data());
  }
  st.SetItemsProcessed(int64_t(st.iterations()) * int64_t(log.mag.size()));
  st.counters["gn_iterations"] = iterations;
  st.counters["samples_used"] = double(used);
}
BENCHMARK(BM_calibrate)->Name("calibrate_refined")->UseRealTime()->Arg(100000)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_calibrate)->Name("calibrate_refined")->UseRealTime()->Arg(1000000)->Unit(benchmark::kMillisecond)->Iterations(1);

// The same with parse_log of the CSV text in the timed region (what `ironcal calibrate` does
// after reading the file).
void BM_parse_and_calibrate(benchmark::State& st) {
  const std::string& text = sim_csv(st.range(0));
  const app::CalibrateOptions opt;
  app::LogOptions log_opt;
  log_opt.read_ground_truth = false;  // as `ironcal calibrate` reads it (the gt_q* cells are not used)
  for (auto _ : st) {
    const app::Log log = app::parse_log(text, "bench.csv", log_opt);
    const app::CalibrationResult r = app::calibrate(log, opt);
    benchmark::DoNotOptimize(r.S.data());
  }
  st.SetItemsProcessed(int64_t(st.iterations()) * st.range(0));
  st.SetBytesProcessed(int64_t(st.iterations()) * int64_t(text.size()));
}
BENCHMARK(BM_parse_and_calibrate)->Name("parse_and_calibrate_refined")->UseRealTime()->Arg(100000)->Unit(benchmark::kMillisecond)
    ->Iterations(3);
BENCHMARK(BM_parse_and_calibrate)->Name("parse_and_calibrate_refined")->UseRealTime()->Arg(1000000)->Unit(benchmark::kMillisecond)
    ->Iterations(1);

// The same on the float32 text of sim_csv_float.
void BM_parse_float_text_and_calibrate(benchmark::State& st) {
  const std::string& text = sim_csv_float(st.range(0));
  const app::CalibrateOptions opt;
  for (auto _ : st) {
    const app::Log log = app::parse_log(text, "bench.csv", app::LogOptions{});
    const app::CalibrationResult r = app::calibrate(log, opt);
    benchmark::DoNotOptimize(r.S.data());
    st.counters["samples"] = double(log.mag.size());
  }
  st.SetItemsProcessed(int64_t(st.iterations()) * st.range(0));
  st.SetBytesProcessed(int64_t(st.iterations()) * int64_t(text.size()));
}
BENCHMARK(BM_parse_float_text_and_calibrate)->Name("parse_float_text_and_calibrate_refined")->UseRealTime()->Arg(1000000)
    ->Unit(benchmark::kMillisecond)->Iterations(1);

}  // namespace
}  // namespace ironcal::bench
