// Human and JSON reports of the commands: calibration summary, predicted accuracy, heading test,
// ground-truth evaluation, and the calibrated log that `apply` writes.
#pragma once

#include "pipeline/calibrate.hpp"
#include "pipeline/heading_prediction.hpp"
#include "sim/evaluate.hpp"

#include <string>

namespace ironcal::app {

std::string format_summary(const CalibrationResult& r);

/// {"predicted_heading_error_deg": {...}} (CalibrationResult::prediction) for calibration_to_json's extra fields.
std::string prediction_json(const CalibrationResult& r);

std::string format_heading_test(const HeadingTest& before, const HeadingTest& after, const std::string& method);
std::string heading_test_json(const HeadingTest& before, const HeadingTest& after);
std::string format_ground_truth(const GroundTruthEvaluation& g, const std::string& method);
std::string ground_truth_json(const GroundTruthEvaluation& g);

/// One row per magnetometer sample: t, raw field, calibrated field, tilt-compensated heading
/// (roll and pitch from the nearest accelerometer sample; forward axis `forward_body`).
std::string apply_to_log_csv(const Eigen::Matrix<double, 3, 4>& S, const Log& log, const Eigen::Vector3d& forward_body);

}  // namespace ironcal::app
