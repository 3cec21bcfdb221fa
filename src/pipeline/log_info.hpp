// `ironcal info`: what a log holds and what `calibrate` will make of it — each stream with its
// rate, span and gaps, the saturated gyro spans, the rests, the attitude pieces and their anchors,
// where the gyro bias comes from, and whether the gyro's axes agree with the accelerometer's.
#pragma once

#include "io/log.hpp"
#include "pipeline/attitude.hpp"
#include "pipeline/compass_agreement.hpp"
#include "pipeline/gyro_gravity.hpp"

#include <string>
#include <vector>

namespace ironcal::app {

struct StreamInfo {
  std::string name, units;
  long samples = 0;
  double from = 0, to = 0;  ///< s
  double rate_hz = 0;       ///< within the pieces between gaps (stream_rate)
  double max_gap_s = 0;     ///< longest step between consecutive samples
};

struct LogInfo {
  std::string path;
  std::vector<StreamInfo> streams;
  std::vector<TimeSpan> gyro_saturated;
  Alignment plan;                      ///< what calibrate integrates (empty when `refusal` is set)
  std::vector<std::string> notes;      ///< the reader's: what was read and how
  std::vector<std::string> warnings;   ///< the reader's and the plan's
  std::string refusal;                 ///< why calibrate would stop before the fit (exit 3), else empty
  std::string attitude_source = "gyro";  ///< what calibrate's default takes: "gyro" or "log" (attitude_choice.hpp)
  AxisCheck axes;
  GyroAxes axes_flag;  ///< the --gyro-axes that makes them agree, composed with the map given
  std::vector<CompassAgreement> compasses;  ///< the magnetometer read against each other instance
};

LogInfo describe_log(const Log& log, const AttitudeOptions& opt);
/// The text of `info`; `notes`: its notes too (--verbose).
std::string format_log_info(const LogInfo& info, bool notes = false);
std::string log_info_json(const LogInfo& info);

}  // namespace ironcal::app
