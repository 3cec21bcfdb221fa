// Two-way parallelism for the passes over a long log that split in halves.
#pragma once

#include <functional>

namespace ironcal::app {

/// Runs `here` on this thread and `there` (when set) on a second one if the machine has two
/// cores, else after `here`; returns when both are done and rethrows what either threw. Callers
/// split work by size alone, so the result never depends on which of the two ran it.
void run_in_parallel(const std::function<void()>& here, const std::function<void()>& there);

/// From this many samples two independent stages of one log are worth a second thread.
constexpr unsigned long kSideBySideSamples = 20000;

}  // namespace ironcal::app
