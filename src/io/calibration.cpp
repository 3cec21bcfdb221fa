#include "io/calibration.hpp"

#include "util/errors.hpp"

namespace ironcal::app {

const char* to_string(Method m) {
  switch (m) {
    case Method::Refined: return "refined";
    case Method::Ekf14: return "ekf14";
    case Method::Kf12: return "kf12";
    case Method::Sphere: return "sphere";
    case Method::Ellipsoid: return "ellipsoid";
  }
  return "?";
}

Method parse_method(const std::string& name) {
  for (Method m : {Method::Refined, Method::Ekf14, Method::Kf12, Method::Sphere, Method::Ellipsoid})
    if (name == to_string(m)) return m;
  throw InputError("--method: unknown method \"" + name + "\" (refined, ekf14, kf12, sphere, ellipsoid)");
}

}  // namespace ironcal::app
