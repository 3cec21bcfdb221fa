// The attitude-independent baselines (sphere, ellipsoid) behind the pipeline's result type, and
// the covariance of their S from their own information.
#include "ironcal/ellipsoid_fit.hpp"
#include "ironcal/refine_solver.hpp"
#include "pipeline/calibrate_internal.hpp"
#include "util/errors.hpp"

#include <Eigen/Cholesky>
#include <functional>

namespace ironcal::app::detail {

namespace {

using Mat34d = Eigen::Matrix<double, 3, 4>;

/// A fit as its parameters p: the S they give and the magnitude F the samples should have.
struct FitModel {
  Eigen::VectorXd p;
  std::function<Mat34d(const Eigen::VectorXd&)> S_of;
  std::function<double(const Eigen::VectorXd&)> F_of;
};

/// The covariance of S from the fit's information (docs/derivation.md, "The honest prediction"):
/// the magnitude residual e_i = |S(p)·φ_i| − F(p) linearised in p, σ² its variance, inflated for
/// correlated residuals, mapped through dS/dp. Unset when the information is singular.
std::optional<Eigen::Matrix<double, 12, 12>> magnitude_fit_covariance(const std::vector<MagSample>& mag, const FitModel& m) {
  const int n = static_cast<int>(m.p.size());
  if (mag.size() < static_cast<size_t>(4 * n)) return std::nullopt;
  Eigen::MatrixXd dS(12, n);  // row-major vec(S), as s_to_state
  Eigen::VectorXd dF(n);
  const Mat34d S = m.S_of(m.p);
  for (int j = 0; j < n; ++j) {
    const double h = 1e-6 * std::max(1.0, std::abs(m.p(j)));
    Eigen::VectorXd a = m.p, b = m.p;
    a(j) += h;
    b(j) -= h;
    dS.col(j) = s_to_state<double>(Mat34d((m.S_of(a) - m.S_of(b)) / (2 * h)));
    dF(j) = (m.F_of(a) - m.F_of(b)) / (2 * h);
  }
  Eigen::MatrixXd info = Eigen::MatrixXd::Zero(n, n);
  std::vector<Eigen::Vector3d> e(mag.size(), Eigen::Vector3d::Zero());
  const double F = m.F_of(m.p);
  double ss = 0;
  for (size_t i = 0; i < mag.size(); ++i) {
    const Eigen::Vector4d phi = regressor<double>(mag[i].mag);
    const Eigen::Vector3d v = S * phi;
    const Eigen::Vector3d u = v.normalized();
    Eigen::Matrix<double, 1, 12> de_dS;
    for (int row = 0; row < 3; ++row) de_dS.segment<4>(4 * row) = u(row) * phi.transpose();
    const Eigen::RowVectorXd J = de_dS * dS - dF.transpose();
    info.noalias() += J.transpose() * J;
    e[i].x() = v.norm() - F;
    ss += e[i].x() * e[i].x();
  }
  const double sigma2 = ss / std::max(1.0, static_cast<double>(mag.size()) - n);
  const Eigen::LDLT<Eigen::MatrixXd> ldlt(info);
  if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 1e-12 * ldlt.vectorD().maxCoeff())) return std::nullopt;
  const std::vector<char> none(mag.size(), 0);
  const double inflation = refine_correlation_inflation<double>({e.data(), e.size()}, {none.data(), none.size()});
  const Eigen::MatrixXd cov_p = inflation * sigma2 * ldlt.solve(Eigen::MatrixXd::Identity(n, n));
  return Eigen::Matrix<double, 12, 12>(dS * cov_p * dS.transpose());
}

FitModel sphere_model(const SphereFitResult<double>& fit) {
  FitModel m;
  m.p.resize(4);
  m.p << fit.center, fit.radius;
  m.S_of = [](const Eigen::VectorXd& p) {
    Mat34d S = identity_calibration<double>();
    S.col(0) = -p.head<3>();
    return S;
  };
  m.F_of = [](const Eigen::VectorXd& p) { return p(3); };
  return m;
}

/// W symmetric (6) and the centre c (3); F is held at the target field.
FitModel ellipsoid_model(const EllipsoidFitResult<double>& fit) {
  FitModel m;
  const Eigen::Matrix3d W = fit.S.rightCols<3>();
  m.p.resize(9);
  m.p << W(0, 0), W(0, 1), W(0, 2), W(1, 1), W(1, 2), W(2, 2), fit.hard_iron;
  m.S_of = [](const Eigen::VectorXd& p) {
    Eigen::Matrix3d W;
    W << p(0), p(1), p(2), p(1), p(3), p(4), p(2), p(4), p(5);
    Mat34d S;
    S.col(0) = -W * p.tail<3>();
    S.rightCols<3>() = W;
    return S;
  };
  const double F = fit.field;
  m.F_of = [F](const Eigen::VectorXd&) { return F; };
  return m;
}

}  // namespace

CalibrationResult run_attitude_free_fit(const Log& log, Method method, const CalibrateOptions& opt) {
  CalibrationResult r;
  r.method = method;
  r.log_path = log.path;
  r.warnings = log.warnings;
  double norm_sum = 0;
  for (const MagSample& m : log.mag) norm_sum += m.mag.norm();
  const double field_norm = log.mag.empty() ? 1.0 : norm_sum / log.mag.size();
  if (method == Method::Sphere) {
    SphereFitAccumulator<double> acc;
    for (const MagSample& m : log.mag) acc.add(m.mag);
    const SphereFitResult<double> fit = solve_sphere(acc);
    if (fit.status != FitStatus::Ok) throw DegenerateData(log.path + ": sphere fit failed (" + to_string(fit.status) + "): rotate the device through many orientations");
    r.S = fit.S;
    r.S_covariance = magnitude_fit_covariance(log.mag, sphere_model(fit));
  } else {
    EllipsoidFitAccumulator<double> acc;
    for (const MagSample& m : log.mag) acc.add(m.mag);
    const EllipsoidFitResult<double> fit = solve_ellipsoid(acc, field_norm);
    if (fit.status != FitStatus::Ok) throw DegenerateData(log.path + ": ellipsoid fit failed (" + to_string(fit.status) + "): rotate the device through many orientations, tilted as well as level");
    r.S = fit.S;
    r.S_covariance = magnitude_fit_covariance(log.mag, ellipsoid_model(fit));
  }
  if (r.S_covariance) {
    Eigen::Matrix<double, 3, 4> sig;
    for (int i = 0; i < 12; ++i) sig(i / 4, i % 4) = std::sqrt((*r.S_covariance)(i, i));
    r.S_sigma = sig;
  }
  r.horizontal_field = opt.horizontal_field ? *opt.horizontal_field : field_norm;
  r.samples_used = static_cast<long>(log.mag.size());
  double ss = 0;
  for (const MagSample& m : log.mag) {
    const double e = compensate<double>(r.S, m.mag).norm() - field_norm;
    ss += e * e;
  }
  r.residual_rms = log.mag.empty() ? 0 : std::sqrt(ss / log.mag.size());
  fill_soft_hard(r);
  return r;
}

}  // namespace ironcal::app::detail
