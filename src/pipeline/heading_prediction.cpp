#include "pipeline/heading_prediction.hpp"

#include "ironcal/distortion.hpp"
#include "ironcal/strapdown.hpp"

#include <cmath>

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

}  // namespace

HeadingPrediction predict_heading_error(const Eigen::Matrix<double, 3, 4>& S, const Eigen::Matrix<double, 12, 12>& S_cov,
                                        double m0, double inclination, const Eigen::Vector3d& up_body) {
  return over_test_points(
      S, m0, inclination,
      [&](const TestPoint& tp) {
        Eigen::Matrix<double, 12, 1> g;
        for (int row = 0; row < 3; ++row) g.segment<4>(4 * row) = tp.daz.dot(tp.R.col(row)) * tp.phi;
        return g.dot(S_cov * g);
      },
      up_body);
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
