// Per-update cost of the paper's two filters (core) next to two dense textbook updates (Joseph
// form and the symmetrised short form) and, for ekf14, the sequential Potter square-root update
// the core used before; double and float; plus the --count-updates and --verify modes.
#include "bench_data.hpp"
#include "dense_reference.hpp"

#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstdlib>
#include <string>
#include <utility>
#include <Eigen/Eigenvalues>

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
template <typename S, DenseForm Form> struct Ekf14Dense {
  using Scalar = S;
  static DenseState<S, 14> init(const FilterStream<S>& d) { return dense_from<S, 14>(Ekf14Core<S>::init(d)); }
  static UpdateStatus step(DenseState<S, 14>& s, const FilterStream<S>& d, size_t i) {
    return dense_ekf14_step<S, Form>(s, d.ekf, d.q[i], d.m[i]);
  }
};
template <typename S> using Ekf14Joseph = Ekf14Dense<S, DenseForm::Joseph>;
template <typename S> using Ekf14Symmetrised = Ekf14Dense<S, DenseForm::Symmetrised>;
// The core's ekf14 update until this change: three sequential scalar Potter steps on a full
// 14×14 square root, with the dense Jacobian.
template <typename S> struct Ekf14PotterState {
  Ekf14Vector<S> x;
  Ekf14Matrix<S> L;
  UpdateCounters counters;
};
template <typename S> struct Ekf14Potter {
  using Scalar = S;
  static Ekf14PotterState<S> init(const FilterStream<S>& d) {
    const Ekf14State<S> c = Ekf14Core<S>::init(d);
    Ekf14PotterState<S> s;
    s.x = c.x;
    s.L = ekf14_covariance(c).llt().matrixL();
    return s;
  }
  static UpdateStatus step(Ekf14PotterState<S>& s, const FilterStream<S>& d, size_t i) {
    Ekf14Jacobian<S> H;
    const Vec3<S> h = ekf14_measurement<S>(s.x, d.q[i].toRotationMatrix(), d.m[i], &H);
    const UpdateStatus st = kalman_update<S, 14>(s.x, s.L, H, ekf14_z(d.ekf) - h, d.ekf.measurement_sigma, S(0));
    s.counters.count(st);
    return st;
  }
};
template <typename S> struct Kf12Core {
  using Scalar = S;
  static Kf12State<S> init(const FilterStream<S>& d) { return kf12_init<S>(d.kf); }
  static UpdateStatus step(Kf12State<S>& s, const FilterStream<S>& d, size_t i) {
    return kf12_step<S>(s, d.kf, d.field_sd, d.q[i], d.m[i]);
  }
};
template <typename S, DenseForm Form> struct Kf12Dense {
  using Scalar = S;
  static DenseState<S, 12> init(const FilterStream<S>& d) { return dense_from<S, 12>(Kf12Core<S>::init(d)); }
  static UpdateStatus step(DenseState<S, 12>& s, const FilterStream<S>& d, size_t i) {
    return dense_kf12_step<S, Form>(s, d.kf, d.field_sd, d.q[i], d.m[i]);
  }
};
template <typename S> using Kf12Joseph = Kf12Dense<S, DenseForm::Joseph>;
template <typename S> using Kf12Symmetrised = Kf12Dense<S, DenseForm::Symmetrised>;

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
BENCHMARK_TEMPLATE(BM_filter, Kf12Joseph<double>)->Name("kf12_dense_joseph_double");
BENCHMARK_TEMPLATE(BM_filter, Kf12Joseph<float>)->Name("kf12_dense_joseph_float");
BENCHMARK_TEMPLATE(BM_filter, Kf12Symmetrised<double>)->Name("kf12_dense_symmetrised_double");
BENCHMARK_TEMPLATE(BM_filter, Kf12Symmetrised<float>)->Name("kf12_dense_symmetrised_float");
BENCHMARK_TEMPLATE(BM_filter, Ekf14Core<double>)->Name("ekf14_double");
BENCHMARK_TEMPLATE(BM_filter, Ekf14Core<float>)->Name("ekf14_float");
BENCHMARK_TEMPLATE(BM_filter, Ekf14Joseph<double>)->Name("ekf14_dense_joseph_double");
BENCHMARK_TEMPLATE(BM_filter, Ekf14Joseph<float>)->Name("ekf14_dense_joseph_float");
BENCHMARK_TEMPLATE(BM_filter, Ekf14Symmetrised<double>)->Name("ekf14_dense_symmetrised_double");
BENCHMARK_TEMPLATE(BM_filter, Ekf14Symmetrised<float>)->Name("ekf14_dense_symmetrised_float");
BENCHMARK_TEMPLATE(BM_filter, Ekf14Potter<double>)->Name("ekf14_potter_sequential_double");
BENCHMARK_TEMPLATE(BM_filter, Ekf14Potter<float>)->Name("ekf14_potter_sequential_float");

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

template <typename A, typename B> double max_abs_diff(const A& a, const B& b) {
  return (a.template cast<double>() - b.template cast<double>()).cwiseAbs().maxCoeff();
}

// The covariance each kind of filter state carries, evaluated in double (a float product of a
// square root would add its own rounding to the eigenvalues).
template <typename S> Ekf14Matrix<double> covariance(const Ekf14State<S>& s) {
  if constexpr (ekf14_covariance_form<S>()) return s.C.template cast<double>();
  else return s.C.template cast<double>().transpose() * s.C.template cast<double>();
}
template <typename S> Ekf14Matrix<double> covariance(const Ekf14PotterState<S>& s) {
  return s.L.template cast<double>() * s.L.template cast<double>().transpose();
}
template <typename S, int N> Eigen::Matrix<double, N, N> covariance(const DenseState<S, N>& s) {
  return s.P.template cast<double>();
}
template <typename S> Eigen::Matrix<double, 12, 12> covariance(const Kf12State<S>& s) {
  return covariance_of<double, 12>(kf12_sqrt_covariance(s).template cast<double>());
}

template <typename M> double min_eigenvalue(const M& P) {
  const Eigen::MatrixXd Pd = P.template cast<double>();
  return Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(0.5 * (Pd + Pd.transpose())).eigenvalues().minCoeff();
}

// One pass of filter F over the stream: the end state, and the smallest eigenvalue of P seen
// (every 50 samples).
template <typename F> struct Pass {
  decltype(F::init(std::declval<const FilterStream<typename F::Scalar>&>())) s;
  double min_eig = 1e300;
};
template <typename F> Pass<F> run_pass() {
  const FilterStream<typename F::Scalar>& d = filter_stream<typename F::Scalar>();
  Pass<F> r{F::init(d)};
  for (size_t i = 0; i < d.q.size(); ++i) {
    F::step(r.s, d, i);
    if (i % 50 == 0 || i + 1 == d.q.size()) r.min_eig = std::min(r.min_eig, min_eigenvalue(covariance(r.s)));
  }
  return r;
}

// Prints one filter against a reference pass; true when x and P agree to `tol` (relative to max|P|).
template <typename F, typename R> bool compare(const char* name, const Pass<F>& a, const Pass<R>& ref, double tol) {
  const auto Pa = covariance(a.s);
  const auto Pr = covariance(ref.s);
  const double dx = max_abs_diff(a.s.x, ref.s.x), dP = max_abs_diff(Pa, Pr);
  const double Pmax = Pr.template cast<double>().cwiseAbs().maxCoeff();
  const bool ok = a.s.counters.updated == ref.s.counters.updated && dx < tol && dP < tol * Pmax;
  std::printf("  %-32s updated %ld  max|dx| %.3g  max|dP| %.3g (max|P| %.3g)  min eig(P) over the pass %.3g  %s\n",
              name, a.s.counters.updated, dx, dP, Pmax, a.min_eig, ok ? "ok" : "DIFFERS");
  return ok;
}

}  // namespace

int count_updates_main(int argc, char** argv) {
  const std::string name = argc > 2 ? argv[2] : "";
  const long n = argc > 3 ? std::atol(argv[3]) : 0;
  double (*run)(long) = nullptr;
  if (name == "kf12_double") run = run_updates<Kf12Core<double>>;
  if (name == "kf12_float") run = run_updates<Kf12Core<float>>;
  if (name == "kf12_dense_joseph_double") run = run_updates<Kf12Joseph<double>>;
  if (name == "kf12_dense_joseph_float") run = run_updates<Kf12Joseph<float>>;
  if (name == "kf12_dense_symmetrised_double") run = run_updates<Kf12Symmetrised<double>>;
  if (name == "kf12_dense_symmetrised_float") run = run_updates<Kf12Symmetrised<float>>;
  if (name == "ekf14_double") run = run_updates<Ekf14Core<double>>;
  if (name == "ekf14_float") run = run_updates<Ekf14Core<float>>;
  if (name == "ekf14_dense_joseph_double") run = run_updates<Ekf14Joseph<double>>;
  if (name == "ekf14_dense_joseph_float") run = run_updates<Ekf14Joseph<float>>;
  if (name == "ekf14_dense_symmetrised_double") run = run_updates<Ekf14Symmetrised<double>>;
  if (name == "ekf14_dense_symmetrised_float") run = run_updates<Ekf14Symmetrised<float>>;
  if (name == "ekf14_potter_sequential_double") run = run_updates<Ekf14Potter<double>>;
  if (name == "ekf14_potter_sequential_float") run = run_updates<Ekf14Potter<float>>;
  if (name == "prototype_ekf14_pad16_double") run = run_pad16_updates<double>;
  if (name == "prototype_ekf14_pad16_float") run = run_pad16_updates<float>;
  if (!run || n < 0) {
    std::fprintf(stderr,
                 "usage: ironcal-bench --count-updates NAME N   (NAME: a filter benchmark's name, e.g. ekf14_dense_joseph_float)\n");
    return 2;
  }
  std::printf("%s: %ld updates, checksum %.17g\n", name.c_str(), n, run(n));
  return 0;
}

// The dense references and the old Potter update must be the same filters: after one pass over
// the stream x and P agree with the core's to rounding. Also shows what float costs.
int verify_dense_main() {
  std::printf("samples %zu\n", filter_stream<double>().q.size());
  const auto ekf = run_pass<Ekf14Core<double>>();
  const auto kf = run_pass<Kf12Core<double>>();
  bool ok = true;
  std::printf("ekf14 double, against the core (updated %ld, min eig(P) %.3g):\n", ekf.s.counters.updated, ekf.min_eig);
  ok &= compare("dense Joseph", run_pass<Ekf14Joseph<double>>(), ekf, 1e-6);
  ok &= compare("dense symmetrised", run_pass<Ekf14Symmetrised<double>>(), ekf, 1e-6);
  ok &= compare("sequential Potter (old core)", run_pass<Ekf14Potter<double>>(), ekf, 1e-6);
  std::printf("kf12 double, against the core (updated %ld):\n", kf.s.counters.updated);
  ok &= compare("dense Joseph", run_pass<Kf12Joseph<double>>(), kf, 1e-6);
  ok &= compare("dense symmetrised", run_pass<Kf12Symmetrised<double>>(), kf, 1e-6);
  std::printf("%s\n", ok ? "dense references agree with the core" : "MISMATCH between a dense reference and the core");
  // float against the double core: informative (float differs by its own rounding).
  std::printf("float, against the double core:\n");
  compare("ekf14 core float", run_pass<Ekf14Core<float>>(), ekf, 1e-3);
  compare("ekf14 sequential Potter float", run_pass<Ekf14Potter<float>>(), ekf, 1e-3);
  compare("ekf14 dense Joseph float", run_pass<Ekf14Joseph<float>>(), ekf, 1e-3);
  compare("ekf14 dense symmetrised float", run_pass<Ekf14Symmetrised<float>>(), ekf, 1e-3);
  compare("kf12 core float", run_pass<Kf12Core<float>>(), kf, 1e-3);
  const bool ok_prototypes = verify_prototypes() == 0;
  std::printf("%s\n", ok_prototypes ? "prototypes agree with the core" : "MISMATCH between prototypes and core");
  return ok && ok_prototypes ? 0 : 1;
}

}  // namespace ironcal::bench
