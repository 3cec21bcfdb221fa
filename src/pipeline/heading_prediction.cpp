#include "pipeline/heading_prediction.hpp"

#include "ironcal/distortion.hpp"
#include "ironcal/strapdown.hpp"

#include <cmath>

namespace ironcal::app {

HeadingPrediction predict_heading_error(const CalibrationResult& r) {
  HeadingPrediction p;
  if (!r.S_covariance || !r.has_field) return p;
  const Eigen::Vector3d field = earth_field(r.horizontal_field, r.inclination);
  for (int t = 0; t < 3; ++t) {
    double sum_var = 0;
    const int points = 12;
    for (int i = 0; i < points; ++i) {
      const Eigen::Quaterniond q = heading_quat(2 * M_PI * i / points) *
                                   Eigen::Quaterniond(Eigen::AngleAxisd(deg2rad(p.tilt_deg[t]), Eigen::Vector3d::UnitX()));
      const Eigen::Matrix3d R = q.toRotationMatrix();
      const Eigen::Vector4d phi = regressor<double>(distort<double>(r.k, r.b, R.transpose() * field));
      const Eigen::Vector3d w = R * (r.S * phi);
      const Eigen::Vector3d daz = Eigen::Vector3d(w.y(), -w.x(), 0) / (w.x() * w.x() + w.y() * w.y());
      Eigen::Matrix<double, 12, 1> g;
      for (int row = 0; row < 3; ++row) g.segment<4>(4 * row) = daz.dot(R.col(row)) * phi;
      sum_var += g.dot(*r.S_covariance * g);
    }
    p.rms_deg[t] = rad2deg(std::sqrt(sum_var / points));
  }
  p.available = true;
  return p;
}

}  // namespace ironcal::app
