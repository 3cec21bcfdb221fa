// Per-update cost of the paper's two filters (core, Potter square root) next to the dense
// textbook update, in double and float; plus the --count-updates and --verify modes.
#include "bench_data.hpp"
#include "dense_reference.hpp"

#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstdlib>
#include <string>

namespace ironcal::bench {
namespace {

// One adapter per filter: how calibrate() starts it and how one sample goes in.
template <typename S> struct Ekf14Core {
  using Scalar = S;
  static Ekf14State<S> init(const FilterStream<S>& d) { return ekf14_init<S>(d.ekf, d.heading0, d.inclination, d.S0); }
  static UpdateStatus step(Ekf14State<S>& s, const FilterStream<S>& d, size_t i) {
    return ekf14_step<S>(s, d.ekf, d.q[i], d.m[i]);
  }
};
template <typename S> struct Ekf14Dense {
  using Scalar = S;
  static DenseState<S, 14> init(const FilterStream<S>& d) { return dense_from<S, 14>(Ekf14Core<S>::init(d)); }
  static UpdateStatus step(DenseState<S, 14>& s, const FilterStream<S>& d, size_t i) {
    return dense_ekf14_step<S>(s, d.ekf, d.q[i], d.m[i]);
  }
};
template <typename S> struct Kf12Core {
  using Scalar = S;
  static Kf12State<S> init(const FilterStream<S>& d) { return kf12_init<S>(d.kf); }
  static UpdateStatus step(Kf12State<S>& s, const FilterStream<S>& d, size_t i) {
    return kf12_step<S>(s, d.kf, d.field_sd, d.q[i], d.m[i]);
  }
};
template <typename S> struct Kf12Dense {
  using Scalar = S;
  static DenseState<S, 12> init(const FilterStream<S>& d) { return dense_from<S, 12>(Kf12Core<S>::init(d)); }
  static UpdateStatus step(DenseState<S, 12>& s, const FilterStream<S>& d, size_t i) {
    return dense_kf12_step<S>(s, d.kf, d.field_sd, d.q[i], d.m[i]);
  }
};

void add_counters(UpdateCounters& total, const UpdateCounters& c) {
  total.updated += c.updated;
  total.gated += c.gated;
  total.refused += c.refused;
}

// One iteration = one update. The stream (7 601 samples) is replayed; at its end the filter is
// restarted untimed, as calibrate() runs one pass from the prior. Cost does not depend on the
// state, but a diverged filter would refuse samples cheaply: updated_pct proves it did not.
template <typename F> void BM_filter(benchmark::State& st) {
  const FilterStream<typename F::Scalar>& d = filter_stream<typename F::Scalar>();
  const size_t n = d.q.size();
  auto s = F::init(d);
  UpdateCounters total;
  size_t i = 0;
  for (auto _ : st) {
    F::step(s, d, i);
    if (++i == n) {
      st.PauseTiming();
      add_counters(total, s.counters);
      s = F::init(d);
      i = 0;
      st.ResumeTiming();
    }
  }
  benchmark::DoNotOptimize(s.x.data());
  add_counters(total, s.counters);
  st.SetItemsProcessed(st.iterations());
  st.counters["updated_pct"] = 100.0 * double(total.updated) / double(std::max<int64_t>(1, st.iterations()));
}

BENCHMARK_TEMPLATE(BM_filter, Kf12Core<double>)->Name("kf12_double");
BENCHMARK_TEMPLATE(BM_filter, Kf12Core<float>)->Name("kf12_float");
BENCHMARK_TEMPLATE(BM_filter, Kf12Dense<double>)->Name("kf12_dense_reference_double");
BENCHMARK_TEMPLATE(BM_filter, Kf12Dense<float>)->Name("kf12_dense_reference_float");
BENCHMARK_TEMPLATE(BM_filter, Ekf14Core<double>)->Name("ekf14_double");
BENCHMARK_TEMPLATE(BM_filter, Ekf14Core<float>)->Name("ekf14_float");
BENCHMARK_TEMPLATE(BM_filter, Ekf14Dense<double>)->Name("ekf14_dense_reference_double");
BENCHMARK_TEMPLATE(BM_filter, Ekf14Dense<float>)->Name("ekf14_dense_reference_float");

// N updates without Google Benchmark, so that callgrind's instruction count of a run with N
// minus one with N = 0 is exactly N updates (setup cancels). noinline keeps it one symbol.
template <typename F> __attribute__((noinline)) double run_updates(long count) {
  const FilterStream<typename F::Scalar>& d = filter_stream<typename F::Scalar>();
  const size_t n = d.q.size();
  auto s = F::init(d);
  double checksum = 0;
  size_t i = 0;
  for (long k = 0; k < count; ++k) {
    F::step(s, d, i);
    if (++i == n) {
      checksum += double(s.x.sum());
      s = F::init(d);
      i = 0;
    }
  }
  return checksum + double(s.x.sum());
}

template <typename S, int N, typename L> double max_abs_diff(const Eigen::Matrix<S, N, N>& P, const L& Lsqrt) {
  return (P.template cast<double>() - (Lsqrt * Lsqrt.transpose()).template cast<double>()).cwiseAbs().maxCoeff();
}

}  // namespace

int count_updates_main(int argc, char** argv) {
  const std::string name = argc > 2 ? argv[2] : "";
  const long n = argc > 3 ? std::atol(argv[3]) : 0;
  double (*run)(long) = nullptr;
  if (name == "kf12_double") run = run_updates<Kf12Core<double>>;
  if (name == "kf12_float") run = run_updates<Kf12Core<float>>;
  if (name == "kf12_dense_reference_double") run = run_updates<Kf12Dense<double>>;
  if (name == "kf12_dense_reference_float") run = run_updates<Kf12Dense<float>>;
  if (name == "ekf14_double") run = run_updates<Ekf14Core<double>>;
  if (name == "ekf14_float") run = run_updates<Ekf14Core<float>>;
  if (name == "ekf14_dense_reference_double") run = run_updates<Ekf14Dense<double>>;
  if (name == "ekf14_dense_reference_float") run = run_updates<Ekf14Dense<float>>;
  if (name == "prototype_ekf14_pad16_double") run = run_pad16_updates<double>;
  if (name == "prototype_ekf14_pad16_float") run = run_pad16_updates<float>;
  if (!run || n < 0) {
    std::fprintf(stderr,
                 "usage: ironcal-bench --count-updates NAME N   (NAME: kf12|ekf14 [_dense_reference] _double|_float)\n");
    return 2;
  }
  std::printf("%s: %ld updates, checksum %.17g\n", name.c_str(), n, run(n));
  return 0;
}

// The dense reference must be the same filter: after one pass over the stream its x and P
// agree with the core's (P = L·Lᵀ) to rounding. Also shows what float costs in accuracy.
int verify_dense_main() {
  const FilterStream<double>& d = filter_stream<double>();
  const FilterStream<float>& df = filter_stream<float>();
  auto ekf = Ekf14Core<double>::init(d);
  auto ekf_dense = Ekf14Dense<double>::init(d);
  auto ekf_f = Ekf14Core<float>::init(df);
  auto kf = Kf12Core<double>::init(d);
  auto kf_dense = Kf12Dense<double>::init(d);
  auto kf_f = Kf12Core<float>::init(df);
  for (size_t i = 0; i < d.q.size(); ++i) {
    Ekf14Core<double>::step(ekf, d, i);
    Ekf14Dense<double>::step(ekf_dense, d, i);
    Ekf14Core<float>::step(ekf_f, df, i);
    Kf12Core<double>::step(kf, d, i);
    Kf12Dense<double>::step(kf_dense, d, i);
    Kf12Core<float>::step(kf_f, df, i);
  }
  const double ekf_dx = (ekf.x - ekf_dense.x).cwiseAbs().maxCoeff();
  const double kf_dx = (kf.x - kf_dense.x).cwiseAbs().maxCoeff();
  const double ekf_dP = max_abs_diff(ekf_dense.P, ekf.L), kf_dP = max_abs_diff(kf_dense.P, kf12_sqrt_covariance(kf));
  const double ekf_Pmax = (ekf.L * ekf.L.transpose()).cwiseAbs().maxCoeff();
  const double kf_Pmax = covariance_of(kf12_sqrt_covariance(kf)).cwiseAbs().maxCoeff();
  std::printf("samples %zu\n", d.q.size());
  std::printf("ekf14: updated core %ld dense %ld float %ld; max|dx| %.3g; max|dP| %.3g (max|P| %.3g)\n",
              ekf.counters.updated, ekf_dense.counters.updated, ekf_f.counters.updated, ekf_dx, ekf_dP, ekf_Pmax);
  std::printf("kf12:  updated core %ld dense %ld float %ld; max|dx| %.3g; max|dP| %.3g (max|P| %.3g)\n",
              kf.counters.updated, kf_dense.counters.updated, kf_f.counters.updated, kf_dx, kf_dP, kf_Pmax);
  std::printf("float - double core state: ekf14 max|dx| %.3g, kf12 max|dx| %.3g\n",
              (ekf_f.x.cast<double>() - ekf.x).cwiseAbs().maxCoeff(), (kf_f.x.cast<double>() - kf.x).cwiseAbs().maxCoeff());
  const bool ok = ekf_dx < 1e-6 && kf_dx < 1e-6 && ekf_dP < 1e-6 * ekf_Pmax + 1e-12 && kf_dP < 1e-6 * kf_Pmax + 1e-12;
  std::printf("%s\n", ok ? "dense reference agrees with the core" : "MISMATCH between dense reference and core");
  const bool ok_prototypes = verify_prototypes() == 0;
  std::printf("%s\n", ok_prototypes ? "prototypes agree with the core" : "MISMATCH between prototypes and core");
  return ok && ok_prototypes ? 0 : 1;
}

}  // namespace ironcal::bench
