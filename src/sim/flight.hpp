// A multicopter flight for the simulator (`simulate --profile flight`), in the simulator's frames
// (navigation x east, y north, z up; body x right, y forward, z up: the paper's). On the ground with
// the motors stopped, then spinning; a climb, a hover with one level yaw turn, forward legs with
// coordinated turns (four full turns in all, banked 12–25°), a climb and a descent on two legs, a
// stop, a descent and the ground again.
//
// The vehicle flies nose first; its thrust axis (body z) points along a + g·ẑ + drag·v, so it
// banks in a turn (tan φ = v·ψ̇/g) and pitches forward against the drag at speed, and the
// accelerometer reads the specific force a + g·ẑ. Speed, heading and height change along raised-
// cosine ramps, so the attitude and the rates are continuous. The battery current follows the
// thrust as momentum theory has the power: I = I_hover·n^1.5·(w/2 + √((w/2)² + v_h²))/v_h, n the
// thrust over the weight, w the climb rate, v_h the hover's induced velocity.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <vector>

namespace ironcal::app {

struct FlightParams {
  double heading0_rad = 0;       ///< heading of the nose at the start
  double cruise_speed = 8;       ///< m/s on the legs
  double drag_per_s = 0.15;      ///< linear drag over mass, 1/s: 7° of pitch at 8 m/s
  double idle_current_a = 0.5;   ///< motors stopped
  double spin_current_a = 4;     ///< motors spinning on the ground
  double hover_current_a = 16;   ///< level hover
  double induced_velocity = 5;   ///< v_h, m/s: how much a climb costs
  int laps = 1;                  ///< the legs with their turns, flown this many times
};

struct FlightState {
  Eigen::Quaterniond q_b2t = Eigen::Quaterniond::Identity();
  Eigen::Vector3d rate_body = Eigen::Vector3d::Zero();           ///< rad/s
  Eigen::Vector3d specific_force_nav = Eigen::Vector3d::Zero();  ///< m/s², a + g·ẑ
  double current_a = 0;                                          ///< battery current, A
  bool airborne = false;
};

/// The flight's length, s.
double flight_duration(const FlightParams& p);
/// The vehicle at time t (s) from the start.
FlightState flight_at(const FlightParams& p, double t);

}  // namespace ironcal::app
