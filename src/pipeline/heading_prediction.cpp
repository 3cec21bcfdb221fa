#include "pipeline/heading_prediction.hpp"

#include "ironcal/distortion.hpp"
#include "ironcal/strapdown.hpp"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

namespace ironcal::app {

namespace {

/// What a heading-test point gives a term: the attitude R_b2t, the raw regressor φ made by the
/// reference distortion, and the gradient of the azimuth of w = R·S·φ (nav frame) w.r.t. w.
struct TestPoint {
  Eigen::Matrix3d R;
  Eigen::Vector4d phi;
  Eigen::Vector3d w, daz;
};

/// The RMS over the 12 headings per tilt of √(variance(point)) (rad → deg).
template <class Variance>
HeadingPrediction over_test_points(const Eigen::Matrix<double, 3, 4>& S, double m0, double inclination, Variance variance,
                                   const Eigen::Vector3d& up_body = Eigen::Vector3d::UnitZ()) {
  HeadingPrediction p;
  bool ok = false;
  const Eigen::Matrix3d k = soft_iron_of<double>(S, &ok);
  if (!ok) return p;
  const Eigen::Vector3d b = hard_iron_of<double>(S);
  const Eigen::Vector3d field = earth_field(m0, inclination);
  // Level: the body's up on the navigation frame's (the identity for the paper's +z).
  const Eigen::Quaterniond level = Eigen::Quaterniond::FromTwoVectors(up_body, Eigen::Vector3d::UnitZ());
  for (int t = 0; t < 3; ++t) {
    double sum_var = 0;
    const int points = 12;
    for (int i = 0; i < points; ++i) {
      const Eigen::Quaterniond q = heading_quat(2 * M_PI * i / points) *
                                   Eigen::Quaterniond(Eigen::AngleAxisd(deg2rad(p.tilt_deg[t]), Eigen::Vector3d::UnitX())) * level;
      TestPoint tp;
      tp.R = q.toRotationMatrix();
      tp.phi = regressor<double>(distort<double>(k, b, tp.R.transpose() * field));
      tp.w = tp.R * (S * tp.phi);
      tp.daz = Eigen::Vector3d(tp.w.y(), -tp.w.x(), 0) / (tp.w.x() * tp.w.x() + tp.w.y() * tp.w.y());
      sum_var += variance(tp);
    }
    p.rms_deg[t] = rad2deg(std::sqrt(sum_var / points));
  }
  p.available = true;
  return p;
}

// Above this linear 1σ (at any tilt) the field's error is a large part of its horizontal
// component, where the heading is far from linear in S: the error is then propagated by draws.
constexpr double kLinearLimitDeg = 10;
constexpr int kDraws = 2000;

// A standard normal draw from a fully specified generator (std::normal_distribution's algorithm
// is the library's own), so the draws are the same, to rounding, on every platform.
class NormalDraws {
 public:
  double next() {
    if (have_spare_) return have_spare_ = false, spare_;
    const double u1 = (static_cast<double>(gen_() >> 11) + 1) * 0x1p-53, u2 = static_cast<double>(gen_() >> 11) * 0x1p-53;
    const double r = std::sqrt(-2 * std::log(u1));
    spare_ = r * std::sin(2 * M_PI * u2), have_spare_ = true;
    return r * std::cos(2 * M_PI * u2);
  }

 private:
  std::mt19937_64 gen_{20261225};
  double spare_ = 0;
  bool have_spare_ = false;
};

}  // namespace

HeadingPrediction drawn_heading_error(const Eigen::Matrix<double, 3, 4>& S, const Eigen::Matrix<double, 12, 12>& S_cov,
                                      double m0, double inclination, const Eigen::Vector3d& up_body) {
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 12, 12>> eig(S_cov);
  const Eigen::Matrix<double, 12, 12> root = eig.eigenvectors() * eig.eigenvalues().cwiseMax(0).cwiseSqrt().asDiagonal();
  std::vector<Eigen::Matrix<double, 3, 4>> draws(kDraws);
  NormalDraws normal;
  for (Eigen::Matrix<double, 3, 4>& d : draws) {
    Eigen::Matrix<double, 12, 1> z;
    for (int i = 0; i < 12; ++i) z[i] = normal.next();
    const Eigen::Matrix<double, 12, 1> dv = root * z;  // row-major S: entry (r, c) at 4r + c
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) d(r, c) = S(r, c) + dv[4 * r + c];
  }
  return over_test_points(
      S, m0, inclination,
      [&](const TestPoint& tp) {
        const double az = azimuth<double>(tp.w);
        double sum = 0;
        for (const Eigen::Matrix<double, 3, 4>& d : draws) {
          const double e = wrap_pi(azimuth<double>(tp.R * (d * tp.phi)) - az);
          sum += e * e;
        }
        return sum / kDraws;
      },
      up_body);
}

HeadingPrediction predict_heading_error(const Eigen::Matrix<double, 3, 4>& S, const Eigen::Matrix<double, 12, 12>& S_cov,
                                        double m0, double inclination, const Eigen::Vector3d& up_body) {
  HeadingPrediction linear = over_test_points(
      S, m0, inclination,
      [&](const TestPoint& tp) {
        Eigen::Matrix<double, 12, 1> g;
        for (int row = 0; row < 3; ++row) g.segment<4>(4 * row) = tp.daz.dot(tp.R.col(row)) * tp.phi;
        return g.dot(S_cov * g);
      },
      up_body);
  if (!linear.available || std::max({linear.rms_deg[0], linear.rms_deg[1], linear.rms_deg[2]}) <= kLinearLimitDeg)
    return linear;
  // Far from linear: the draws' RMS, never below the linear one (the draws can also saturate).
  const HeadingPrediction drawn = drawn_heading_error(S, S_cov, m0, inclination, up_body);
  for (int t = 0; t < 3; ++t) linear.rms_deg[t] = std::max(linear.rms_deg[t], drawn.rms_deg[t]);
  return linear;
}

HeadingPrediction predict_heading_error(const CalibrationResult& r) {
  if (!r.S_covariance || !r.has_field) return HeadingPrediction{};
  return predict_heading_error(r.S, *r.S_covariance, r.horizontal_field, r.inclination, r.prediction_up);
}

HeadingPrediction heading_difference(const Eigen::Matrix<double, 3, 4>& S, const Eigen::Matrix<double, 3, 4>& S_ref,
                                     double m0, double inclination) {
  return over_test_points(S_ref, m0, inclination, [&](const TestPoint& tp) {
    const double d = wrap_pi(azimuth<double>(tp.R * (S * tp.phi)) - azimuth<double>(tp.w));
    return d * d;
  });
}

HeadingPrediction current_heading_error(const Eigen::Matrix<double, 3, 4>& S, const Eigen::Vector3d& c,
                                        double amps_mean_square, double m0, double inclination) {
  const Eigen::Vector3d Kc = S.rightCols<3>() * c;
  return over_test_points(S, m0, inclination, [&](const TestPoint& tp) {
    const double d = tp.daz.dot(tp.R * Kc);
    return d * d * amps_mean_square;
  });
}

HeadingPrediction combine_rss(std::initializer_list<HeadingPrediction> terms) {
  HeadingPrediction out;
  double sum[3] = {0, 0, 0};
  for (const HeadingPrediction& t : terms) {
    if (!t.available) continue;
    out.available = true;
    for (int i = 0; i < 3; ++i) sum[i] += t.rms_deg[i] * t.rms_deg[i];
  }
  for (int i = 0; i < 3; ++i) out.rms_deg[i] = std::sqrt(sum[i]);
  return out;
}

}  // namespace ironcal::app
