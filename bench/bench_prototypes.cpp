// Prototypes of speed-ups the core could adopt, measured next to it (docs/performance.md).
// They live here only to put numbers on the suggestions (the kf12 shared RLS and the structured
// normal equations started here and are in the core now).
#include "bench_data.hpp"

#include <benchmark/benchmark.h>

#include <cstdio>

namespace ironcal::bench {
namespace {

// ekf14 padded to 16 states: the core's own kalman_update<Scalar, 16> with two zero rows and
// columns in L and zero columns in H (Potter keeps them zero). 16 floats fill whole SIMD
// registers where 14 leave a remainder Eigen handles with scalar code.
template <typename Scalar> struct Ekf14Pad16 {
  Eigen::Matrix<Scalar, 16, 1> x;
  Eigen::Matrix<Scalar, 16, 16> L;
};

template <typename Scalar> Ekf14Pad16<Scalar> pad16_init(const FilterStream<Scalar>& d) {
  const Ekf14State<Scalar> core = ekf14_init<Scalar>(d.ekf, d.heading0, d.inclination, d.S0);
  Ekf14Pad16<Scalar> s;
  s.x.setZero();
  s.L.setZero();
  s.x.template head<14>() = core.x;
  s.L.template topLeftCorner<14, 14>() = ekf14_covariance(core).llt().matrixL();
  return s;
}

template <typename Scalar> void pad16_step(Ekf14Pad16<Scalar>& s, const FilterStream<Scalar>& d, size_t i) {
  Ekf14Jacobian<Scalar> H14;
  const Ekf14Vector<Scalar> x14 = s.x.template head<14>();
  const Vec3<Scalar> h = ekf14_measurement<Scalar>(x14, d.q[i].toRotationMatrix(), d.m[i], &H14);
  Eigen::Matrix<Scalar, 3, 16> H = Eigen::Matrix<Scalar, 3, 16>::Zero();
  H.template leftCols<14>() = H14;
  kalman_update<Scalar, 16>(s.x, s.L, H, ekf14_z(d.ekf) - h, d.ekf.measurement_sigma, Scalar(0));
}

template <typename Scalar> void BM_ekf14_pad16(benchmark::State& st) {
  const FilterStream<Scalar>& d = filter_stream<Scalar>();
  Ekf14Pad16<Scalar> s = pad16_init(d);
  size_t i = 0;
  for (auto _ : st) {
    pad16_step(s, d, i);
    if (++i == d.q.size()) {
      st.PauseTiming();
      s = pad16_init(d);
      i = 0;
      st.ResumeTiming();
    }
  }
  benchmark::DoNotOptimize(s.x.data());
  st.SetItemsProcessed(st.iterations());
}
BENCHMARK_TEMPLATE(BM_ekf14_pad16, double)->Name("prototype_ekf14_pad16_double");
BENCHMARK_TEMPLATE(BM_ekf14_pad16, float)->Name("prototype_ekf14_pad16_float");

// The refinement pass with JᵀJ as a fixed-size (inlined, coefficient-based) product instead of
// selfadjointView().rankUpdate(), which Eigen sends through its blocked GEMM kernel with
// packing: that overhead dominates for a 17×3 operand.
void BM_refine_pass_lazy_jtj(benchmark::State& st) {
  const PipelineData& d = pipeline_data();
  const RefineVector<double> p = refine_start(d);
  const double w = 1.0 / (d.setup.sigma * d.setup.sigma);
  RefineJacobian<double> J;
  for (auto _ : st) {
    RefineMatrix<double> JtJ = RefineMatrix<double>::Zero();
    RefineVector<double> Jtr = RefineVector<double>::Zero();
    double cost = 0;
    for (const app::Observation& o : d.obs) {
      const Vec3<double> r =
          refine_residual<double>(p, d.setup.m0, o.q_b2t.toRotationMatrix(), o.bias_sensitivity, o.m_raw, &J);
      JtJ.noalias() += (w * J.transpose()).lazyProduct(J);
      Jtr.noalias() += w * (J.transpose() * r);
      cost += w * r.squaredNorm();
    }
    benchmark::DoNotOptimize(JtJ.data());
    benchmark::DoNotOptimize(Jtr.data());
    benchmark::DoNotOptimize(cost);
  }
  const double n = double(d.obs.size());
  st.SetItemsProcessed(int64_t(double(st.iterations()) * n));
}
BENCHMARK(BM_refine_pass_lazy_jtj)->Name("prototype_refine_pass_lazy_jtj_double")->Unit(benchmark::kMicrosecond);

// Residual and Jacobian alone: how much of a pass is the model and how much the accumulation.
void BM_refine_residual_only(benchmark::State& st) {
  const PipelineData& d = pipeline_data();
  const RefineVector<double> p = refine_start(d);
  RefineJacobian<double> J;
  for (auto _ : st) {
    double acc = 0;
    for (const app::Observation& o : d.obs) {
      const Vec3<double> r =
          refine_residual<double>(p, d.setup.m0, o.q_b2t.toRotationMatrix(), o.bias_sensitivity, o.m_raw, &J);
      benchmark::DoNotOptimize(J.data());
      acc += r.sum();
    }
    benchmark::DoNotOptimize(acc);
  }
  st.SetItemsProcessed(int64_t(double(st.iterations()) * double(d.obs.size())));
}
BENCHMARK(BM_refine_residual_only)->Name("prototype_refine_residual_only_double")->Unit(benchmark::kMicrosecond);

}  // namespace

/// --count-updates for the padded ekf14 prototype.
template <typename Scalar> __attribute__((noinline)) double run_pad16_updates(long count) {
  const FilterStream<Scalar>& d = filter_stream<Scalar>();
  Ekf14Pad16<Scalar> s = pad16_init(d);
  double checksum = 0;
  size_t i = 0;
  for (long k = 0; k < count; ++k) {
    pad16_step(s, d, i);
    if (++i == d.q.size()) {
      checksum += double(s.x.sum());
      s = pad16_init(d);
      i = 0;
    }
  }
  return checksum + double(s.x.sum());
}
template double run_pad16_updates<double>(long);
template double run_pad16_updates<float>(long);

/// --verify part for the prototypes: same results as the core.
int verify_prototypes() {
  const FilterStream<double>& d = filter_stream<double>();
  Ekf14State<float> ekf = ekf14_init<float>(filter_stream<float>().ekf, filter_stream<float>().heading0,
                                            filter_stream<float>().inclination, filter_stream<float>().S0);
  Ekf14Pad16<float> pad = pad16_init(filter_stream<float>());
  for (size_t i = 0; i < d.q.size(); ++i) {
    ekf14_step<float>(ekf, filter_stream<float>().ekf, filter_stream<float>().q[i], filter_stream<float>().m[i]);
    pad16_step(pad, filter_stream<float>(), i);
  }
  const double dpad = (ekf.x - pad.x.head<14>()).cwiseAbs().maxCoeff();

  const PipelineData& pd = pipeline_data();
  const RefineVector<double> p = refine_start(pd);
  NormalEquations<double, kRefSize> ne;
  RefineNormalEquations<double> sn;
  const RefineModel<double> model(p, pd.setup.m0);
  RefineMatrix<double> JtJ = RefineMatrix<double>::Zero();
  RefineJacobian<double> J;
  for (const app::Observation& o : pd.obs) {
    const Vec3<double> r = refine_residual<double>(p, pd.setup.m0, o.q_b2t.toRotationMatrix(), o.bias_sensitivity,
                                                   o.m_raw, &J);
    ne.add(J, r, 1.0);
    sn.add(refine_linearize<double>(model, o.q_b2t.toRotationMatrix(), o.bias_sensitivity, o.m_raw), 1.0);
    JtJ.noalias() += J.transpose().lazyProduct(J);
  }
  const double dJ = (ne.information() - JtJ).cwiseAbs().maxCoeff() / JtJ.cwiseAbs().maxCoeff();
  const double dS = (ne.information() - sn.information()).cwiseAbs().maxCoeff() / JtJ.cwiseAbs().maxCoeff();
  const double dg = (ne.Jtr - sn.Jtr).cwiseAbs().maxCoeff() / ne.Jtr.cwiseAbs().maxCoeff();
  std::printf("ekf14 pad16 prototype (float): max|dx| %.3g vs the core\n", dpad);
  std::printf("lazy JtJ prototype: relative max|dJtJ| %.3g\n", dJ);
  std::printf("structured normal equations (core): relative max|dJtJ| %.3g, max|dJtr| %.3g\n", dS, dg);
  return dJ < 1e-12 && dS < 1e-9 && dg < 1e-9 && dpad < 1e-4 ? 0 : 1;
}

}  // namespace ironcal::bench
