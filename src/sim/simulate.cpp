#include "sim/simulate.hpp"

#include "io/json_matrix.hpp"
#include "ironcal/distortion.hpp"
#include "sim/flight.hpp"
#include "sim/ramp.hpp"
#include "util/errors.hpp"

#include <nlohmann/json.hpp>
#include <cmath>
#include <random>

namespace ironcal::app {
namespace {

struct Pose {
  Eigen::Quaterniond q;    // R_b2t
  Eigen::Vector3d rate;    // body angular rate, rad/s
};

/// R(t) = heading_rotation(ψ(t)) · R_axis(α(t)); ω_b = −ψ̇·R_axisᵀ e_z + α̇·e_axis.
Pose pose_at(const SimConfig& c, double t) {
  const double t1 = c.static_s, t2 = t1 + c.turn_s, t3 = t2 + c.tilt_s, t4 = t3 + c.turn_s;
  const double two_pi = 2 * M_PI, tilt = c.tilt_deg * M_PI / 180;
  double psi = c.heading0_deg * M_PI / 180, psi_rate = 0, alpha = 0, alpha_rate = 0;
  psi += two_pi * smooth_ramp((t - t1) / c.turn_s) + two_pi * smooth_ramp((t - t3) / c.turn_s);
  psi_rate = two_pi / c.turn_s * (smooth_ramp_rate((t - t1) / c.turn_s) + smooth_ramp_rate((t - t3) / c.turn_s));
  alpha = tilt * smooth_ramp((t - t2) / c.tilt_s);
  alpha_rate = tilt / c.tilt_s * smooth_ramp_rate((t - t2) / c.tilt_s);
  (void)t4;
  const Eigen::Vector3d axis = c.tilt_axis == TiltAxis::X ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  const Eigen::Quaterniond q_tilt(Eigen::AngleAxisd(alpha, axis));
  Pose p;
  p.q = heading_quat(psi) * q_tilt;
  p.rate = -psi_rate * (q_tilt.conjugate() * Eigen::Vector3d::UnitZ()) + alpha_rate * axis;
  return p;
}

/// What the sensors see at one instant, whichever the profile.
struct Motion {
  Eigen::Quaterniond q;             // R_b2t
  Eigen::Vector3d rate;             // body angular rate, rad/s
  Eigen::Vector3d specific_force;   // navigation frame, m/s²
  double current_a = 0;             // battery current, noise-free
  bool moving = true;
};

FlightParams flight_params(const SimConfig& c) {
  FlightParams f;
  f.heading0_rad = c.heading0_deg * M_PI / 180;
  f.idle_current_a = c.battery.idle_a;
  f.spin_current_a = c.battery.spin_a;
  f.hover_current_a = c.battery.hover_a;
  f.laps = c.flight_laps;
  return f;
}

Motion motion_at(const SimConfig& c, const FlightParams& f, double t) {
  if (c.profile == SimProfile::Flight) {
    const FlightState s = flight_at(f, t);
    return {s.q_b2t, s.rate_body, s.specific_force_nav, s.current_a, s.airborne};
  }
  const Pose p = pose_at(c, t);
  return {p.q, p.rate, Eigen::Vector3d(0, 0, kStandardGravity<double>), c.battery.idle_a, t >= c.static_s};
}

Eigen::Matrix3d draw_soft_iron(const SimConfig& c, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1, 1);
  Eigen::Matrix3d sym = Eigen::Matrix3d::Identity();
  for (int i = 0; i < 3; ++i) sym(i, i) += c.soft_scale_max * u(rng);
  for (int i = 0; i < 3; ++i)
    for (int j = i + 1; j < 3; ++j) sym(i, j) = sym(j, i) = c.soft_cross_max * u(rng);
  // Drawn in sequence (z, y, x): the order of a call's arguments is the compiler's choice, so draws
  // inside one argument list would make the log depend on it.
  const double axis_z = u(rng), axis_y = u(rng), axis_x = u(rng);
  Eigen::Vector3d axis(axis_x, axis_y, axis_z);
  if (axis.norm() < 1e-6) axis = Eigen::Vector3d::UnitZ();
  const double angle = c.misalignment_max_deg * M_PI / 180 * std::abs(u(rng));
  return Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix() * sym;
}

constexpr double kVibration = 2 * M_PI * 24.5;  ///< rad/s: a frame resonance just below 25 Hz

/// Whether sample i of a stream at `rate` is kept by a logger writing `kept` per second (the
/// samples nearest k / kept); unset `kept`: every one.
bool kept_at(const std::optional<double>& kept, long i, double rate) {
  if (!kept || i == 0) return true;
  return std::floor(i / rate * *kept + 1e-9) > std::floor((i - 1) / rate * *kept + 1e-9);
}

}  // namespace

double simulated_duration(const SimConfig& c) {
  return c.profile == SimProfile::Flight ? flight_duration(flight_params(c))
                                         : c.static_s + 2 * c.turn_s + c.tilt_s + c.end_static_s;
}

Log simulate(const SimConfig& c, SimTruth* truth_out) {
  if (!(c.rate_hz > 0) || !(c.turn_s > 0) || !(c.tilt_s > 0) || !(c.static_s >= 0))
    throw InputError("simulate: rate and durations must be positive");
  const bool flight = c.profile == SimProfile::Flight;
  const double battery_hz = c.battery.rate_hz.value_or(flight ? 10 : 0), gnss_hz = c.site.rate_hz.value_or(flight ? 5 : 0);
  if (!(std::abs(c.mag_delay_s) <= 1)) throw InputError("simulate: --mag-delay must be within ±1 s");
  if (!(battery_hz >= 0) || !(gnss_hz >= 0) || !c.current_coupling.allFinite())
    throw InputError("simulate: the battery and GNSS rates must not be negative, the coupling finite");
  if (c.mag_rate_hz && !(*c.mag_rate_hz > 0 && *c.mag_rate_hz <= c.rate_hz))
    throw InputError("simulate: --mag-rate must be positive and at most --rate");
  if (!(c.flight_laps >= 1 && c.flight_laps <= 1000)) throw InputError("simulate: --laps must be within 1 to 1000");
  if (c.imu_log_rate_hz && !(*c.imu_log_rate_hz > 0 && *c.imu_log_rate_hz <= c.rate_hz))
    throw InputError("simulate: --imu-rate must be positive and at most --rate");
  if (c.fc_attitude_hz && !(*c.fc_attitude_hz > 0 && *c.fc_attitude_hz <= c.rate_hz))
    throw InputError("simulate: --fc-attitude must be positive and at most --rate");
  std::mt19937_64 rng(c.seed);
  std::uniform_real_distribution<double> u(-1, 1);
  std::normal_distribution<double> gauss(0, 1);
  SimTruth truth;
  truth.config = c;
  const double incl = c.inclination_deg * M_PI / 180;
  const Eigen::Vector3d field = earth_field(c.horizontal_field, incl);
  truth.k = draw_soft_iron(c, rng);
  for (int i = 0; i < 3; ++i) truth.b(i) = c.hard_iron_max * field.norm() * u(rng);
  for (int i = 0; i < 3; ++i) truth.gyro_bias(i) = c.gyro_bias_max * u(rng);
  truth.S = s_from_soft_hard<double>(truth.k, truth.b);

  Log log;
  log.path = "simulated";
  log.field_units = "gauss";
  const FlightParams plan = flight_params(c);
  const double total = simulated_duration(c);
  const long n = static_cast<long>(std::floor(total * c.rate_hz)) + 1;
  log.imu.reserve(n);
  log.mag.reserve(n);
  log.truth.reserve(n);
  for (long i = 0; i < n; ++i) {
    const double t = i / c.rate_hz;
    const Motion p = motion_at(c, plan, t);
    ImuSample imu;
    imu.t = t;
    imu.line = static_cast<int>(i) + 2;
    for (int a = 0; a < 3; ++a) imu.gyro(a) = p.rate(a) + truth.gyro_bias(a) + c.gyro_noise * gauss(rng);
    if (c.gyro_vibration != 0) imu.gyro += c.gyro_vibration * Eigen::Vector3d(std::sin(kVibration * t), std::cos(kVibration * t), 0);
    imu.accel = p.q.conjugate() * p.specific_force;
    for (int a = 0; a < 3; ++a) imu.accel(a) += c.accel_noise * gauss(rng);
    MagSample mag;
    mag.t = t;
    mag.line = imu.line;
    const Eigen::Vector3d b_now = truth.b + c.current_coupling * p.current_a;
    const Eigen::Quaterniond q_measured = c.mag_delay_s != 0 ? motion_at(c, plan, t - c.mag_delay_s).q : p.q;
    mag.mag = distort<double>(truth.k, b_now, q_measured.conjugate() * field);
    for (int a = 0; a < 3; ++a) mag.mag(a) += c.mag_noise * gauss(rng);
    if (t >= c.magnet_from && t < c.magnet_to) mag.mag += c.magnet_b;
    TruthSample gt;
    gt.t = t;
    gt.line = imu.line;
    gt.q_b2t = p.q;
    gt.moving = p.moving;
    // The readings are drawn at every sample either way, so a slower stream keeps the others' noise.
    if (kept_at(c.imu_log_rate_hz, i, c.rate_hz)) log.imu.push_back(imu);
    if (kept_at(c.mag_rate_hz, i, c.rate_hz)) log.mag.push_back(mag);
    if (c.fc_attitude_hz && kept_at(c.fc_attitude_hz, i, c.rate_hz)) log.fc_attitude.push_back(gt);
    log.truth.push_back(gt);
  }
  log.data_rows = static_cast<int>(n);
  // The battery monitor draws from a generator of its own, so the sensors above stay what they
  // were before it existed.
  std::mt19937_64 monitor_rng(c.seed ^ 0x9E3779B97F4A7C15ull);
  if (battery_hz > 0)
    for (long j = 0; j <= static_cast<long>(std::floor(total * battery_hz)); ++j) {
      const double t = j / battery_hz;
      log.current.push_back({t, motion_at(c, plan, t).current_a + c.battery.noise_a * gauss(monitor_rng)});
    }
  if (gnss_hz > 0)
    for (long j = 0; j <= static_cast<long>(std::floor(total * gnss_hz)); ++j)
      log.position.push_back({j / gnss_hz, c.site.lat_deg * M_PI / 180, c.site.lon_deg * M_PI / 180, c.site.alt_m,
                              c.site.unix_s + j / gnss_hz});
  if (truth_out) *truth_out = truth;
  return log;
}

Eigen::Matrix<double, 3, 4> calibration_in_simulator_axes(const Eigen::Matrix<double, 3, 4>& S_log, const SimTruth& t) {
  const Eigen::Matrix3d& R = t.log_axes;
  if (R.isIdentity(0) && t.log_units_per_gauss == 1) return S_log;
  Eigen::Matrix<double, 3, 4> S;
  S.col(0) = R.transpose() * S_log.col(0) / t.log_units_per_gauss;
  S.rightCols<3>() = R.transpose() * S_log.rightCols<3>() * R;
  return S;
}

std::string truth_to_json(const SimTruth& t) {
  using nlohmann::json;
  const SimConfig& c = t.config;
  json j = {{"format", "ironcal.truth.v1"},
            {"S", matrix_json(t.S)},
            {"soft_iron", matrix_json(t.k)},
            {"hard_iron", {t.b(0), t.b(1), t.b(2)}},
            {"inclination_deg", c.inclination_deg},
            {"initial_heading_deg", c.heading0_deg},
            {"horizontal_field", c.horizontal_field},
            {"gyro_bias_rad_s", {t.gyro_bias(0), t.gyro_bias(1), t.gyro_bias(2)}},
            {"seed", c.seed},
            {"rate_hz", c.rate_hz},
            {"tilt_deg", c.tilt_deg},
            {"tilt_axis", c.tilt_axis == TiltAxis::X ? "x" : "y"},
            {"noise", {{"mag", c.mag_noise}, {"gyro_rad_s", c.gyro_noise}, {"accel_m_s2", c.accel_noise}}}};
  if (c.magnet_to > c.magnet_from)
    j["magnet"] = {{"from_s", c.magnet_from}, {"to_s", c.magnet_to}, {"hard_iron", {c.magnet_b(0), c.magnet_b(1), c.magnet_b(2)}}};
  j["profile"] = c.profile == SimProfile::Flight ? "flight" : "procedure";
  j["current_coupling_per_a"] = {c.current_coupling(0), c.current_coupling(1), c.current_coupling(2)};
  if (c.mag_delay_s != 0) j["mag_delay_s"] = c.mag_delay_s;
  if (c.mag_rate_hz) j["mag_rate_hz"] = *c.mag_rate_hz;
  if (c.imu_log_rate_hz) j["imu_log_rate_hz"] = *c.imu_log_rate_hz;
  if (c.profile == SimProfile::Flight && c.flight_laps != 1) j["flight_laps"] = c.flight_laps;
  if (!t.log_axes.isIdentity(0) || t.log_units_per_gauss != 1)
    j["log_frame"] = {{"axes_from_simulator", matrix_json(t.log_axes)}, {"units_per_gauss", t.log_units_per_gauss}};
  return j.dump(2) + "\n";
}

SimTruth truth_from_json(const std::string& text, const std::string& name) {
  using nlohmann::json;
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {
    throw InputError(name + ": not valid JSON (" + std::string(e.what()) + ")");
  }
  SimTruth t;
  try {
    if (!j.is_object() || !j.contains("soft_iron") || !j.contains("hard_iron"))
      throw InputError(name + ": not a truth file (needs \"soft_iron\", \"hard_iron\", \"inclination_deg\")");
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) t.k(r, c) = j.at("soft_iron").at(r).at(c).get<double>();
    for (int r = 0; r < 3; ++r) t.b(r) = j.at("hard_iron").at(r).get<double>();
    t.config.inclination_deg = j.at("inclination_deg").get<double>();
    t.config.heading0_deg = j.value("initial_heading_deg", 0.0);
    t.config.horizontal_field = j.value("horizontal_field", 1.0);
    t.config.mag_delay_s = j.value("mag_delay_s", 0.0);
    if (j.contains("current_coupling_per_a"))
      for (int r = 0; r < 3; ++r) t.config.current_coupling(r) = j.at("current_coupling_per_a").at(r).get<double>();
    if (j.contains("log_frame")) {
      const json& f = j.at("log_frame");
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) t.log_axes(r, c) = f.at("axes_from_simulator").at(r).at(c).get<double>();
      t.log_units_per_gauss = f.at("units_per_gauss").get<double>();
      if (!(t.log_units_per_gauss > 0) || !((t.log_axes.transpose() * t.log_axes - Eigen::Matrix3d::Identity()).norm() < 1e-9) ||
          !(t.log_axes.determinant() > 0))
        throw InputError(name + ": \"log_frame\" needs a rotation and a positive unit");
    }
  } catch (const json::exception& e) {
    throw InputError(name + ": bad truth field (" + std::string(e.what()) + ")");
  }
  bool ok = false;
  t.S = s_from_soft_hard<double>(t.k, t.b, &ok);
  if (!ok || !t.S.allFinite()) throw InputError(name + ": \"soft_iron\" is singular");
  t.gyro_bias.setZero();
  return t;
}

}  // namespace ironcal::app
