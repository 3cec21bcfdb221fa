// libFuzzer target for the calibration JSON reader (calibration_from_json, used by `apply` and
// `evaluate`). Any input must either load or throw InputError (exit status 2 in the CLI): another
// exception escapes to main() as "internal error" (exit 1), which is a bug; so are crashes and
// sanitizer reports.
#include "io/calibration_json.hpp"
#include "util/errors.hpp"

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const ironcal::app::CalibrationFile c = ironcal::app::calibration_from_json(text, "fuzz.json");
    if (!c.S.allFinite()) {
      std::fprintf(stderr, "accepted a calibration with a non-finite S\n");
      std::abort();
    }
  } catch (const ironcal::app::InputError&) {
  }
  return 0;
}
