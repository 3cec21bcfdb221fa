#include "sim/flight.hpp"

#include "ironcal/conventions.hpp"
#include "sim/ramp.hpp"

#include <algorithm>
#include <cmath>

namespace ironcal::app {

namespace {

enum class Motors { Stopped, Spinning, Flying };

/// Speed, heading and height change by these over the segment, each along a smooth ramp.
struct Segment {
  double duration = 0;
  double d_speed = 0, d_heading = 0, d_height = 0;
  Motors motors = Motors::Flying;
};

Segment still(double s, Motors m) { return {s, 0, 0, 0, m}; }
Segment climb(double s, double height) { return {s, 0, 0, height, Motors::Flying}; }
Segment speed_to(double s, double d_speed) { return {s, d_speed, 0, 0, Motors::Flying}; }
// A coordinated turn whose bank peaks at `bank_deg`: the ramp's peak rate is twice its mean.
Segment turn(const FlightParams& p, double angle_deg, double bank_deg) {
  const double peak_rate = kStandardGravity<double> * std::tan(bank_deg * kPi<double> / 180) / p.cruise_speed;
  const double angle = angle_deg * kPi<double> / 180;
  return {2 * std::abs(angle) / peak_rate, 0, angle, 0, Motors::Flying};
}

std::vector<Segment> plan(const FlightParams& p) {
  const double v = p.cruise_speed;
  std::vector<Segment> s = {still(5, Motors::Stopped), still(3, Motors::Spinning), climb(6, 10), still(3, Motors::Flying),
                            {12, 0, 2 * kPi<double>, 0, Motors::Flying},  // a level yaw turn in the hover
                            speed_to(5, v)};
  const std::vector<Segment> legs = {still(6, Motors::Flying), turn(p, 360, 20), {6, 0, 0, 5, Motors::Flying},
                                     turn(p, -360, 25), still(6, Motors::Flying), turn(p, 180, 12),
                                     {6, 0, 0, -5, Motors::Flying}, turn(p, -180, 18)};
  for (int lap = 0; lap < p.laps; ++lap) s.insert(s.end(), legs.begin(), legs.end());
  const std::vector<Segment> landing = {speed_to(5, -v), still(3, Motors::Flying), climb(10, -10),
                                        still(2, Motors::Spinning), still(3, Motors::Stopped)};
  s.insert(s.end(), landing.begin(), landing.end());
  return s;
}

struct Kinematics {
  Eigen::Vector3d velocity, accel;  // navigation frame
  double heading = 0;
  Motors motors = Motors::Stopped;
};

Kinematics kinematics_at(const FlightParams& p, double t) {
  const std::vector<Segment> segments = plan(p);
  double t0 = 0, speed = 0, heading = p.heading0_rad;
  size_t k = 0;
  for (; k + 1 < segments.size() && t >= t0 + segments[k].duration; ++k) {
    t0 += segments[k].duration;
    speed += segments[k].d_speed;
    heading += segments[k].d_heading;
  }
  const Segment& s = segments[k];
  const double u = std::clamp((t - t0) / s.duration, 0.0, 1.0), T = s.duration;
  const double v = speed + s.d_speed * smooth_ramp(u), v_rate = s.d_speed / T * smooth_ramp_rate(u);
  const double psi = heading + s.d_heading * smooth_ramp(u), psi_rate = s.d_heading / T * smooth_ramp_rate(u);
  const double w = s.d_height / T * smooth_ramp_rate(u), w_rate = s.d_height / (T * T) * smooth_ramp_accel(u);
  const Eigen::Vector3d forward(std::sin(psi), std::cos(psi), 0), right(std::cos(psi), -std::sin(psi), 0);
  Kinematics out;
  out.velocity = v * forward + w * Eigen::Vector3d::UnitZ();
  out.accel = v_rate * forward + v * psi_rate * right + w_rate * Eigen::Vector3d::UnitZ();
  out.heading = psi;
  out.motors = s.motors;
  return out;
}

// Body z along the thrust, body y (forward) towards the heading.
Eigen::Matrix3d attitude_of(const Eigen::Vector3d& thrust, double heading) {
  const Eigen::Vector3d z = thrust.normalized(), h(std::sin(heading), std::cos(heading), 0);
  const Eigen::Vector3d y = (h - h.dot(z) * z).normalized();
  Eigen::Matrix3d R;
  R << y.cross(z), y, z;
  return R;
}

Eigen::Vector3d thrust_of(const FlightParams& p, const Kinematics& k) {
  if (k.motors != Motors::Flying) return Eigen::Vector3d::UnitZ() * kStandardGravity<double>;
  return k.accel + kStandardGravity<double> * Eigen::Vector3d::UnitZ() + p.drag_per_s * k.velocity;
}

Eigen::Matrix3d attitude_at(const FlightParams& p, double t) {
  const Kinematics k = kinematics_at(p, t);
  return attitude_of(thrust_of(p, k), k.heading);
}

}  // namespace

double flight_duration(const FlightParams& p) {
  double total = 0;
  for (const Segment& s : plan(p)) total += s.duration;
  return total;
}

FlightState flight_at(const FlightParams& p, double t) {
  const Kinematics k = kinematics_at(p, t);
  const Eigen::Vector3d thrust = thrust_of(p, k);
  const Eigen::Matrix3d R = attitude_of(thrust, k.heading);
  // ω_b from Rᵀ·Ṙ, Ṙ by a central difference (its error, ~h², is far below any gyro's noise).
  constexpr double h = 1e-4;
  const Eigen::Matrix3d W = R.transpose() * (attitude_at(p, t + h) - attitude_at(p, t - h)) / (2 * h);
  FlightState s;
  s.q_b2t = Eigen::Quaterniond(R).normalized();
  s.rate_body = 0.5 * Eigen::Vector3d(W(2, 1) - W(1, 2), W(0, 2) - W(2, 0), W(1, 0) - W(0, 1));
  s.specific_force_nav = k.motors == Motors::Flying
                             ? Eigen::Vector3d(k.accel + kStandardGravity<double> * Eigen::Vector3d::UnitZ())
                             : Eigen::Vector3d(0, 0, kStandardGravity<double>);
  s.airborne = k.motors == Motors::Flying;
  const double load = thrust.norm() / kStandardGravity<double>, w = k.velocity.z(), vh = p.induced_velocity;
  switch (k.motors) {
    case Motors::Stopped: s.current_a = p.idle_current_a; break;
    case Motors::Spinning: s.current_a = p.spin_current_a; break;
    case Motors::Flying:
      s.current_a = std::max(p.spin_current_a, p.hover_current_a * std::pow(load, 1.5) *
                                                   (w / 2 + std::sqrt(w * w / 4 + vh * vh)) / vh);
      break;
  }
  return s;
}

}  // namespace ironcal::app
