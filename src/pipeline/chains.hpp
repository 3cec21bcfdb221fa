// Several attitude chains in one calibration: each chain's strapdown attitude has its own
// heading, so before anything that reads the attitudes as one stream (the closed form, the motion
// checks, the change search, the paper's filters) the chains are turned onto the main one's.
#pragma once

#include "ironcal/refine.hpp"
#include "pipeline/attitude.hpp"

#include <vector>

namespace ironcal::app {

/// The chain with the most observations (0 when there is one).
int main_chain(const std::vector<Observation>& obs);
int chain_count(const std::vector<Observation>& obs);

/// The observations of chain c.
std::vector<Observation> chain_subset(const std::vector<Observation>& obs, int c);

/// Turns every other chain about the vertical by the heading that best maps its calibrated field
/// (the closed form's S and inclination, fitted on the main chain) onto the main chain's; returns
/// the angles (rad, 0 for the main chain).
std::vector<double> align_chain_headings(std::vector<Observation>& obs, const GlobalInitResult<double>& gi, int main);

}  // namespace ironcal::app
