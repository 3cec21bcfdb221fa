// `ironcal report`: one self-contained HTML page of a calibration — the samples on the sphere
// before and after, the field magnitude and dip over time, the heading against the gyros (and
// ground truth), the numbers with their 1-σ and the motion diagnosis — and the side-by-side page
// of `compare --html`. The chart library (uPlot, third_party/uplot) and the page's script are
// compiled in, the data embedded as JSON: the page opens offline and fetches nothing (docs/report.md).
#pragma once

#include "io/log.hpp"
#include "pipeline/calibrate.hpp"
#include "report/report_data.hpp"
#include "sim/quality.hpp"

#include <optional>
#include <string>
#include <vector>

namespace ironcal::app {

/// The page of one calibration. `log` as S expects it (field_for_calibration).
std::string html_report(const Log& log, const CalibrationResult& r, const ReportOptions& opt = {});

/// The page of a log that calibrate refused (DegenerateData `reason`, which says what to do): the
/// motion and the attitude coverage it reached, and the plots that need no calibration (raw field,
/// |m|, gyro rates, the gyro attitude). `log` as read.
std::string html_refused_report(const Log& log, const std::string& reason, const ReportOptions& opt = {});

/// A page and the calibration it shows, or why there is none.
struct LogReport {
  std::string html;
  CalibrationResult calibration;
  /// Non-empty when calibrate refused the log (its DegenerateData message): `html` is then the
  /// page of html_refused_report and `calibration` is empty.
  std::string refusal;
};

/// `ironcal report PATH`: the calibration calibrate_log gives (the same flags, the same result),
/// drawn on the whole log; `ropt.attitude` and `calibrated_on` are taken from `opt`. Where
/// calibrate_log refuses the log (DegenerateData) the page is html_refused_report's and `refusal`
/// says why; InputError (a log that cannot be read) as calibrate_log.
LogReport report_log(const std::string& path, const LogOptions& log_opt, const CalibrateOptions& opt, ReportOptions ropt = {});

/// `ironcal report PATH --cal CAL`: the calibration file at `cal_path` drawn on the log. Throws
/// InputError naming the file when it cannot be read or is not a calibration.
LogReport report_log_with_calibration(const std::string& path, const LogOptions& log_opt, const std::string& cal_path,
                                      const ReportOptions& ropt = {});

/// One column of the comparison: a method's calibration, or why it could not calibrate.
struct ComparedMethod {
  std::string name;
  std::optional<CalibrationResult> result;
  std::string error;
  LogQuality quality;
};

/// The page of `compare --html`: the methods side by side, with `favoured` (compare's verdict,
/// "method: reason"; empty for none) above them.
std::string html_compare(const Log& log, const std::vector<ComparedMethod>& methods, const std::string& favoured,
                         const ReportOptions& opt = {});

/// A calibration JSON (calibration_json.hpp) as the report shows it: S, k, b and, where the file
/// has them, ψ0, inclination, 1-σ, gyro bias, predicted error, rejected spans, changes of the
/// distortion and warnings. Throws InputError naming `name`, as calibration_from_json.
CalibrationResult result_from_calibration_json(const std::string& text, const std::string& name);

}  // namespace ironcal::app
