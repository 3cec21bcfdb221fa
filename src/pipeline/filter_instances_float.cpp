// The filters and the refinement's sample-independent steps in float (not the closed-form start and
// the diagnostics, which the application runs in double), compiled once for everything
// that links the application library (IRONCAL_CORE_INSTANCES in the core headers).
#include "ironcal/ekf14.hpp"
#include "ironcal/kf12.hpp"
#include "ironcal/refine_solver.hpp"

namespace ironcal {

IRONCAL_KF12_INSTANCES(, float)
IRONCAL_EKF14_INSTANCES(, float)
IRONCAL_REFINE_STEP_INSTANCES(, float)
IRONCAL_REFINE_SOLVER_INSTANCES(, float)

}  // namespace ironcal
