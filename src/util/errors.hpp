// The two failures every layer reports, mapped to the CLI's exit statuses (DESIGN.md).
#pragma once

#include <stdexcept>

namespace ironcal::app {

/// Bad usage or unreadable input: exit status 2. The message is one line naming the file,
/// line and column (or the flag) at fault.
struct InputError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// The data cannot support a calibration: exit status 3. The message says what motion is missing.
struct DegenerateData : std::runtime_error {
  using std::runtime_error::runtime_error;
};

}  // namespace ironcal::app
