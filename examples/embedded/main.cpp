// The float core as firmware would use it: built with -fno-exceptions -fno-rtti -DEIGEN_NO_MALLOC,
// no heap, no I/O but the printf at the end (build.sh, README.md).
//
// It synthesises the paper's procedure in float (10 s static, a level turn, a 30° tilt, a tilted
// turn, 2 s static; 100 Hz), runs the static detector and the alignment on it, integrates the
// strapdown attitude and feeds every magnetometer sample to the 12-state KF (trusting the true
// heading and inclination) and to the 14-state EKF (guesses 10° and 5° off, the paper's case 3).
// Samples are generated on the fly from the sample index, so nothing is stored: memory is the
// filter states on the stack. Then the default method, the batch refinement (refine_solver.hpp),
// on every 4th sample kept in static arrays (~230 kB, most of it the bias sensitivities): the closed-form start and Gauss–Newton with
// the gyro bias and the χ² gate, from no guess of the heading or the inclination.
// Exit status 1 if an estimate misses the truth it generated.
#include "ironcal/ekf14.hpp"
#include "ironcal/kf12.hpp"
#include "ironcal/refine_solver.hpp"
#include "ironcal/strapdown.hpp"

#include <cstdint>
#include <cstdio>

using namespace ironcal;
using Vec3f = Vec3<float>;
using Quatf = Quat<float>;

// The per-update calls, kept out of line and unmangled so that callgrind can count each one
// (--toggle-collect=embedded_kf12_update, README.md).
extern "C" {
__attribute__((noinline)) UpdateStatus embedded_kf12_update(Kf12State<float>& s, const Kf12Params<float>& p,
                                                            const Vec3f& field_sd, const Quatf& q, const Vec3f& m) {
  return kf12_step<float>(s, p, field_sd, q, m);
}
__attribute__((noinline)) UpdateStatus embedded_ekf14_update(Ekf14State<float>& s, const Ekf14Params<float>& p,
                                                             const Quatf& q, const Vec3f& m) {
  return ekf14_step<float>(s, p, q, m);
}
__attribute__((noinline)) void embedded_strapdown_update(StrapdownState<float>& s, float t, const Vec3f& gyro) {
  strapdown_step<float>(s, t, gyro);
}
}

namespace {

// ---- The synthetic procedure and its truth --------------------------------------------------

constexpr float kRate = 100.0f;  // Hz, IMU and magnetometer sampled together
constexpr float kStatic = 10.0f, kTurn = 30.0f, kTilt = 4.0f, kEnd = 2.0f;  // s
constexpr int kSamples = int((kStatic + 2 * kTurn + kTilt + kEnd) * kRate) + 1;
constexpr float kG = 9.81f;

struct Truth {
  float heading0 = deg2rad(37.0f);     // rad, true initial heading
  float inclination = deg2rad(56.8f);  // rad, the paper's site
  float m0 = 0.3f;                     // gauss, horizontal intensity
  float tilt = deg2rad(30.0f);         // rad, about the body x axis
  Vec3f gyro_bias{0.004f, -0.007f, 0.003f};  // rad/s
  Mat3<float> k;                       // soft iron, eq. (1)
  Vec3f b{0.09f, -0.06f, 0.12f};       // hard iron, gauss
  Truth() { k << 1.10f, 0.04f, -0.03f, 0.02f, 0.92f, 0.05f, -0.04f, 0.03f, 1.06f; }
};

// Noise from the sample index (splitmix64), so that a second pass replays the same samples.
float noise(std::uint32_t i, std::uint32_t channel) {
  std::uint64_t z = (std::uint64_t(i) << 8 | channel) + 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  z ^= z >> 31;
  // Sum of four uniforms in [-0.5, 0.5): mean 0, σ = 1/√3; scaled to σ = 1.
  float s = 0;
  for (int k = 0; k < 4; ++k) s += float((z >> (16 * k)) & 0xFFFF) / 65536.0f - 0.5f;
  return s * 1.7320508f;
}

// Smooth 0 → 1 over [0, 1] with zero rate at both ends, and its derivative.
float ease(float u) { return u - std::sin(2 * kPi<float> * u) / (2 * kPi<float>); }
float ease_rate(float u) { return 1 - std::cos(2 * kPi<float> * u); }

struct Sample {
  float t;
  Quatf q_true;  // body → navigation
  Vec3f gyro, accel, mag;
};

// Heading ψ(t) (one turn per turn phase), tilt β(t), and the body rate of
// q = heading_quat(ψ0 + ψ)·Rx(β):  ω_b = (β̇, −ψ̇ sin β, −ψ̇ cos β).
Sample sample(const Truth& tr, int i) {
  const float t = float(i) / kRate;
  float psi = 0, psi_dot = 0, beta = 0, beta_dot = 0;
  const float t1 = kStatic, t2 = t1 + kTurn, t3 = t2 + kTilt, t4 = t3 + kTurn;
  const float turn_rate = 2 * kPi<float> / kTurn;
  if (t >= t1 && t < t2) {
    psi = 2 * kPi<float> * ease((t - t1) / kTurn);
    psi_dot = turn_rate * ease_rate((t - t1) / kTurn);
  } else if (t >= t2) {
    psi = 2 * kPi<float>;
  }
  if (t >= t2 && t < t3) {
    const float u = (t - t2) / kTilt;
    beta = tr.tilt * (1 - std::cos(kPi<float> * u)) / 2;
    beta_dot = tr.tilt * kPi<float> / (2 * kTilt) * std::sin(kPi<float> * u);
  } else if (t >= t3) {
    beta = tr.tilt;
  }
  if (t >= t3 && t < t4) {
    psi = 2 * kPi<float> * (1 + ease((t - t3) / kTurn));
    psi_dot = turn_rate * ease_rate((t - t3) / kTurn);
  } else if (t >= t4) {
    psi = 4 * kPi<float>;
  }
  Sample s;
  s.t = t;
  s.q_true = heading_quat(tr.heading0 + psi) * Quatf(Eigen::AngleAxisf(beta, Vec3f::UnitX()));
  const Vec3f rate(beta_dot, -psi_dot * std::sin(beta), -psi_dot * std::cos(beta));
  const auto n = [&](std::uint32_t c) { return Vec3f(noise(i, c), noise(i, c + 1), noise(i, c + 2)); };
  s.gyro = rate + tr.gyro_bias + 0.001f * n(0);
  s.accel = s.q_true.conjugate() * Vec3f(0, 0, kG) + 0.02f * n(3);
  const Vec3f m_body = s.q_true.conjugate() * earth_field(tr.m0, tr.inclination);
  s.mag = distort<float>(tr.k, tr.b, m_body) + 0.001f * n(6);
  return s;
}

// The paper's rotation-table test: max |heading error| of the calibrated field over 12 headings
// at tilts 0, 30 and 60° (true attitudes, noise-free field), degrees.
float heading_test(const Truth& tr, const Mat34<float>& S) {
  float worst = 0;
  for (int tilt = 0; tilt <= 60; tilt += 30)
    for (int h = 0; h < 360; h += 30) {
      const Quatf q = heading_quat(deg2rad(float(h))) * Quatf(Eigen::AngleAxisf(deg2rad(float(tilt)), Vec3f::UnitX()));
      const Vec3f m_raw = distort<float>(tr.k, tr.b, q.conjugate() * earth_field(tr.m0, tr.inclination));
      const float e = std::abs(rad2deg(heading_error<float>(q, compensate<float>(S, m_raw))));
      worst = e > worst ? e : worst;
    }
  return worst;
}

float max_abs(const Mat34<float>& a) { return a.cwiseAbs().maxCoeff(); }

// ---- The default method's buffers: static, sized at compile time --------------------------

constexpr int kRefineStride = 4;
constexpr int kRefineSamples = (kSamples + kRefineStride - 1) / kRefineStride;

/// What the refinement needs of a sample (RefineWorkspace reads these members).
struct RefineSampleF {
  float t;
  Quatf q_b2t;                   // strapdown attitude, from heading 0
  Mat3<float> bias_sensitivity;  // G (strapdown.hpp)
  Vec3f m_raw;
  int chain;
};

RefineSampleF g_obs[kRefineSamples];
Vec3f g_r[kRefineSamples];
float g_r2[kRefineSamples], g_scratch[kRefineSamples], g_weight[kRefineSamples];
char g_rejected[kRefineSamples];
RefineChain<float> g_chain[1];

struct RefineOutcome {
  Mat34<float> S;
  float heading0, inclination;
  int iterations;
  long rejected;
  bool ok;
};

/// Closed-form start (refine.hpp) and the staged Gauss–Newton (refine_solver.hpp), as the app's
/// run_refined does without its EKF pass and coarse phase.
RefineOutcome run_refinement(int n, float m0, float bias_sigma) {
  const Span<const RefineSampleF> obs{g_obs, std::size_t(n)};
  GlobalInitAccumulator<float> acc;
  for (const RefineSampleF& o : obs) acc.add(o.q_b2t.toRotationMatrix(), o.m_raw);
  const GlobalInitResult<float> gi = solve_global_init(acc, 1.0f);
  RefineParams<float> par;
  RefinePriors<float> pr;
  pr.bias_sigma = Vec3f::Constant(bias_sigma);
  RefineWorkspace<float> ws{{g_r, std::size_t(n)}, {g_r2, std::size_t(n)}, {g_scratch, std::size_t(n)},
                            {g_rejected, std::size_t(n)}, {g_weight, std::size_t(n)}, {g_chain, 1}, 0};
  refine_attitude_weights(obs, Span<float>{g_weight, std::size_t(n)}, par, true);
  RefineEstimate<float> est;
  est.p.head<12>() = s_to_state<float>(m0 * gi.S);
  est.p(kRefHeading0) = gi.heading0;
  est.p(kRefTanIncl) = gi.tan_incl;
  g_chain[0].psi = gi.heading0;
  RefinePass<float> pass;
  refine_accumulate(pass, ws, obs, est, m0, 1.0f, false, 0.0f, par);
  est.sigma2 = refine_residual_variance(ws);
  const RefineStatus status = refine_solve_stages(ws, obs, m0, pr, par, 0, 3, est, pass, 0.0f, par.stop_decrease);
  long rejected = 0;
  for (int i = 0; i < n; ++i) rejected += g_rejected[i];
  return {s_from_state<float>(est.p), wrap_pi(est.p(kRefHeading0)), std::atan(est.p(kRefTanIncl)), est.iterations,
          rejected, gi.ok && status == RefineStatus::Ok};
}

}  // namespace

int main() {
  const Truth tr;

  // 1. Static detector on the start, then the alignment (roll/pitch, gyro bias, heading 0).
  // A snapshot each second: the means come from one taken 1–2 s before the end, so the slow
  // start of the turn, which the detector needs a moment to see, stays out of the bias.
  const StaticDetectorParams<float> dp;
  StaticDetectorState<float> det, snap_old, snap_new;
  int i_end = 0;
  for (; i_end < kSamples; ++i_end) {
    const Sample s = sample(tr, i_end);
    if (i_end % int(kRate) == 0) snap_old = snap_new, snap_new = det;
    if (!static_detector_step<float>(det, dp, s.t, s.gyro, s.accel)) break;
  }
  if (snap_old.count < 8 || static_duration(snap_old) < dp.min_duration) {
    std::printf("no static period\n");
    return 1;
  }
  const Vec3f bias = snap_old.gyro_sum / float(snap_old.count);
  const Quatf q0 = align<float>(snap_old.accel_sum / float(snap_old.count), 0.0f);

  // 2. Strapdown from the first sample, and both filters on every magnetometer sample.
  Kf12Params<float> kp;
  kp.horizontal_field = tr.m0;
  kp.inclination = tr.inclination;  // trusted: the KF is given the truth
  kp.heading0 = tr.heading0;
  kp.measurement_sigma = 0.001f;
  kp.prior_sigma_offset = 0.6f;
  const Vec3f field_sd = kf12_field_in_strapdown_frame(kp);
  Kf12State<float> kf = kf12_init<float>(kp);

  Ekf14Params<float> ep;
  ep.horizontal_field = tr.m0;
  ep.measurement_sigma = 0.001f;
  ep.prior_sigma_offset = 0.6f;
  const float heading_guess = tr.heading0 + deg2rad(10.0f), incl_guess = tr.inclination + deg2rad(5.0f);
  Ekf14State<float> ekf = ekf14_init<float>(ep, heading_guess, incl_guess);

  const Sample first = sample(tr, 0);
  StrapdownState<float> sd = strapdown_start<float>(first.t, q0, bias, first.gyro);
  long strapdown_updates = 0;
  float attitude_error = 0;  // rad, strapdown vs truth (with the true ψ0 applied), at the end
  for (int i = 0; i < kSamples; ++i) {
    const Sample s = sample(tr, i);
    if (i > 0) embedded_strapdown_update(sd, s.t, s.gyro), ++strapdown_updates;
    embedded_kf12_update(kf, kp, field_sd, sd.q_b2t, s.mag);
    embedded_ekf14_update(ekf, ep, sd.q_b2t, s.mag);
    if (i % kRefineStride == 0) g_obs[i / kRefineStride] = {s.t, sd.q_b2t, sd.bias_sensitivity, s.mag, 0};
    if (i == kSamples - 1) attitude_error = (heading_quat(tr.heading0) * sd.q_b2t).angularDistance(s.q_true);
  }

  // 3. Report: state sizes, estimates against the truth generated above.
  bool ok_s = false;
  const Mat34<float> S_true = s_from_soft_hard<float>(tr.k, tr.b, &ok_s);
  const Mat34<float> S_kf = kf12_calibration(kf), S_ekf = ekf14_calibration(ekf);
  const float kf_err = max_abs(S_kf - S_true), ekf_err = max_abs(S_ekf - S_true);
  const float kf_head = heading_test(tr, S_kf), ekf_head = heading_test(tr, S_ekf);
  const float ekf_psi0 = rad2deg(wrap_pi(ekf.x(kHeading0))), ekf_incl = rad2deg(ekf14_inclination(ekf));

  std::printf("sizeof: Kf12State<float> %zu, Ekf14State<float> %zu, StrapdownState<float> %zu, "
              "StaticDetectorState<float> %zu\n",
              sizeof(Kf12State<float>), sizeof(Ekf14State<float>), sizeof(StrapdownState<float>),
              sizeof(StaticDetectorState<float>));
  std::printf("sizeof: Kf12Params<float> %zu, Ekf14Params<float> %zu, StaticDetectorParams<float> %zu\n",
              sizeof(Kf12Params<float>), sizeof(Ekf14Params<float>), sizeof(StaticDetectorParams<float>));
  std::printf("samples %d, static period %.2f s (%d samples), gyro bias error %.2e rad/s\n", kSamples,
              double(static_duration(snap_old)), snap_old.count, double((bias - tr.gyro_bias).norm()));
  std::printf("updates: strapdown %ld, kf12 %ld (refused %ld), ekf14 %ld (refused %ld)\n", strapdown_updates,
              kf.counters.updated, kf.counters.refused, ekf.counters.updated, ekf.counters.refused);
  std::printf("strapdown attitude error at the end: %.3f deg\n", double(rad2deg(attitude_error)));
  std::printf("S true   [%8.4f %8.4f %8.4f %8.4f; %8.4f %8.4f %8.4f %8.4f; %8.4f %8.4f %8.4f %8.4f]\n",
              double(S_true(0, 0)), double(S_true(0, 1)), double(S_true(0, 2)), double(S_true(0, 3)),
              double(S_true(1, 0)), double(S_true(1, 1)), double(S_true(1, 2)), double(S_true(1, 3)),
              double(S_true(2, 0)), double(S_true(2, 1)), double(S_true(2, 2)), double(S_true(2, 3)));
  std::printf("kf12:  max |S - S_true| %.2e, heading test max error %.3f deg\n", double(kf_err), double(kf_head));
  std::printf("ekf14: max |S - S_true| %.2e, heading test max error %.3f deg, "
              "heading0 %.3f deg (true %.1f, guess %.1f), inclination %.3f deg (true %.1f, guess %.1f)\n",
              double(ekf_err), double(ekf_head), double(ekf_psi0), double(rad2deg(tr.heading0)),
              double(rad2deg(heading_guess)), double(ekf_incl), double(rad2deg(tr.inclination)),
              double(rad2deg(incl_guess)));
  const float uncalibrated = heading_test(tr, identity_calibration<float>());
  std::printf("uncalibrated heading test max error %.2f deg\n", double(uncalibrated));

  // 4. The default method on every 4th sample, from no guess (the closed form starts it).
  const RefineOutcome ref = run_refinement(kRefineSamples, tr.m0, 0.005f);
  const float ref_head = heading_test(tr, ref.S);
  std::printf("refine: %d samples, %d iterations, %ld rejected, max |S - S_true| %.2e, heading test max error %.3f deg, "
              "heading0 %.3f deg, inclination %.3f deg; static buffers %zu bytes\n",
              kRefineSamples, ref.iterations, ref.rejected, double(max_abs(ref.S - S_true)), double(ref_head),
              double(rad2deg(ref.heading0)), double(rad2deg(ref.inclination)),
              sizeof(g_obs) + sizeof(g_r) + sizeof(g_r2) + sizeof(g_scratch) + sizeof(g_weight) + sizeof(g_rejected) +
                  sizeof(g_chain));

  // Limits about twice what this run gives (the 60° tilt is outside the procedure's 30°).
  const bool ok = ok_s && kf_head < 1.0f && ekf_head < 2.0f && std::abs(ekf_psi0 - rad2deg(tr.heading0)) < 1.0f &&
                  std::abs(ekf_incl - rad2deg(tr.inclination)) < 1.0f && ref.ok && ref_head < 1.0f &&
                  std::abs(rad2deg(ref.heading0 - tr.heading0)) < 1.0f;
  std::printf("%s\n", ok ? "ok" : "FAILED: an estimate is off");
  return ok ? 0 : 1;
}
