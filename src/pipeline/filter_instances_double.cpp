// The filters and the refinement's sample-independent steps in double, compiled once for everything
// that links the application library (IRONCAL_CORE_INSTANCES in the core headers).
#include "ironcal/ekf14.hpp"
#include "ironcal/kf12.hpp"
#include "ironcal/refine_solver.hpp"

namespace ironcal {

IRONCAL_KF12_INSTANCES(, double)
IRONCAL_EKF14_INSTANCES(, double)
IRONCAL_REFINE_STEP_INSTANCES(, double)
IRONCAL_GLOBAL_INIT_INSTANCES(, double)
IRONCAL_REFINE_SOLVER_INSTANCES(, double)
IRONCAL_REFINE_DIAGNOSTIC_INSTANCES(, double)

}  // namespace ironcal
