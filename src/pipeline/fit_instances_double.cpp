// The sphere and ellipsoid solvers in double, compiled once for everything that links the
// application library (ironcal/ellipsoid_fit.hpp, IRONCAL_CORE_INSTANCES).
#include "ironcal/ellipsoid_fit.hpp"

namespace ironcal {

IRONCAL_FIT_INSTANCES(, double)

}  // namespace ironcal
