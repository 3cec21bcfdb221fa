// The log's own calibration as a prior on S (docs/derivation.md "the log's calibration as a
// prior"): the correction the firmware applied to the compass read, written as the S it amounts
// to on the raw field the reader produced (the log's units and body axes).
#pragma once

#include "io/log.hpp"
#include "ironcal/refine.hpp"
#include "ironcal/refine_solver.hpp"
#include "pipeline/attitude.hpp"

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

namespace ironcal::app {

struct CalibrationPrior {
  std::string source;            ///< the parameters it came from, for the note and the JSON
  Eigen::Matrix<double, 3, 4> S; ///< up to its scale: S·[1, raw] is the firmware's corrected field
};

/// The calibration of the log's compass: ArduPilot COMPASS_OFS/DIA/ODI/SCALE of its state index
/// (AP_Compass_Backend::correct_field: mag = IRON·(SCALE·(raw + OFS)), so S = IRON·SCALE·[OFS | I]);
/// PX4 CAL_MAGn_* for vehicle_magnetometer (Magnetometer::Correct: R·(scale·(raw − offset)),
/// so S = R·scale·[−offset | I]). None for other logs and for a compass never calibrated
/// (offsets zero and iron the identity: the firmware's defaults).
std::optional<CalibrationPrior> calibration_prior(const Log& log);

/// The prior's σ per coefficient (docs/derivation.md): offsets as a share of the field, the
/// diagonal and off-diagonal of the matrix as shares of its scale.
constexpr double kPriorOffsetSigma = 0.05, kPriorDiagonalSigma = 0.03, kPriorOffDiagonalSigma = 0.05;

/// The prior in the refinement's terms, scaled so that its corrected field's mean magnitude is
/// the raw field's (the scale S takes with m0 = |raw|·cos θ), with the σ above.
RefinePriors<double> with_calibration_prior(RefinePriors<double> pr, const CalibrationPrior& prior,
                                            const std::vector<Observation>& obs);

/// The closed form's result from the prior alone, for a motion that leaves the closed form open:
/// S at the prior scaled to a unit horizontal field, with the heading and inclination that put its
/// mean corrected field on the model's (eq. 14); not ok when that field has no horizontal part.
GlobalInitResult<double> prior_start(const std::vector<Observation>& obs, const Eigen::Matrix<double, 3, 4>& S);

/// The names of S's 12 coefficients in s_to_state order (offset_x, k_xx, k_xy, k_xz, offset_y, ...).
const char* s_coefficient_name(int i);

}  // namespace ironcal::app
