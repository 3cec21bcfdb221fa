// Validation around the log reader: the option strings (flags), and the parsed samples (enough of
// them, units that are physically plausible, no saturated axis). Parsing itself is log_csv.cpp.
#include "io/log_csv.hpp"
#include "io/text.hpp"
#include "util/errors.hpp"
#include "util/memory.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>

namespace ironcal::app {

namespace {

std::string trimmed(std::string_view s) { return std::string(trim_blanks(s)); }
// Quoted, one line, bounded: flag values may be anything.
std::string q(const std::string& s) {
  std::string out = "\"";
  for (size_t i = 0; i < s.size() && i < 60; ++i) out += static_cast<unsigned char>(s[i]) < 0x20 ? '?' : s[i];
  return out + (s.size() > 60 ? "...\"" : "\"");
}
std::string num(double x) {
  char b[32];
  std::snprintf(b, sizeof b, "%.4g", x);
  return b;
}
bool is_canonical(const std::string& k) {
  return std::find_if(std::begin(kLogColumns), std::end(kLogColumns), [&](const char* c) { return k == c; }) !=
         std::end(kLogColumns);
}

void check_axis_map(const AxisMap& m, const char* flag) {
  std::array<bool, 3> used{};
  for (int i = 0; i < 3; ++i) {
    const int s = m.source[i];
    if (s < 0 || s > 2 || used[s] || (m.sign[i] != 1 && m.sign[i] != -1))
      throw InputError(std::string(flag) + ": the axis map is not a signed permutation of x,y,z");
    used[s] = true;
  }
}

double median(std::vector<double>& v) {
  if (v.empty()) return 0;
  auto mid = v.begin() + static_cast<long>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

/// Whether median() of n values is above x, from the count of them at or below x: its element,
/// the (n/2)-th smallest (from 0), is above x when no more than n/2 values are at or below x.
bool median_above(size_t n, size_t at_or_below) { return at_or_below <= n / 2; }
/// Whether median() of n values is below x, from the count of them below x.
bool median_below(size_t n, size_t below) { return below > n / 2; }

/// The largest of a series and its longest run of consecutive samples at exactly that value
/// (the first longest), in one pass.
struct PinnedRun {
  double extreme = 0;
  size_t run = 0, start = 0, best = 0, best_start = 0;
  void add(double v, size_t k) {
    if (v > extreme) {
      extreme = v, run = 1, start = k, best = 1, best_start = k;
    } else if (v == extreme) {
      if (run++ == 0) start = k;
      if (run > best) best = run, best_start = start;
    } else {
      run = 0;
    }
  }
};


// stream_rate over the n times time_at(0 … n − 1), read in place.
template <class TimeAt> StreamRate stream_rate_of(size_t n, const TimeAt& time_at) {
  StreamRate r;
  // A gap is 10 median intervals, at least 1 s. Whether the median sets it is counted (x ↦ 10·x
  // is monotone in floating point too); only a slow stream's intervals are sorted for it.
  size_t steps = 0, short_steps = 0;
  for (size_t k = 1; k < n; ++k)
    if (time_at(k) > time_at(k - 1)) ++steps, short_steps += 10 * (time_at(k) - time_at(k - 1)) <= 1.0;
  if (steps == 0) return r;
  double gap = 1.0;
  if (median_above(steps, short_steps)) {
    std::vector<double> dt;
    reserve_huge(dt, steps, true);
    for (size_t k = 1; k < n; ++k)
      if (time_at(k) > time_at(k - 1)) dt.push_back(time_at(k) - time_at(k - 1));
    gap = std::max(10 * median(dt), 1.0);
  }
  double gap_time = 0;
  for (size_t k = 1; k < n; ++k)
    if (time_at(k) - time_at(k - 1) > gap) {
      r.gaps.push_back({time_at(k - 1), time_at(k)});
      gap_time += time_at(k) - time_at(k - 1);
    }
  const double span = time_at(n - 1) - time_at(0) - gap_time;
  r.hz = span > 0 ? double(n - 1 - r.gaps.size()) / span : 0;
  return r;
}
}  // namespace

AxisMap parse_axis_map(const std::string& spec, const std::string& flag) {
  const auto bad = [&] {
    return InputError(flag + ": bad axis map " + q(spec) + " (expected x, y and z once each, optionally signed, e.g. -y,x,z)");
  };
  AxisMap m;
  std::array<bool, 3> used{};
  size_t pos = 0;
  for (int i = 0; i < 3; ++i) {
    const size_t comma = spec.find(',', pos);
    if ((i < 2) != (comma != std::string::npos)) throw bad();
    std::string tok = lower_ascii(trimmed(spec.substr(pos, comma == std::string::npos ? std::string::npos : comma - pos)));
    pos = comma == std::string::npos ? spec.size() : comma + 1;
    double sign = 1;
    if (!tok.empty() && (tok[0] == '-' || tok[0] == '+')) {
      sign = tok[0] == '-' ? -1 : 1;
      tok = trimmed(tok.substr(1));
    }
    if (tok.size() != 1 || tok[0] < 'x' || tok[0] > 'z' || used[tok[0] - 'x']) throw bad();
    used[tok[0] - 'x'] = true;
    m.source[i] = tok[0] - 'x';
    m.sign[i] = sign;
  }
  return m;
}

std::map<std::string, std::string> parse_column_map(const std::string& spec) {
  std::map<std::string, std::string> out;
  const auto bad = [&](const std::string& why) { return InputError("--columns: " + why + " in " + q(spec)); };
  size_t i = 0;
  const size_t n = spec.size();
  const auto skip_ws = [&] { while (i < n && (spec[i] == ' ' || spec[i] == '\t')) ++i; };
  skip_ws();
  while (i < n) {
    const size_t eq = spec.find_first_of("=,", i);
    if (eq == std::string::npos || spec[eq] != '=') throw bad("expected NAME=HEADER");
    const std::string key = trimmed(spec.substr(i, eq - i));
    if (!is_canonical(key))
      throw bad("unknown column name " + q(key) + " (known: t, gx..gz, ax..az, mx..mz, gt_qw..gt_qz, moving)");
    i = eq + 1;
    skip_ws();
    std::string value;
    if (i < n && spec[i] == '"') {  // quoted: may hold commas; "" is a literal quote
      for (++i;; ++i) {
        if (i >= n) throw bad("unterminated quote");
        if (spec[i] == '"' && i + 1 < n && spec[i + 1] == '"') { value += '"'; ++i; }
        else if (spec[i] == '"') { ++i; break; }
        else value += spec[i];
      }
      skip_ws();
      if (i < n && spec[i] != ',') throw bad("expected ',' after the quoted header of " + key);
    } else {
      const size_t comma = std::min(spec.find(',', i), n);
      value = trimmed(spec.substr(i, comma - i));
      i = comma;
    }
    if (value.empty()) throw bad("empty header name for " + key);
    if (!out.emplace(key, value).second) throw bad(key + " given twice");
    if (i < n) ++i;  // the comma
    skip_ws();
  }
  return out;
}

GyroUnits parse_gyro_units(const std::string& s) {
  const std::string u = lower_ascii(trimmed(s));
  if (u == "rad/s" || u == "rad") return GyroUnits::RadPerSec;
  if (u == "deg/s" || u == "deg" || u == "dps") return GyroUnits::DegPerSec;
  throw InputError("--gyro-units: unknown unit " + q(s) + " (expected rad/s or deg/s)");
}
AccelUnits parse_accel_units(const std::string& s) {
  const std::string u = lower_ascii(trimmed(s));
  if (u == "m/s2" || u == "m/s^2" || u == "m/s\xC2\xB2" || u == "mps2") return AccelUnits::MetersPerSec2;
  if (u == "g") return AccelUnits::G;
  throw InputError("--accel-units: unknown unit " + q(s) + " (expected m/s2 or g)");
}
TimeUnits parse_time_units(const std::string& s) {
  const std::string u = lower_ascii(trimmed(s));
  if (u == "s" || u == "sec") return TimeUnits::Seconds;
  if (u == "ms") return TimeUnits::Milliseconds;
  if (u == "us" || u == "\xC2\xB5s") return TimeUnits::Microseconds;
  throw InputError("--time-units: unknown unit " + q(s) + " (expected s, ms or us)");
}
AccelSign parse_accel_sign(const std::string& s) {
  const std::string u = lower_ascii(trimmed(s));
  if (u == "specific-force" || u == "specific_force" || u == "specificforce") return AccelSign::SpecificForce;
  if (u == "gravity") return AccelSign::Gravity;
  throw InputError("--accel-sign: unknown value " + q(s) + " (expected specific-force or gravity)");
}

std::string parse_mag_units(const std::string& s) {
  const std::string u = lower_ascii(trimmed(s));
  if (u == "ut" || u == "\xC2\xB5t" || u == "microtesla") return "uT";
  if (u == "gauss" || u == "ga" || u == "g") return "gauss";
  if (u == "mgauss" || u == "mg" || u == "milligauss") return "mGauss";
  throw InputError("--mag-units: unknown unit " + q(s) + " (expected uT, gauss or mGauss)");
}

std::string resolve_mag_units(const std::string& flag, const std::string& from_log, const std::string& where) {
  if (flag.empty()) return from_log;
  const std::string f = parse_mag_units(flag);
  if (from_log != "log" && f != from_log)
    throw InputError(where + ": --mag-units " + f + " conflicts with the log's own unit, " + from_log +
                     "; leave the flag out or correct it");
  return f;
}

Eigen::Vector3d parse_forward(const std::string& spec) {
  const std::string t = trimmed(spec);
  const bool neg = !t.empty() && t[0] == '-';
  const std::string axis = lower_ascii((!t.empty() && (t[0] == '-' || t[0] == '+')) ? t.substr(1) : t);
  if (axis != "x" && axis != "y" && axis != "z")
    throw InputError("--forward: expected +x, -x, +y, -y, +z or -z, got " + q(spec));
  Eigen::Vector3d v = Eigen::Vector3d::Zero();
  v(axis[0] - 'x') = neg ? -1 : 1;
  return v;
}

std::string forward_to_string(const Eigen::Vector3d& v) {
  int i = 0;
  v.cwiseAbs().maxCoeff(&i);
  return std::string(v(i) < 0 ? "-" : "+") + char('x' + i);
}

std::string to_string(const AxisMap& m) {
  std::string out;
  for (int i = 0; i < 3; ++i) out += std::string(i ? "," : "") + (m.sign[i] < 0 ? "-" : "") + char('x' + m.source[i]);
  return out;
}

LogReading reading_of(const LogOptions& opt, GyroUnits g, AccelUnits a, const std::string& forward) {
  LogReading r;
  r.gyro_units = g == GyroUnits::DegPerSec ? "deg/s" : "rad/s";
  r.accel_units = a == AccelUnits::G ? "g" : "m/s2";
  r.time_units = opt.time_units == TimeUnits::Milliseconds ? "ms" : opt.time_units == TimeUnits::Microseconds ? "us" : "s";
  r.accel_sign = opt.accel_sign == AccelSign::Gravity ? "gravity" : "specific-force";
  r.gyro_axes = opt.gyro_axes;
  r.accel_axes = opt.accel_axes;
  r.mag_axes = opt.mag_axes;
  r.columns = opt.columns;
  r.forward = forward;
  return r;
}

void check_time_window(const std::optional<TimeWindow>& w) {
  if (w && !(w->from <= w->to))  // NaN included
    throw InputError("--from/--to: the time window is empty (from " + num(w->from) + " to " + num(w->to) + ")");
}

namespace detail {

void validate_options(const LogOptions& opt) {
  check_axis_map(opt.gyro_axes, "--gyro-axes");
  check_axis_map(opt.accel_axes, "--accel-axes");
  check_axis_map(opt.mag_axes, "--mag-axes");
  for (const auto& [k, v] : opt.columns)
    if (!is_canonical(k) || v.empty()) throw InputError("--columns: bad mapping " + q(k) + "=" + q(v));
  check_time_window(opt.window);
}

void check_log(Log& log, const std::vector<Reading>* readings, const CheckContext& ctx) {
  const auto accel_count = [&] { return readings ? readings->size() : log.imu.size(); };
  const auto accel_at = [&](size_t k) -> const Eigen::Vector3d& { return readings ? (*readings)[k].v : log.imu[k].accel; };
  const auto accel_line = [&](size_t k) { return readings ? (*readings)[k].line : log.imu[k].line; };
  const std::string& f = ctx.name;
  const std::string where = ctx.windowed ? " between --from and --to" : "";
  const bool attitude_only = log.imu.empty() && log.fc_attitude.size() >= 2;  // the log's attitude stands in
  if (log.imu.size() < 10 && !attitude_only)
    throw InputError(f + ": only " + std::to_string(log.imu.size()) + " IMU samples" + where +
                     " (rows with gyro and an accelerometer reading); need at least 10");
  if (log.mag.size() < 10)
    throw InputError(f + ": only " + std::to_string(log.mag.size()) + " distinct magnetometer samples" + where +
                     "; need at least 10");

  // Units: a median or peak rate no IMU produces means the log is in other units. The median is
  // judged by counting (median_above); it is sorted out only for the message.
  std::vector<double> buf;
  const auto median_of = [&buf](size_t n, const auto& value) {
    buf.clear();
    reserve_huge(buf, n, true);
    for (size_t k = 0; k < n; ++k) buf.push_back(value(k));
    return median(buf);
  };
  const auto gyro_norm = [&](size_t k) { return log.imu[k].gyro.norm(); };
  const auto accel_norm = [&](size_t k) { return accel_at(k).norm(); };
  if (ctx.gyro_units == GyroUnits::RadPerSec && !log.imu.empty()) {
    double gmax = 0;
    size_t at_most_20 = 0;
    for (size_t k = 0; k < log.imu.size(); ++k) {
      const double g = gyro_norm(k);
      gmax = std::max(gmax, g);
      at_most_20 += g <= 20;
    }
    if (median_above(log.imu.size(), at_most_20) || gmax > 40)
      throw InputError(f + ": gyro rates up to " + num(gmax) + " rad/s (median " + num(median_of(log.imu.size(), gyro_norm)) +
                       ") are not physical: is the log in deg/s? pass --gyro-units deg/s");
  }
  if (accel_count() > 0) {
    size_t at_most_half = 0, below_2 = 0, at_most_50 = 0;
    for (size_t k = 0; k < accel_count(); ++k) {
      const double a = accel_norm(k);
      at_most_half += a <= 0.5;
      below_2 += a < 2;
      at_most_50 += a <= 50;
    }
    const size_t n = accel_count();
    if (ctx.accel_units == AccelUnits::MetersPerSec2 && median_above(n, at_most_half) && median_below(n, below_2))
      throw InputError(f + ": the accelerometer's median magnitude is " + num(median_of(n, accel_norm)) +
                       " m/s2, about 1 if the log is in g: pass --accel-units g");
    if (ctx.accel_units == AccelUnits::G && median_above(n, at_most_50))
      throw InputError(f + ": the accelerometer's median magnitude is " + num(median_of(n, accel_norm)) +
                       " m/s2 after converting from g: is the log in m/s2? pass --accel-units m/s2");
  }

  // Saturation: a run of samples pinned at the axis's extreme, far above its typical value. One
  // pass per sensor finds each axis's extreme and its longest run there.
  const char* units[3] = {"rad/s", "m/s2", "(log units)"};
  std::array<PinnedRun, 9> pinned;
  for (int g = 0; g < 3; ++g) {
    const size_t n = g == 0 ? log.imu.size() : g == 1 ? accel_count() : log.mag.size();
    for (size_t k = 0; k < n; ++k) {
      const Eigen::Vector3d& v = g == 0 ? log.imu[k].gyro : g == 1 ? accel_at(k) : log.mag[k].mag;
      for (int i = 0; i < 3; ++i) pinned[3 * g + i].add(std::abs(v[i]), k);
    }
  }
  for (int axis = 0; axis < 9; ++axis) {
    const int g = axis / 3, i = axis % 3;
    const size_t n = g == 0 ? log.imu.size() : g == 1 ? accel_count() : log.mag.size();
    const auto val = [&](size_t k) {
      return std::abs(g == 0 ? log.imu[k].gyro[i] : g == 1 ? accel_at(k)[i] : log.mag[k].mag[i]);
    };
    const auto line = [&](size_t k) {
      return g == 0 ? log.imu[k].line : g == 1 ? accel_line(k) : log.mag[k].line;
    };
    const double vmax = pinned[axis].extreme;
    const size_t best = pinned[axis].best, best_start = pinned[axis].best_start;
    if (!(vmax > 0)) continue;
    if (best < 5) continue;
    const double med = median_of(n, val);
    if (vmax < 3 * med) continue;
    const std::string msg = f + ":" + std::to_string(line(best_start)) + ":" + ctx.columns[axis] + ": saturated: " +
                            std::to_string(best) + " consecutive samples at " + num(vmax) + " " + units[g] +
                            ", this axis's extreme (median " + num(med) + "); the sensor's range was exceeded";
    if (g == 0) {  // the attitude chains are cut across every pinned sample of the axis
      for (size_t k = 0; k < n; ++k) {
        if (val(k) != vmax) continue;
        const double t0 = k > 0 ? log.imu[k - 1].t : log.imu[k].t, t1 = k + 1 < n ? log.imu[k + 1].t : log.imu[k].t;
        if (!log.gyro_saturated.empty() && t0 <= log.gyro_saturated.back().to) log.gyro_saturated.back().to = t1;
        else log.gyro_saturated.push_back({t0, t1});
      }
      log.warnings.push_back(msg + ": the attitude is cut there and taken up again from gravity");
      continue;
    }
    if (!ctx.allow_saturation) throw InputError(msg + " (--allow-saturation loads it anyway)");
    log.warnings.push_back(msg);
  }
  // Spans of the three gyro axes in time order, overlapping ones merged.
  std::vector<TimeSpan>& spans = log.gyro_saturated;
  std::sort(spans.begin(), spans.end(), [](const TimeSpan& a, const TimeSpan& b) { return a.from < b.from; });
  size_t kept = 0;
  for (size_t k = 0; k < spans.size(); ++k) {
    if (kept > 0 && spans[k].from <= spans[kept - 1].to) spans[kept - 1].to = std::max(spans[kept - 1].to, spans[k].to);
    else spans[kept++] = spans[k];
  }
  spans.resize(kept);
}

namespace {

// A firmware log too short to calibrate is still a valid log: a diagnosis of its data (exit 3).
void refuse_too_few_samples(const Log& log, const std::string& fname, const LogOptions& opt) {
  const std::string where = opt.window ? " between --from and --to" : "";
  const std::string advice = log.slow_magnetometer.empty() ? ": record longer" : "; " + log.slow_magnetometer;
  const bool attitude_only = log.imu.empty() && log.fc_attitude.size() >= 2;
  if (log.imu.size() < 10 && !attitude_only)
    throw DegenerateData(fname + ": only " + std::to_string(log.imu.size()) + " IMU samples" + where +
                         " in the log; need at least 10" + advice);
  if (log.mag.size() < 10)
    throw DegenerateData(fname + ": only " + std::to_string(log.mag.size()) + " distinct magnetometer samples" + where +
                         " in the log; need at least 10" + advice);
}

void note_mag_rate(Log& log, const std::string& fname, const std::string& source, const LogOptions& opt,
                   const std::string& advice) {
  const std::optional<TimeWindow>& w = opt.check_window ? opt.check_window : opt.window;
  std::vector<double> t;  // the window's times; without a window they are read in place
  if (w)
    for (const MagSample& m : log.mag)
      if (w->contains(m.t)) t.push_back(m.t);
  const size_t n = w ? t.size() : log.mag.size();
  if (n < 2) return;  // refuse_too_few_samples reports it
  const auto time_at = [&](size_t k) { return w ? t[k] : log.mag[k].t; };
  const StreamRate r = stream_rate_of(n, time_at);
  const std::string within = w && (t.front() > log.mag.front().t || t.back() < log.mag.back().t) ? " between --from and --to" : "";
  std::string what = std::to_string(n) + " samples over " + format_number(time_at(n - 1) - time_at(0)) + " s";
  if (!r.gaps.empty()) {
    what += "; " + std::to_string(r.gaps.size()) + " gap(s) left out: ";
    for (size_t i = 0; i < r.gaps.size() && i < 5; ++i)
      what += (i ? ", " : "") + format_number(r.gaps[i].to - r.gaps[i].from) + " s at " + format_number(r.gaps[i].from) + " s";
    if (r.gaps.size() > 5) what += ", ...";
  }
  log.notes.push_back(fname + ": magnetometer rate" + within + ": " + format_number(r.hz) + " Hz (" + what + ")");
  if (r.hz >= kMinMagRateHz) return;
  const std::string rate = "the magnetometer (" + source + ") is logged at " + format_number(r.hz) + " Hz" + within + " (" +
                           what + "), below the " + format_number(kMinMagRateHz) + " Hz that follows a turn";
  log.slow_magnetometer = rate + advice;
  log.warnings.push_back(fname + ": " + rate + ": the calibration is judged by what these samples determine" + advice);
}

}  // namespace

void check_firmware_streams(Log& log, const std::string& fname, const std::string& source, const LogOptions& opt,
                            const std::string& advice) {
  note_mag_rate(log, fname, source, opt, advice);
  refuse_too_few_samples(log, fname, opt);
}

}  // namespace detail

StreamRate stream_rate(const std::vector<double>& t) {
  return stream_rate_of(t.size(), [&t](size_t k) { return t[k]; });
}

Log log_from_arrays(const SampleArrays& a, const std::string& name, bool allow_saturation) {
  const auto check_series = [&](const std::vector<double>& t, size_t n, const char* what) {
    if (t.size() != n)
      throw InputError(name + ": " + what + ": " + std::to_string(t.size()) + " times but " + std::to_string(n) + " samples");
    for (size_t k = 0; k < t.size(); ++k) {
      if (!std::isfinite(t[k])) throw InputError(name + ":" + std::to_string(k + 1) + ": " + what + ": time is not finite");
      if (k > 0 && t[k] < t[k - 1])
        throw InputError(name + ":" + std::to_string(k + 1) + ": " + what + ": time goes backwards (" + num(t[k]) +
                         " after " + num(t[k - 1]) + ")");
    }
  };
  const auto check_values = [&](const std::vector<Eigen::Vector3d>& v, const char* what) {
    for (size_t k = 0; k < v.size(); ++k)
      if (!v[k].allFinite()) throw InputError(name + ":" + std::to_string(k + 1) + ": " + what + ": value is not finite");
  };
  check_series(a.imu_t, a.gyro.size(), "gyro");
  check_series(a.imu_t, a.accel.size(), "accel");
  check_series(a.mag_t, a.mag.size(), "mag");
  check_series(a.current_t, a.current_amps.size(), "current");
  check_values(a.gyro, "gyro");
  check_values(a.accel, "accel");
  check_values(a.mag, "mag");
  for (size_t k = 0; k < a.current_amps.size(); ++k)
    if (!std::isfinite(a.current_amps[k]))
      throw InputError(name + ":" + std::to_string(k + 1) + ": current: value is not finite");
  if (a.field_units != "uT" && a.field_units != "gauss" && a.field_units != "mGauss" && a.field_units != "log")
    throw InputError(name + ": field_units: expected uT, gauss, mGauss or log, got " + q(a.field_units));
  Log log;
  log.path = name;
  log.source = "arrays";
  log.field_units = a.field_units;
  log.imu.resize(a.imu_t.size());
  for (size_t k = 0; k < a.imu_t.size(); ++k)
    log.imu[k] = ImuSample{a.imu_t[k], a.gyro[k], a.accel[k], static_cast<int>(k + 1)};
  log.mag.resize(a.mag_t.size());
  for (size_t k = 0; k < a.mag_t.size(); ++k) log.mag[k] = MagSample{a.mag_t[k], a.mag[k], static_cast<int>(k + 1)};
  for (size_t k = 0; k < a.current_t.size(); ++k) log.current.push_back({a.current_t[k], a.current_amps[k]});
  for (size_t k = 0; k < a.position.size(); ++k) {
    const PositionFix& f = a.position[k];
    if (!std::isfinite(f.t) || !std::isfinite(f.lat_rad) || !std::isfinite(f.lon_rad) || !std::isfinite(f.alt_m))
      throw InputError(name + ":" + std::to_string(k + 1) + ": position: t, latitude, longitude and altitude must be finite");
    if (std::abs(f.lat_rad) > M_PI / 2) throw InputError(name + ":" + std::to_string(k + 1) + ": position: latitude beyond ±90°");
  }
  log.position = a.position;
  log.data_rows = static_cast<int>(std::max(a.imu_t.size(), a.mag_t.size()));
  detail::CheckContext ctx{name, GyroUnits::RadPerSec, AccelUnits::MetersPerSec2,
                           {"gx", "gy", "gz", "ax", "ay", "az", "mx", "my", "mz"}, allow_saturation, false};
  detail::check_log(log, nullptr, ctx);
  return log;
}

}  // namespace ironcal::app
