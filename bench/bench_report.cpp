// Cost per sample of what `report` and `compare` add to a calibration: the quality measures of
// the log alone (quality.cpp), screened against the straightforward scan that integrates every
// candidate window, and the report's display series (report_data.cpp), on the paper's procedure
// simulated at a given rate (the heading windows hold 2 s × rate IMU samples).
#include "bench_data.hpp"
#include "sim/quality.hpp"
#include "report/report_data.hpp"

#include <benchmark/benchmark.h>

#include <map>
#include <memory>

namespace ironcal::bench {
namespace {

struct RateLog {
  app::Log log;
  app::SimTruth truth;
};

// The default procedure (76 s) at `rate_hz`, made once per rate.
const RateLog& procedure_at(long rate_hz) {
  static std::map<long, std::unique_ptr<RateLog>> cache;
  auto& slot = cache[rate_hz];
  if (!slot) {
    slot = std::make_unique<RateLog>();
    app::SimConfig c;
    c.rate_hz = double(rate_hz);
    slot->log = app::simulate(c, &slot->truth);
  }
  return *slot;
}

void per_sample(benchmark::State& st, size_t n) {
  st.SetItemsProcessed(int64_t(st.iterations()) * int64_t(n));
  st.counters["samples"] = double(n);
  st.counters["time_per_M_samples"] =
      benchmark::Counter(double(st.iterations()) * double(n) / 1e6, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}

// evaluate_log_quality; range(0) the rate, range(1) 1: screened (the default), 0: every window.
void BM_log_quality(benchmark::State& st) {
  const RateLog& d = procedure_at(st.range(0));
  const app::WindowScan scan = st.range(1) ? app::WindowScan::Screened : app::WindowScan::EveryWindow;
  long windows = 0;
  for (auto _ : st) {
    const app::LogQuality q = app::evaluate_log_quality(d.truth.S, d.log, {}, scan);
    windows = q.heading_windows;
    benchmark::DoNotOptimize(q.heading_rms);
  }
  per_sample(st, d.log.mag.size());
  st.counters["windows"] = double(windows);
}
BENCHMARK(BM_log_quality)->Name("log_quality")->Args({1000, 1})->Args({15000, 1})->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_log_quality)->Name("log_quality_every_window_reference")->Args({1000, 0})->Unit(benchmark::kMillisecond)->Iterations(1);

// report_series of a calibration (the page's data: the gyro attitude, the decimated series, the
// coverage), the calibration made once outside the timing.
void BM_report_series(benchmark::State& st) {
  const RateLog& d = procedure_at(st.range(0));
  static std::map<long, app::CalibrationResult> results;
  if (!results.count(st.range(0))) results[st.range(0)] = app::calibrate(d.log, app::CalibrateOptions{});
  const app::CalibrationResult& r = results[st.range(0)];
  for (auto _ : st) {
    const nlohmann::json j = app::report_series(d.log, r, app::ReportOptions{});
    benchmark::DoNotOptimize(j.size());
  }
  per_sample(st, d.log.mag.size());
}
BENCHMARK(BM_report_series)->Name("report_series")->Args({1000})->Args({15000})->Unit(benchmark::kMillisecond)->Iterations(3);

}  // namespace
}  // namespace ironcal::bench
