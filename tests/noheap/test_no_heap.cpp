// Proves that the per-sample functions of the core never touch the heap: global operator new /
// delete and (on glibc) malloc/calloc/realloc/memalign are replaced by counting versions, and each
// per-sample function must run over a whole simulated log with both counters unchanged.
// malloc is counted too because Eigen's dynamic storage calls std::malloc, not operator new.
// A separate executable: the replacements are global and would count the other tests' work.
#include "ironcal/ekf14.hpp"
#include "ironcal/ellipsoid_fit.hpp"
#include "ironcal/kf12.hpp"
#include "ironcal/refine.hpp"
#include "ironcal/refine_solver.hpp"
#include "ironcal/strapdown.hpp"
#include "pipeline/attitude.hpp"
#include "pipeline/calibrate_internal.hpp"
#include "sim/simulate.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>
#include <vector>

// ---------------------------------------------------------------------------------------------
// Counting allocator

namespace {
std::atomic<long> g_news{0};     // operator new / new[] calls, every overload
std::atomic<long> g_mallocs{0};  // malloc-family calls (operator new's included)
}  // namespace

#if defined(__GLIBC__) && !defined(__SANITIZE_ADDRESS__)
#define IRONCAL_COUNT_MALLOC 1
// glibc's own entry points: the replacements count, then forward to the real allocator.
extern "C" {
void* __libc_malloc(std::size_t) noexcept;
void* __libc_calloc(std::size_t, std::size_t) noexcept;
void* __libc_realloc(void*, std::size_t) noexcept;
void* __libc_memalign(std::size_t, std::size_t) noexcept;
void __libc_free(void*) noexcept;

void* malloc(std::size_t n) noexcept {
  g_mallocs.fetch_add(1, std::memory_order_relaxed);
  return __libc_malloc(n);
}
void* calloc(std::size_t n, std::size_t size) noexcept {
  g_mallocs.fetch_add(1, std::memory_order_relaxed);
  return __libc_calloc(n, size);
}
void* realloc(void* p, std::size_t n) noexcept {
  g_mallocs.fetch_add(1, std::memory_order_relaxed);
  return __libc_realloc(p, n);
}
void* memalign(std::size_t alignment, std::size_t n) noexcept {
  g_mallocs.fetch_add(1, std::memory_order_relaxed);
  return __libc_memalign(alignment, n);
}
void* aligned_alloc(std::size_t alignment, std::size_t n) noexcept {
  g_mallocs.fetch_add(1, std::memory_order_relaxed);
  return __libc_memalign(alignment, n);
}
int posix_memalign(void** out, std::size_t alignment, std::size_t n) noexcept {
  g_mallocs.fetch_add(1, std::memory_order_relaxed);
  void* p = __libc_memalign(alignment, n);
  if (!p) return 12;  // ENOMEM
  *out = p;
  return 0;
}
void free(void* p) noexcept { __libc_free(p); }
}
#endif

namespace {
void* counted_new(std::size_t n) {
  g_news.fetch_add(1, std::memory_order_relaxed);
  void* p = std::malloc(n ? n : 1);
  if (!p) throw std::bad_alloc();
  return p;
}
void* counted_new(std::size_t n, std::align_val_t al) {
  g_news.fetch_add(1, std::memory_order_relaxed);
  const std::size_t a = static_cast<std::size_t>(al);
  void* p = std::aligned_alloc(a, (n + a - 1) / a * a + (n == 0 ? a : 0));  // size: a multiple of a
  if (!p) throw std::bad_alloc();
  return p;
}
}  // namespace

void* operator new(std::size_t n) { return counted_new(n); }
void* operator new[](std::size_t n) { return counted_new(n); }
void* operator new(std::size_t n, const std::nothrow_t&) noexcept { try { return counted_new(n); } catch (...) { return nullptr; } }
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept { try { return counted_new(n); } catch (...) { return nullptr; } }
void* operator new(std::size_t n, std::align_val_t a) { return counted_new(n, a); }
void* operator new[](std::size_t n, std::align_val_t a) { return counted_new(n, a); }
void* operator new(std::size_t n, std::align_val_t a, const std::nothrow_t&) noexcept { try { return counted_new(n, a); } catch (...) { return nullptr; } }
void* operator new[](std::size_t n, std::align_val_t a, const std::nothrow_t&) noexcept { try { return counted_new(n, a); } catch (...) { return nullptr; } }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t, const std::nothrow_t&) noexcept { std::free(p); }

namespace {

struct Allocations {
  long news = 0, mallocs = 0;
};

/// Allocations made while running f (single-threaded test: nothing else runs meanwhile).
template <typename F> Allocations count_allocations(F&& f) {
  const long n0 = g_news.load(), m0 = g_mallocs.load();
  f();
  return {g_news.load() - n0, g_mallocs.load() - m0};
}

#define EXPECT_NO_HEAP(a)                     \
  do {                                        \
    const Allocations a_ = (a);               \
    EXPECT_EQ(a_.news, 0) << "operator new";  \
    EXPECT_EQ(a_.mallocs, 0) << "malloc";     \
  } while (0)

constexpr int kPasses = 3;  // each counted region replays the whole log this many times

// ---------------------------------------------------------------------------------------------
// Inputs: the paper's procedure simulated (default SimConfig: 7 601 samples at 100 Hz), aligned
// and integrated as calibrate() does; the filters get calibrate()'s tuning (bench/bench_data.hpp).
// All of it is built outside the counted regions.

using namespace ironcal;

struct Data {
  app::Log log;
  app::Alignment al;
  std::vector<app::Observation> obs;
  GlobalInitResult<double> gi;
  app::detail::FilterSetup setup{};
};

const Data& data() {
  static const Data d = [] {
    Data p;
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

/// The observation stream in Scalar, with its rotation matrices and G precomputed.
template <typename Scalar> struct Stream {
  std::vector<Quat<Scalar>> q;
  std::vector<Mat3<Scalar>> R, G;
  std::vector<Vec3<Scalar>> m;
  std::vector<Scalar> imu_t;
  std::vector<Vec3<Scalar>> gyro, accel;
};

template <typename Scalar> const Stream<Scalar>& stream() {
  static const Stream<Scalar> s = [] {
    Stream<Scalar> out;
    for (const auto& o : data().obs) {
      out.q.push_back(o.q_b2t.cast<Scalar>());
      out.R.push_back(o.q_b2t.toRotationMatrix().cast<Scalar>());
      out.G.push_back(o.bias_sensitivity.cast<Scalar>());
      out.m.push_back(o.m_raw.cast<Scalar>());
    }
    for (const auto& i : data().log.imu) {
      out.imu_t.push_back(Scalar(i.t));
      out.gyro.push_back(i.gyro.cast<Scalar>());
      out.accel.push_back(i.accel.cast<Scalar>());
    }
    return out;
  }();
  return s;
}

template <typename Scalar> Kf12Params<Scalar> kf12_params() {
  const auto& f = data().setup;
  Kf12Params<Scalar> p;
  p.horizontal_field = Scalar(f.m0);
  p.inclination = Scalar(f.inclination);
  p.heading0 = Scalar(f.heading0);
  p.measurement_sigma = Scalar(f.sigma);
  p.prior_sigma_offset = Scalar(f.field_norm);
  return p;
}

template <typename Scalar> Ekf14Params<Scalar> ekf14_params() {
  const auto& f = data().setup;
  Ekf14Params<Scalar> p;
  p.horizontal_field = Scalar(f.m0);
  p.measurement_sigma = Scalar(f.sigma);
  p.prior_sigma_offset = Scalar(f.field_norm);
  return p;
}

template <typename Scalar> Ekf14State<Scalar> ekf14_start(const Ekf14Params<Scalar>& p) {
  const Data& d = data();
  return ekf14_init<Scalar>(p, Scalar(d.gi.heading0), Scalar(std::atan(d.gi.tan_incl)),
                            (d.setup.m0 * d.gi.S).cast<Scalar>());
}

template <typename T> class NoHeap : public ::testing::Test {};
struct ScalarNames {
  template <typename T> static std::string GetName(int) { return std::is_same_v<T, float> ? "float" : "double"; }
};
using Scalars = ::testing::Types<double, float>;
TYPED_TEST_SUITE(NoHeap, Scalars, ScalarNames);

}  // namespace

// ---------------------------------------------------------------------------------------------
// The counter itself: these must see allocations, or the tests below prove nothing.

TEST(NoHeapCounter, SeesOperatorNew) {
  int* volatile p = nullptr;  // volatile: the compiler may not elide the new/delete pair
  const Allocations a = count_allocations([&] { p = new int(42); });
  delete p;
  EXPECT_EQ(a.news, 1);
}

TEST(NoHeapCounter, SeesVectorGrowth) {
  std::vector<double> v;
  const Allocations a = count_allocations([&] {
    for (int i = 0; i < 100; ++i) v.push_back(i);
  });
  EXPECT_GE(a.news, 1);
  EXPECT_EQ(v.size(), 100u);
}

TEST(NoHeapCounter, SeesEigenDynamicMatrix) {
#ifdef IRONCAL_COUNT_MALLOC
  volatile double sink = 0;
  const Allocations a = count_allocations([&] {
    Eigen::MatrixXd m = Eigen::MatrixXd::Identity(8, 8);  // Eigen calls std::malloc, not new
    sink = m.sum();
  });
  EXPECT_GE(a.mallocs, 1);
  EXPECT_EQ(sink, 8.0);
#else
  GTEST_SKIP() << "malloc is counted on glibc only";
#endif
}

// ---------------------------------------------------------------------------------------------
// The per-sample functions.

TYPED_TEST(NoHeap, Kf12Step) {
  using S = TypeParam;
  const Stream<S>& st = stream<S>();
  const Kf12Params<S> p = kf12_params<S>();
  const Vec3<S> field_sd = kf12_field_in_strapdown_frame(p);
  Kf12State<S> s = kf12_init<S>(p);
  for (int i = 0; i < 10; ++i) kf12_step<S>(s, p, field_sd, st.q[i], st.m[i]);  // warm-up
  const Allocations a = count_allocations([&] {
    for (int pass = 0; pass < kPasses; ++pass)
      for (size_t i = 0; i < st.m.size(); ++i) kf12_step<S>(s, p, field_sd, st.q[i], st.m[i]);
  });
  EXPECT_NO_HEAP(a);
  EXPECT_GT(s.counters.updated, long(st.m.size()));  // the loop ran and the filter took samples
}

TYPED_TEST(NoHeap, Ekf14Step) {
  using S = TypeParam;
  const Stream<S>& st = stream<S>();
  Ekf14Params<S> p = ekf14_params<S>();
  Ekf14State<S> s = ekf14_start<S>(p);
  for (int i = 0; i < 10; ++i) ekf14_step<S>(s, p, st.q[i], st.m[i]);
  const Allocations plain = count_allocations([&] {
    for (int pass = 0; pass < kPasses; ++pass)
      for (size_t i = 0; i < st.m.size(); ++i) ekf14_step<S>(s, p, st.q[i], st.m[i]);
  });
  EXPECT_NO_HEAP(plain);
  EXPECT_GT(s.counters.updated, long(st.m.size()));
  // The χ² gate and the NIS output (the branches that return early).
  p.gate_chi2 = S(11.34);
  S nis_sum = 0;
  const Allocations gated = count_allocations([&] {
    for (size_t i = 0; i < st.m.size(); ++i) {
      S nis = 0;
      ekf14_step<S>(s, p, st.q[i], st.m[i], &nis);
      nis_sum += nis;
    }
  });
  EXPECT_NO_HEAP(gated);
  EXPECT_GT(nis_sum, S(0));
}

TYPED_TEST(NoHeap, StrapdownStep) {
  using S = TypeParam;
  const Stream<S>& st = stream<S>();
  const Vec3<S> bias = data().al.gyro_bias.cast<S>();
  StrapdownState<S> s = strapdown_start<S>(st.imu_t[0], Quat<S>::Identity(), bias, st.gyro[0]);
  strapdown_step<S>(s, st.imu_t[1], st.gyro[1]);
  const Allocations a = count_allocations([&] {
    for (int pass = 0; pass < kPasses; ++pass) {
      s = strapdown_start<S>(st.imu_t[0], Quat<S>::Identity(), bias, st.gyro[0]);
      for (size_t i = 1; i < st.gyro.size(); ++i) strapdown_step<S>(s, st.imu_t[i], st.gyro[i]);
    }
  });
  EXPECT_NO_HEAP(a);
  EXPECT_GT(s.bias_sensitivity.norm(), S(1));  // integrated over the whole log
}

TYPED_TEST(NoHeap, StaticDetectorStep) {
  using S = TypeParam;
  const Stream<S>& st = stream<S>();
  const StaticDetectorParams<S> p;
  int accepted = 0;
  const Allocations a = count_allocations([&] {
    for (int pass = 0; pass < kPasses; ++pass) {
      StaticDetectorState<S> s;
      for (size_t i = 0; i < st.gyro.size(); ++i) accepted += static_detector_step<S>(s, p, st.imu_t[i], st.gyro[i], st.accel[i]);
    }
  });
  EXPECT_NO_HEAP(a);
  EXPECT_GT(accepted, kPasses * 500);  // the 10 s static start at 100 Hz, judged every sample
}

/// The refinement's parameters at the closed-form start, as run_refined begins.
template <typename S> RefineVector<S> closed_form_start(const Data& d) {
  RefineVector<S> par = RefineVector<S>::Zero();
  par.template head<12>() = s_to_state<S>((d.setup.m0 * d.gi.S).cast<S>());
  par(kRefHeading0) = S(d.gi.heading0);
  par(kRefTanIncl) = S(d.gi.tan_incl);
  return par;
}

TYPED_TEST(NoHeap, RefineResidualAndNormalEquations) {
  using S = TypeParam;
  const Stream<S>& st = stream<S>();
  const Data& d = data();
  const RefineVector<S> par = closed_form_start<S>(d);
  const S m0 = S(d.setup.m0), w = S(1) / (S(d.setup.sigma) * S(d.setup.sigma));
  NormalEquations<S, kRefSize> ne;
  RefineJacobian<S> J;
  const Allocations a = count_allocations([&] {
    for (int pass = 0; pass < kPasses; ++pass)
      for (size_t i = 0; i < st.m.size(); ++i) {
        const Vec3<S> r = refine_residual<S>(par, m0, st.R[i], st.G[i], st.m[i], &J);
        ne.add(J, r, w);
      }
  });
  EXPECT_NO_HEAP(a);
  EXPECT_EQ(ne.samples, long(kPasses * st.m.size()));
  EXPECT_GT(ne.JtJ(0, 0), S(0));
}

TYPED_TEST(NoHeap, StructuredNormalEquationsWithTheBiasChain) {
  using S = TypeParam;
  const Stream<S>& st = stream<S>();
  const Data& d = data();
  const RefineVector<S> par = closed_form_start<S>(d);
  const S m0 = S(d.setup.m0), w = S(1) / (S(d.setup.sigma) * S(d.setup.sigma));
  const RefineModel<S> model(par, m0);
  RefineNormalEquations<S> ne;
  const Allocations a = count_allocations([&] {
    for (int pass = 0; pass < kPasses; ++pass) {
      BiasCorrectionChain<S> chain(Vec3<S>(S(1e-3), S(-2e-3), S(5e-4)));  // what refined.cpp runs per pass
      for (size_t i = 0; i < st.m.size(); ++i) {
        chain.next(Quat<S>(st.R[i]), st.G[i]);
        ne.add(refine_linearize<S>(model, chain.R, chain.G, st.m[i]), w);
      }
    }
  });
  EXPECT_NO_HEAP(a);
  EXPECT_EQ(ne.samples, long(kPasses * st.m.size()));
  EXPECT_GT(ne.Phi(0, 0), S(0));
}

TYPED_TEST(NoHeap, GlobalInitAccumulatorAdd) {
  using S = TypeParam;
  const Stream<S>& st = stream<S>();
  GlobalInitAccumulator<S> acc;
  const Allocations a = count_allocations([&] {
    for (int pass = 0; pass < kPasses; ++pass)
      for (size_t i = 0; i < st.m.size(); ++i) acc.add(st.R[i], st.m[i]);
  });
  EXPECT_NO_HEAP(a);
  EXPECT_EQ(acc.samples, long(kPasses * st.m.size()));
}

TYPED_TEST(NoHeap, SphereAndEllipsoidAccumulatorAdd) {
  using S = TypeParam;
  const Stream<S>& st = stream<S>();
  SphereFitAccumulator<S> sphere;
  EllipsoidFitAccumulator<S> ellipsoid;
  const Allocations a = count_allocations([&] {
    for (int pass = 0; pass < kPasses; ++pass)
      for (size_t i = 0; i < st.m.size(); ++i) {
        sphere.add(st.m[i]);
        ellipsoid.add(st.m[i]);
      }
  });
  EXPECT_NO_HEAP(a);
  EXPECT_EQ(sphere.samples, int(kPasses * st.m.size()));
  EXPECT_EQ(ellipsoid.samples, int(kPasses * st.m.size()));
}

// The default method's solver (refine_solver.hpp): a staged solve over the whole log, with the
// attitude weights, the gate and the bias chain, in buffers allocated before the count.
namespace {
template <typename Scalar> struct RefineSampleOf {
  Scalar t;
  Quat<Scalar> q_b2t;
  Mat3<Scalar> bias_sensitivity;
  Vec3<Scalar> m_raw;
  int chain;
};
}  // namespace

TYPED_TEST(NoHeap, RefineSolveStages) {
  using S = TypeParam;
  const Data& d = data();
  std::vector<RefineSampleOf<S>> obs;
  for (const auto& o : d.obs)
    obs.push_back({S(o.t), o.q_b2t.cast<S>(), o.bias_sensitivity.cast<S>(), o.m_raw.cast<S>(), 0});
  const size_t n = obs.size();
  std::vector<Vec3<S>> r(n);
  std::vector<S> r2(n), scratch(n);
  std::vector<char> rejected(n, 0);
  std::vector<float> weight(n);
  std::vector<RefineChain<S>> chains(1);
  const RefineWorkspace<S> ws{{r.data(), n}, {r2.data(), n}, {scratch.data(), n}, {rejected.data(), n},
                              {weight.data(), n}, {chains.data(), 1}, 0};
  const Span<const RefineSampleOf<S>> samples{obs.data(), n};
  const S m0 = S(d.setup.m0);
  RefineParams<S> par;
  RefinePriors<S> pr;
  pr.bias_sigma = Vec3<S>::Constant(S(0.005));
  RefineEstimate<S> est;
  est.p.template head<12>() = s_to_state<S>((d.setup.m0 * d.gi.S).cast<S>());
  est.p(kRefHeading0) = S(d.gi.heading0);
  est.p(kRefTanIncl) = S(d.gi.tan_incl);
  chains[0].psi = est.p(kRefHeading0);
  RefinePass<S> pass;
  RefineStatus status = RefineStatus::Unobservable;
  S start_cost = 0;
  const Allocations a = count_allocations([&] {
    refine_attitude_weights(samples, Span<float>{weight.data(), n}, par, true);
    refine_accumulate(pass, ws, samples, est, m0, S(1), false, S(0), par);
    est.sigma2 = refine_residual_variance(ws);
    start_cost = pass.sum_sq_used / S(pass.used);
    status = refine_solve_stages(ws, samples, m0, pr, par, 0, 3, est, pass, S(0), par.stop_decrease);
  });
  EXPECT_NO_HEAP(a);
  EXPECT_EQ(status, RefineStatus::Ok);
  EXPECT_GT(est.iterations, 1);
  // The solve improves on the closed-form start (mean |r|², gated samples out; measured 1.3 %
  // lower in both precisions: the start is close on a simulated procedure).
  EXPECT_LT(pass.sum_sq_used / S(pass.used), S(0.995) * start_cost) << start_cost;
}
