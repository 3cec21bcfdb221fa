// Unit tests of the core formulas: conventions, S ⇄ (k, b), strapdown, the EKF Jacobian, the
// refinement Jacobian and the closed-form initialisation.
#include "ironcal/ekf14.hpp"
#include "ironcal/kf12.hpp"
#include "ironcal/refine.hpp"
#include "ironcal/strapdown.hpp"
#include "ironcal/symmetric_eigen.hpp"

#include <gtest/gtest.h>
#include <limits>
#include <random>

using namespace ironcal;

namespace {

Eigen::Quaterniond random_quat(std::mt19937& rng) {
  std::normal_distribution<double> n(0, 1);
  return Eigen::Quaterniond(n(rng), n(rng), n(rng), n(rng)).normalized();
}

}  // namespace

TEST(Conventions, HeadingRotationGivesClockwiseHeading) {
  for (double deg : {0.0, 30.0, 90.0, 200.0, -45.0}) {
    const Eigen::Quaterniond q = heading_quat(deg2rad(deg));
    EXPECT_NEAR(rad2deg(wrap_pi(heading_of(q) - deg2rad(deg))), 0.0, 1e-9);
    EXPECT_TRUE(q.toRotationMatrix().isApprox(heading_rotation(deg2rad(deg)), 1e-12));
  }
  // Heading 90° points the forward axis east.
  EXPECT_TRUE((heading_quat(deg2rad(90.0)) * Eigen::Vector3d::UnitY()).isApprox(Eigen::Vector3d::UnitX(), 1e-12));
}

TEST(Conventions, HeadingErrorIsZeroForTheTrueField) {
  std::mt19937 rng(3);
  const Eigen::Vector3d field = earth_field(0.3, deg2rad(56.8));
  for (int i = 0; i < 20; ++i) {
    const Eigen::Quaterniond q = random_quat(rng);
    EXPECT_NEAR(heading_error<double>(q, q.conjugate() * field), 0.0, 1e-12);
  }
  const Eigen::Quaterniond q = random_quat(rng);
  const Eigen::Vector3d rotated = heading_quat(deg2rad(5.0)) * field;  // field 5° east of north
  EXPECT_NEAR(rad2deg(heading_error<double>(q, q.conjugate() * rotated)), 5.0, 1e-9);
}

TEST(Conventions, TiltCompensatedHeadingMatchesTheAttitude) {
  const Eigen::Vector3d field = earth_field(0.3, deg2rad(60.0));
  for (double h : {10.0, 100.0, 250.0}) {
    const Eigen::Quaterniond q = heading_quat(deg2rad(h)) * Eigen::Quaterniond(Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 0.5, 0).normalized()));
    const Eigen::Quaterniond level = align<double>(q.conjugate() * Eigen::Vector3d(0, 0, 9.81), 0.0);
    const double est = rad2deg(tilt_compensated_heading<double>(level, q.conjugate() * field));
    EXPECT_NEAR(rad2deg(wrap_pi(deg2rad(est) - rad2deg(0.0) - heading_of(q))), 0.0, 1e-9);
  }
}

TEST(Conventions, QuaternionExpLogRoundTrip) {
  for (const Eigen::Vector3d v : {Eigen::Vector3d(0.1, -0.2, 0.3), Eigen::Vector3d(1e-8, 0, 0), Eigen::Vector3d(2.5, 1.0, -0.3)})
    EXPECT_TRUE(quat_log<double>(quat_exp<double>(v)).isApprox(v, 1e-9) || v.norm() < 1e-7);
}

TEST(Distortion, SoftHardRoundTrip) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-0.2, 0.2);
  for (int i = 0; i < 20; ++i) {
    Eigen::Matrix3d k = Eigen::Matrix3d::Identity();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) k(r, c) += u(rng);
    const Eigen::Vector3d b(u(rng), u(rng), u(rng));
    bool ok = false;
    const Mat34<double> S = s_from_soft_hard<double>(k, b, &ok);
    ASSERT_TRUE(ok);
    EXPECT_TRUE(soft_iron_of<double>(S).isApprox(k, 1e-12));
    EXPECT_TRUE(hard_iron_of<double>(S).isApprox(b, 1e-12));
    const Eigen::Vector3d mb(0.1, 0.3, -0.4);
    EXPECT_TRUE(compensate<double>(S, distort<double>(k, b, mb)).isApprox(mb, 1e-12));
    EXPECT_TRUE(s_from_state<double>(s_to_state<double>(S)).isApprox(S));
  }
  bool ok = true;
  s_from_soft_hard<double>(Eigen::Matrix3d::Zero(), Eigen::Vector3d::Zero(), &ok);
  EXPECT_FALSE(ok);
}

TEST(Strapdown, ConstantRateIsIntegratedExactly) {
  const Eigen::Vector3d rate(0.3, -0.5, 1.1), bias(0.01, 0.02, -0.03);
  const Eigen::Quaterniond q0 = Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitX()));
  StrapdownState<double> s = strapdown_start<double>(0.0, q0, bias, rate + bias);
  const double dt = 0.01;
  for (int i = 1; i <= 1000; ++i) strapdown_step<double>(s, i * dt, rate + bias);
  const Eigen::Quaterniond expected = q0 * quat_exp<double>(rate * 10.0);
  EXPECT_LT(expected.angularDistance(s.q_b2t), 1e-9);
}

TEST(Strapdown, KnownRotationSequence) {
  // 90° about z, then 90° about x, each at a constant rate over 1 s, sampled at 200 Hz.
  StrapdownState<double> s = strapdown_start<double>(0.0, Eigen::Quaterniond::Identity(), Eigen::Vector3d::Zero(),
                                                     Eigen::Vector3d(0, 0, M_PI / 2));
  for (int i = 1; i <= 200; ++i) strapdown_step<double>(s, i / 200.0, Eigen::Vector3d(0, 0, M_PI / 2));
  s.last_rate = Eigen::Vector3d(M_PI / 2, 0, 0);
  for (int i = 1; i <= 200; ++i) strapdown_step<double>(s, 1 + i / 200.0, Eigen::Vector3d(M_PI / 2, 0, 0));
  const Eigen::Quaterniond expected = Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ())) *
                                      Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitX()));
  EXPECT_LT(expected.angularDistance(s.q_b2t), 1e-9);
}

// The attitude-only step is strapdown_step's attitude to the bit (a page draws it in place of the
// full step's), with repeated and backward times among the samples; G stays as it was.
TEST(Strapdown, AttitudeStepIsTheFullStepsAttitude) {
  const Eigen::Vector3d bias(0.01, -0.02, 0.005);
  StrapdownState<double> full = strapdown_start<double>(0.0, Eigen::Quaterniond::Identity(), bias, bias);
  StrapdownState<double> att = full;
  for (int i = 1; i <= 2000; ++i) {
    const double t = i % 97 == 0 ? (i - 2) * 0.005 : i * 0.005;  // a step back now and then
    const Eigen::Vector3d w(0.7 * std::sin(i * 0.01), 0.3 + 0.2 * std::cos(i * 0.013), -0.9 * std::sin(i * 0.007));
    strapdown_step<double>(full, t, w);
    strapdown_attitude_step<double>(att, t, w);
    ASSERT_EQ(full.q_b2t.coeffs(), att.q_b2t.coeffs()) << i;
    ASSERT_EQ(full.last_rate, att.last_rate) << i;
  }
  EXPECT_GT(full.bias_sensitivity.norm(), 1.0);
  EXPECT_EQ(att.bias_sensitivity, Eigen::Matrix3d::Zero());
}

TEST(Strapdown, BiasSensitivityPredictsTheAttitudeChange) {
  std::vector<Eigen::Vector3d> rates;
  for (int i = 0; i <= 3000; ++i) rates.emplace_back(0.2 * std::sin(i * 0.003), 0.1, 0.6 * std::cos(i * 0.002));
  auto run = [&](const Eigen::Vector3d& bias) {
    StrapdownState<double> s = strapdown_start<double>(0.0, Eigen::Quaterniond::Identity(), bias, rates[0]);
    for (size_t i = 1; i < rates.size(); ++i) strapdown_step<double>(s, i * 0.01, rates[i]);
    return s;
  };
  const StrapdownState<double> a = run(Eigen::Vector3d::Zero());
  const Eigen::Vector3d db(1e-4, -2e-4, 1.5e-4);
  const StrapdownState<double> b = run(db);
  // R(b + δb) ≈ Exp(−G δb) R(b): compare the nav-frame rotation between the two runs.
  const Eigen::Vector3d predicted = -a.bias_sensitivity * db;
  const Eigen::Vector3d actual = quat_log<double>(b.q_b2t * a.q_b2t.conjugate());
  EXPECT_LT((predicted - actual).norm(), 0.02 * actual.norm());
}

TEST(Strapdown, AlignmentFindsUpAndHeading) {
  const Eigen::Quaterniond q = heading_quat(deg2rad(40.0)) * Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 1, 0).normalized()));
  const Eigen::Vector3d f = q.conjugate() * Eigen::Vector3d(0, 0, 9.81);
  const Eigen::Quaterniond a = align<double>(f, deg2rad(40.0));
  EXPECT_TRUE((a * f).normalized().isApprox(Eigen::Vector3d::UnitZ(), 1e-12));
  EXPECT_NEAR(rad2deg(heading_of(a)), 40.0, 1e-9);
  // The same attitude as q once q is turned about the vertical to put its forward axis at 40°.
  EXPECT_LT(a.angularDistance(heading_quat(deg2rad(40.0) - heading_of(q)) * q), 1e-9);
}

TEST(Strapdown, StaticDetectorEndsAtMotion) {
  StaticDetectorParams<double> p;
  StaticDetectorState<double> s;
  int accepted = 0;
  for (int i = 0; i < 500; ++i) {
    const Eigen::Vector3d g = i < 300 ? Eigen::Vector3d(0.01, 0, 0) : Eigen::Vector3d(0.5, 0, 0);
    if (static_detector_step(s, p, i * 0.01, g, Eigen::Vector3d(0, 0, 9.8))) ++accepted;
  }
  EXPECT_EQ(accepted, 300);
  EXPECT_NEAR(static_duration(s), 2.99, 1e-9);
}

template <int N, typename F>
Eigen::Matrix<double, 3, N> numeric_jacobian(F f, const Eigen::Matrix<double, N, 1>& x) {
  Eigen::Matrix<double, 3, N> J;
  for (int i = 0; i < N; ++i) {
    const double h = 1e-6 * std::max(1.0, std::abs(x(i)));
    Eigen::Matrix<double, N, 1> xp = x, xm = x;
    xp(i) += h;
    xm(i) -= h;
    J.col(i) = (f(xp) - f(xm)) / (2 * h);
  }
  return J;
}

TEST(Ekf14, JacobianMatchesNumericDifferentiation) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-0.3, 0.3);
  for (int trial = 0; trial < 20; ++trial) {
    Ekf14Vector<double> x;
    for (int i = 0; i < 14; ++i) x(i) = u(rng);
    x.head<12>() += s_to_state<double>(identity_calibration<double>());
    x(kHeading0) = 3 * u(rng);
    x(kTanIncl) = 1.5 + u(rng);
    const Eigen::Matrix3d R = random_quat(rng).toRotationMatrix();
    const Eigen::Vector3d m(u(rng), u(rng), u(rng));
    Ekf14Jacobian<double> J;
    ekf14_measurement<double>(x, R, m, &J);
    const auto Jn = numeric_jacobian<14>([&](const Ekf14Vector<double>& xx) { return ekf14_measurement<double>(xx, R, m); }, x);
    EXPECT_LT((J - Jn).cwiseAbs().maxCoeff(), 1e-7) << "trial " << trial;
  }
}

namespace {

// The straightforward dense form of eqs. (19)–(22), in double: the yardstick of the core's update.
struct DenseUpdate {
  Ekf14Vector<double> x;
  Ekf14Matrix<double> P;
  double nis;
};
DenseUpdate dense_ekf14_update(const Ekf14Vector<double>& x, const Ekf14Matrix<double>& P, const Ekf14Jacobian<double>& H,
                               const Eigen::Vector3d& nu, double sigma) {
  const Eigen::Matrix<double, 14, 3> PHt = P * H.transpose();
  Eigen::Matrix3d S = H * PHt;
  S.diagonal().array() += sigma * sigma;
  const Eigen::Matrix3d Sinv = S.inverse();
  const Eigen::Matrix<double, 14, 3> K = PHt * Sinv;
  const Ekf14Matrix<double> Pk = P - K * PHt.transpose();
  return {x + K * nu, 0.5 * (Pk + Pk.transpose()), nu.dot(Sinv * nu)};
}

// Random states, covariances (condition ≈ 100, scales 1 to 1e-6), attitudes, samples and
// innovations: the core's structured update (covariance form in double, square root in float)
// against the dense update of the same inputs.
template <typename S> void expect_structured_update_equals_dense(double tol) {
  std::mt19937 rng(21);
  std::uniform_real_distribution<double> u(-0.3, 0.3);
  std::normal_distribution<double> g(0, 1);
  const double eps = std::numeric_limits<S>::epsilon();
  for (int trial = 0; trial < 60; ++trial) {
    const double scale = std::pow(10.0, -3.0 * (trial % 3));
    Ekf14State<S> s = ekf14_init<S>(Ekf14Params<S>{}, S(0), S(1));
    for (int i = 0; i < 14; ++i) s.x(i) = S(u(rng));
    s.x.template head<12>() += s_to_state<S>(identity_calibration<S>());
    s.x(kHeading0) = S(3 * u(rng));
    s.x(kTanIncl) = S(1.5 + u(rng));
    Ekf14Matrix<double> B;
    for (int i = 0; i < 196; ++i) B(i) = g(rng);
    const Ekf14Matrix<double> P = scale * (B * B.transpose() / 14.0 + 0.05 * Ekf14Matrix<double>::Identity());
    ASSERT_TRUE(ekf14_set_covariance<S>(s, P.cast<S>()));
    const Mat3<S> R = random_quat(rng).toRotationMatrix().cast<S>();
    const Vec3<S> m(S(u(rng)), S(u(rng)), S(u(rng)));
    const S sigma = S(std::sqrt(0.1 * scale) * (1 + u(rng)));
    const Vec3<S> nu = (sigma * Eigen::Vector3d(g(rng), g(rng), g(rng)).cast<S>()).eval();
    // The reference sees exactly what the core holds: its x, its P (= WᵀW in float), its inputs.
    const Ekf14Vector<double> x0 = s.x.template cast<double>();
    const Ekf14Matrix<double> P0 = ekf14_covariance(s).template cast<double>();
    const Ekf14Linearization<double> lin = ekf14_linearize<double>(x0, R.template cast<double>(), m.template cast<double>());
    const DenseUpdate ref = dense_ekf14_update(x0, P0, ekf14_jacobian(lin), nu.template cast<double>(), double(sigma));
    S nis = 0;
    ASSERT_EQ(ekf14_update<S>(s, ekf14_linearize<S>(s.x, R, m), nu, sigma, S(0), &nis), UpdateStatus::Updated);
    const Ekf14Matrix<double> P1 = ekf14_covariance(s).template cast<double>();
    const double dx_ref = (ref.x - x0).cwiseAbs().maxCoeff();
    EXPECT_LT((s.x.template cast<double>() - ref.x).cwiseAbs().maxCoeff(), tol * dx_ref + 4 * eps * 2) << "trial " << trial;
    EXPECT_LT((P1 - ref.P).cwiseAbs().maxCoeff(), tol * P0.cwiseAbs().maxCoeff()) << "trial " << trial;
    if constexpr (ekf14_covariance_form<S>()) EXPECT_EQ(P1, P1.transpose()) << "trial " << trial;
    EXPECT_NEAR(nis, ref.nis, tol * ref.nis + 1e-12) << "trial " << trial;
  }
}

}  // namespace

TEST(Ekf14, StructuredUpdateEqualsTheDenseUpdateDouble) { expect_structured_update_equals_dense<double>(1e-10); }
TEST(Ekf14, StructuredUpdateEqualsTheDenseUpdateFloat) { expect_structured_update_equals_dense<float>(1e-4); }

// Float carries a square root: through a long static start (P's eigenvalues spreading over many
// decades) and the turns it takes every sample and follows the double filter.
TEST(Ekf14, FloatSquareRootFormFollowsTheDoubleFilter) {
  Ekf14Params<double> p;
  p.horizontal_field = 0.3;
  Ekf14Params<float> pf;
  pf.horizontal_field = 0.3f;
  Ekf14State<double> s = ekf14_init<double>(p, 0.1, 0.9);
  Ekf14State<float> sf = ekf14_init<float>(pf, 0.1f, 0.9f);
  const Eigen::Vector3d field = earth_field(0.3, 0.99);
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0, 1e-3);
  for (int i = 0; i < 3000; ++i) {
    const double yaw = i < 1000 ? 0.0 : 2 * M_PI * (i % 400) / 400.0, tilt = i < 2000 ? 0.0 : 0.5;
    const Eigen::Quaterniond q = heading_quat(yaw) * Eigen::Quaterniond(Eigen::AngleAxisd(tilt, Eigen::Vector3d::UnitX()));
    const Eigen::Vector3d m = 1.1 * (q.conjugate() * field) + Eigen::Vector3d(0.05 + noise(rng), -0.02 + noise(rng), 0.04);
    ASSERT_EQ(ekf14_step<double>(s, p, q, m), UpdateStatus::Updated) << i;
    ASSERT_EQ(ekf14_step<float>(sf, pf, q.cast<float>(), m.cast<float>()), UpdateStatus::Updated) << i;
  }
  EXPECT_LT((sf.x.cast<double>() - s.x).cwiseAbs().maxCoeff(), 1e-3);
  const Ekf14Matrix<double> P = ekf14_covariance(s), Pf = ekf14_covariance(sf).cast<double>();
  EXPECT_LT((Pf - P).cwiseAbs().maxCoeff(), 1e-3 * P.cwiseAbs().maxCoeff());
  EXPECT_GT((symmetric_eigen<double, 14>(P).values(0)), 0.0);
}

TEST(Refine, JacobianMatchesNumericDifferentiation) {
  std::mt19937 rng(8);
  std::uniform_real_distribution<double> u(-0.3, 0.3);
  for (int trial = 0; trial < 20; ++trial) {
    RefineVector<double> p;
    for (int i = 0; i < kRefSize; ++i) p(i) = u(rng);
    p.head<12>() += s_to_state<double>(identity_calibration<double>());
    const Eigen::Matrix3d R = random_quat(rng).toRotationMatrix();
    Eigen::Matrix3d G;
    for (int i = 0; i < 9; ++i) G(i) = 10 * u(rng);
    const Eigen::Vector3d m(u(rng), u(rng), u(rng));
    const Eigen::Vector3d omega = 10 * Eigen::Vector3d(u(rng), u(rng), u(rng));  // rad/s
    p(kRefTimeOffset) = u(rng) / 3;                                              // s
    Mat3x6<double> Gs;  // the gyro correction's sensitivity (BiasCorrectionChain::g)
    for (int i = 0; i < 18; ++i) Gs(i) = 10 * u(rng);
    const double m0 = 0.3;
    // The bias columns are the derivative of the exact model R(δb) = Exp(−G δb)·R at δb = 0, the
    // gyro correction's of Exp(Gs·e)·R at e = 0; the time offset's, of R·Exp(−τω) at any τ.
    auto f = [&](const RefineVector<double>& pp) {
      RefineVector<double> q = pp;
      q.segment<3>(kRefGyroBias).setZero();
      q.segment<kRefGyroCorrection>(kRefGyroScale).setZero();
      const Eigen::Matrix3d Rb = quat_exp<double>(Gs * pp.segment<kRefGyroCorrection>(kRefGyroScale)).toRotationMatrix() *
                                 quat_exp<double>(-G * pp.segment<3>(kRefGyroBias)).toRotationMatrix() * R;
      return refine_residual<double>(q, m0, Rb, G, m, nullptr, omega, Gs);
    };
    RefineVector<double> p0 = p;
    p0.segment<3>(kRefGyroBias).setZero();
    p0.segment<kRefGyroCorrection>(kRefGyroScale).setZero();
    const auto Jn = numeric_jacobian<kRefSize>(f, p0);
    RefineJacobian<double> J0;
    refine_residual<double>(p0, m0, R, G, m, &J0, omega, Gs);
    EXPECT_LT((J0 - Jn).cwiseAbs().maxCoeff(), 1e-6) << "trial " << trial;
    EXPECT_GT(J0.col(kRefTimeOffset).norm(), 1e-3) << "trial " << trial;
    EXPECT_GT(J0.middleCols<kRefGyroCorrection>(kRefGyroScale).cwiseAbs().minCoeff(), 0.0) << "trial " << trial;
    // The rotated attitude is the one at t − τ: the field a body turning at ω would read then.
    const Eigen::Matrix3d R_then = R * quat_exp<double>(-p0(kRefTimeOffset) * omega).toRotationMatrix();
    RefineVector<double> no_offset = p0;
    no_offset(kRefTimeOffset) = 0;
    EXPECT_LT((refine_residual<double>(no_offset, m0, R_then, G, m) - refine_residual<double>(p0, m0, R, G, m, nullptr, omega))
                  .norm(),
              1e-12);
  }
}

TEST(Refine, StructuredNormalEquationsEqualTheDenseOnes) {
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> u(-0.3, 0.3);
  RefineVector<double> p;
  for (int i = 0; i < kRefSize; ++i) p(i) = u(rng);
  p.head<12>() += s_to_state<double>(identity_calibration<double>());
  const double m0 = 0.3;
  NormalEquations<double, kRefSize> dense;
  RefineNormalEquations<double> structured, scale_full, scale_skipped;  // the last two: δs's sensitivity only
  const RefineModel<double> model(p, m0);
  RefineVector<double> p_lin = p;  // the solver linearises at e = 0 (the chain applies e)
  p_lin.segment<kRefGyroCorrection>(kRefGyroScale).setZero();
  const RefineModel<double> at_zero(p_lin, m0);
  RefineModel<double> no_shape = at_zero;
  no_shape.gyro_shape = false;
  RefineJacobian<double> J;
  for (int k = 0; k < 200; ++k) {
    const Eigen::Matrix3d R = random_quat(rng).toRotationMatrix();
    Eigen::Matrix3d G;
    for (int i = 0; i < 9; ++i) G(i) = 10 * u(rng);
    const Eigen::Vector3d m(u(rng), u(rng), u(rng));
    const Eigen::Vector3d omega = 5 * Eigen::Vector3d(u(rng), u(rng), u(rng));
    const double w = 1 + u(rng);
    Mat3x6<double> Gs;
    for (int i = 0; i < 18; ++i) Gs(i) = 10 * u(rng);
    dense.add(J, refine_residual<double>(p, m0, R, G, m, &J, omega, Gs), w);
    structured.add(refine_linearize<double>(model, R, G, m, omega, Gs), w);
    Mat3x6<double> Gs_scale = Mat3x6<double>::Zero();
    Gs_scale.col(0) = Gs.col(0);
    scale_full.add(refine_linearize<double>(at_zero, R, G, m, omega, Gs_scale), w);
    scale_skipped.add(refine_linearize<double>(no_shape, R, G, m, omega, Gs), w);  // Gs's shape columns ignored
  }
  // Without the gyro's shape its columns are skipped: the sums are those of zero columns.
  EXPECT_LT((scale_full.information() - scale_skipped.information()).cwiseAbs().maxCoeff(),
            1e-12 * scale_full.information().cwiseAbs().maxCoeff());
  EXPECT_LT((scale_full.Jtr - scale_skipped.Jtr).cwiseAbs().maxCoeff(), 1e-12 * scale_full.Jtr.cwiseAbs().maxCoeff());
  dense.add_prior(kRefHeading0, 0.1, 0.2);
  structured.add_prior(kRefHeading0, 0.1, 0.2);
  const RefineMatrix<double> Hd = dense.information();
  EXPECT_LT((Hd - structured.information()).cwiseAbs().maxCoeff(), 1e-12 * Hd.cwiseAbs().maxCoeff());
  EXPECT_LT((dense.Jtr - structured.Jtr).cwiseAbs().maxCoeff(), 1e-12 * dense.Jtr.cwiseAbs().maxCoeff());
  EXPECT_NEAR(dense.cost, structured.cost, 1e-12 * dense.cost);
}

TEST(Refine, ClosedFormRecoversHeadingAndInclinationFromAnyStart) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  for (double heading_deg : {0.0, 95.0, 181.0, 300.0}) {
    for (double incl_deg : {0.0, 30.0, 70.0}) {
      Eigen::Matrix3d k = Eigen::Matrix3d::Identity();
      for (int i = 0; i < 9; ++i) k(i) += 0.1 * u(rng);
      const Eigen::Vector3d b(0.1 * u(rng), 0.1 * u(rng), 0.1 * u(rng));
      const Eigen::Vector3d field = earth_field(0.3, deg2rad(incl_deg));
      const Eigen::Matrix3d Rpsi = heading_rotation(deg2rad(heading_deg));
      GlobalInitAccumulator<double> acc;
      for (int i = 0; i < 400; ++i) {  // level turn then a turn tilted 30° about x
        const double yaw = 2 * M_PI * (i % 200) / 200.0, tilt = i < 200 ? 0.0 : 0.5;
        const Eigen::Matrix3d R_sd = heading_rotation(yaw) * Eigen::AngleAxisd(tilt, Eigen::Vector3d::UnitX()).toRotationMatrix();
        const Eigen::Matrix3d R_true = Rpsi * R_sd;
        acc.add(R_sd, distort<double>(k, b, R_true.transpose() * field));
      }
      const GlobalInitResult<double> gi = solve_global_init(acc, 0.3);
      ASSERT_TRUE(gi.ok);
      EXPECT_NEAR(rad2deg(wrap_pi(gi.heading0 - deg2rad(heading_deg))), 0.0, 1e-6);
      EXPECT_NEAR(rad2deg(std::atan(gi.tan_incl)), incl_deg, 1e-6);
      EXPECT_TRUE(gi.S.isApprox(s_from_soft_hard<double>(k, b), 1e-6));
    }
  }
}

TEST(Refine, ClosedFormRefusesLevelOnlyMotion) {
  GlobalInitAccumulator<double> acc;
  const Eigen::Vector3d field = earth_field(0.3, deg2rad(56.8));
  for (int i = 0; i < 400; ++i) {
    const Eigen::Matrix3d R = heading_rotation(2 * M_PI * i / 200.0);
    acc.add(R, R.transpose() * field + Eigen::Vector3d(0.05, 0.02, -0.1));
  }
  EXPECT_FALSE(solve_global_init(acc, 0.3).ok);
}

TEST(FloatBuild, FiltersRunInFloat) {
  Ekf14Params<float> p;
  p.horizontal_field = 0.3f;
  Ekf14State<float> s = ekf14_init<float>(p, 0.1f, 0.9f);
  Kf12Params<float> kp;
  kp.horizontal_field = 0.3f;
  kp.inclination = 0.99f;
  Kf12State<float> ks = kf12_init<float>(kp);
  const Eigen::Vector3f field_sd = kf12_field_in_strapdown_frame(kp);
  const Eigen::Vector3f field = earth_field(0.3f, 0.99f);
  for (int i = 0; i < 800; ++i) {
    const float yaw = 2 * kPi<float> * (i % 400) / 400.0f, tilt = i < 400 ? 0.0f : 0.5f;
    const Eigen::Quaternionf q = heading_quat(yaw) * Eigen::Quaternionf(Eigen::AngleAxisf(tilt, Eigen::Vector3f::UnitX()));
    const Eigen::Vector3f m = 1.1f * (q.conjugate() * field) + Eigen::Vector3f(0.05f, -0.02f, 0.04f);
    EXPECT_EQ(ekf14_step<float>(s, p, q, m), UpdateStatus::Updated);
    kf12_step<float>(ks, kp, field_sd, q, m);
  }
  const Eigen::Matrix<float, 3, 4> S = kf12_calibration(ks);
  EXPECT_NEAR(S(0, 1), 1 / 1.1f, 2e-3f);
  EXPECT_NEAR(ekf14_inclination(s), 0.99f, 0.02f);
  EXPECT_NEAR(s.x(kHeading0), 0.0f, 0.02f);
}

TEST(Kf12, SharedUpdateEqualsTheGeneral12StateUpdate) {
  Kf12Params<double> kp;
  kp.horizontal_field = 0.3;
  kp.inclination = 0.99;
  kp.heading0 = 0.4;
  kp.prior_sigma_offset = 0.5;
  Kf12State<double> shared = kf12_init<double>(kp);
  // The reference: eqs. (7)-(10) as the general 12-state update, P = L·Lᵀ.
  struct General {
    Eigen::Matrix<double, 12, 1> x;
    Eigen::Matrix<double, 12, 12> L;
  } general{shared.x, kf12_sqrt_covariance(shared)};
  auto general_step = [&](const Eigen::Vector3d& field_sd, const Eigen::Quaterniond& q, const Eigen::Vector3d& m) {
    const Eigen::Matrix<double, 3, 12> H = kf12_measurement_matrix(m);
    return kalman_update<double, 12>(general.x, general.L, H, q.conjugate() * field_sd - H * general.x, kp.measurement_sigma, 0.0);
  };
  const Eigen::Vector3d field_sd = kf12_field_in_strapdown_frame(kp);
  const Eigen::Vector3d field = heading_rotation(0.4).transpose() * earth_field(0.3, 0.99);
  std::mt19937 rng(4);
  std::normal_distribution<double> noise(0, 1e-3);
  for (int i = 0; i < 800; ++i) {
    const double yaw = 2 * M_PI * (i % 400) / 400.0, tilt = i < 400 ? 0.0 : 0.5;
    const Eigen::Quaterniond q = heading_quat(yaw) * Eigen::Quaterniond(Eigen::AngleAxisd(tilt, Eigen::Vector3d::UnitX()));
    const Eigen::Vector3d m = 1.1 * (q.conjugate() * field) + Eigen::Vector3d(0.05 + noise(rng), -0.02, 0.04);
    EXPECT_EQ(kf12_step<double>(shared, kp, field_sd, q, m), UpdateStatus::Updated);
    EXPECT_EQ(general_step(field_sd, q, m), UpdateStatus::Updated);
  }
  EXPECT_LT((shared.x - general.x).cwiseAbs().maxCoeff(), 1e-12);
  const Eigen::Matrix<double, 12, 12> Ps = covariance_of(kf12_sqrt_covariance(shared));
  const Eigen::Matrix<double, 12, 12> Pg = covariance_of(general.L);
  EXPECT_LT((Ps - Pg).cwiseAbs().maxCoeff(), 1e-12 * Pg.cwiseAbs().maxCoeff());
  // A non-finite sample is refused by both, the state unchanged.
  const Eigen::Vector3d bad(NAN, 0, 0);
  const Eigen::Matrix<double, 12, 1> before = shared.x;
  EXPECT_EQ(kf12_step<double>(shared, kp, field_sd, Eigen::Quaterniond::Identity(), bad), UpdateStatus::NonFiniteInput);
  EXPECT_EQ(general_step(field_sd, Eigen::Quaterniond::Identity(), bad), UpdateStatus::NonFiniteInput);
  EXPECT_EQ(shared.x, before);
}

// FRD body → NED, level and facing north, is the identity: forward is north (+y), right is east
// (+x), down is −z in the navigation frame; a yaw of +90° (east) points forward to +x.
TEST(Conventions, NedToNavigation) {
  const Eigen::Quaterniond level = ironcal::ned_to_navigation(Eigen::Quaterniond::Identity());
  EXPECT_TRUE((level * Eigen::Vector3d::UnitX()).isApprox(Eigen::Vector3d::UnitY(), 1e-12));
  EXPECT_TRUE((level * Eigen::Vector3d::UnitY()).isApprox(Eigen::Vector3d::UnitX(), 1e-12));
  EXPECT_TRUE((level * Eigen::Vector3d::UnitZ()).isApprox(-Eigen::Vector3d::UnitZ(), 1e-12));
  const Eigen::Quaterniond east(Eigen::AngleAxisd(ironcal::kPi<double> / 2, Eigen::Vector3d::UnitZ()));
  EXPECT_TRUE((ironcal::ned_to_navigation(east) * Eigen::Vector3d::UnitX()).isApprox(Eigen::Vector3d::UnitX(), 1e-12));
}
