// Output safety: every file is written to a temporary sibling and renamed into place, so a
// failure never leaves a half-written output. "-" means standard output.
#pragma once

#include <stdexcept>
#include <string>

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

/// Writes `content` to `path` atomically (temporary file + rename), or to stdout for "-".
/// Refuses to overwrite any of `inputs` (throws InputError). Throws InputError on I/O failure.
void write_file_atomic(const std::string& path, const std::string& content,
                       std::initializer_list<std::string> inputs = {});

/// Reads a whole file; throws InputError naming it when it cannot be read.
std::string read_file(const std::string& path);

}  // namespace ironcal::app
