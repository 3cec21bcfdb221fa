// A distortion that changes mid-log (a magnet attached, later removed): detection and the
// segments between the changes. Model: m = K·φ + b_segment, one soft iron K shared by all
// segments and one hard iron b per segment, with φ the unit Earth field in body axes from the
// strapdown attitude and the closed-form heading/inclination (fitted on the samples it fits
// best, so that a blend of two hard irons does not bias it). Linear least squares per row of S,
// so the cost of any split comes in O(1) from prefix sums over a time grid; binary segmentation
// with physical thresholds (docs/logs.md, "A distortion that changes").
#pragma once

#include "io/calibration.hpp"
#include "pipeline/attitude.hpp"

#include <Eigen/Core>
#include <string>
#include <vector>

namespace ironcal::app {

struct SegmentOptions {
  double grid_s = 0.5;             ///< candidate change points every grid_s
  double min_segment_s = 5;        ///< a split leaves at least this much on each side
  double margin_s = 3;             ///< left out on each side of a change (a magnet takes ~3 s to attach)
  double min_jump_fraction = 0.1;  ///< |b1 − b2| at least this × the Earth field magnitude ...
  double min_jump_fraction_at_rest = 0.5;  ///< ... up to this when a side is at rest (its b takes the attitude error) ...
  double min_jump_sigmas = 5;      ///< ... and this × the per-axis residual RMS at the grid's scale
  int max_changes = 8;
};

/// Detects changes of the hard iron in `obs` (time order). `attitudes`, when given, replaces
/// each observation's q_b2t (the same stream re-expressed for another gyro bias).
SegmentDetection detect_distortion_changes(const std::vector<Observation>& obs, const SegmentOptions& opt = {},
                                           const std::vector<Eigen::Quaterniond>* attitudes = nullptr);

/// "0.0–36.5 s (b = [...]), ..." for messages.
std::string describe_segments(const SegmentDetection& d);

/// The --from/--to of segment i (its margins left out), e.g. "--from 39.5 --to 92.0".
std::string window_flags(const SegmentDetection& d, int i, const SegmentOptions& opt = {});

}  // namespace ironcal::app
