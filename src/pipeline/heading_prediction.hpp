// The heading error a calibration's covariance predicts (docs/accuracy.md, "predicted error"):
// stored once in CalibrationResult::prediction by calibrate(), read by the reports.
#pragma once

#include "pipeline/calibrate.hpp"

namespace ironcal::app {

/// Propagates S's covariance to the heading at the 12 points of the heading test per tilt
/// (0/30/60°) at the estimated field. Not available without a covariance or a field.
HeadingPrediction predict_heading_error(const CalibrationResult& r);

}  // namespace ironcal::app
