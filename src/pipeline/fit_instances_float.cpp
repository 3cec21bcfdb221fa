// The sphere and ellipsoid solvers in float, compiled once for everything that links the
// application library (ironcal/ellipsoid_fit.hpp, IRONCAL_CORE_INSTANCES).
#include "ironcal/ellipsoid_fit.hpp"

namespace ironcal {

IRONCAL_FIT_INSTANCES(, float)

}  // namespace ironcal
