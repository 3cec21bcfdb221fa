// Log CSV reader: one pass over the text, string_view cells, fast_float numbers, no per-cell
// allocation; and the writer. Option parsers and the checks of the samples are in log_checks.cpp.
#include "log_csv.hpp"

#include "io_util.hpp"

#include <fast_float/fast_float.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>

namespace ironcal::app {

namespace {

// Slots: the canonical columns, in the order of their bits in a row's `present` mask.
enum Slot { kT, kGx, kGy, kGz, kAx, kAy, kAz, kMx, kMy, kMz, kQw, kQx, kQy, kQz, kMoving, kSlots };
constexpr const char* kSlotNames[kSlots] = {"t",  "gx", "gy", "gz",    "ax",    "ay",    "az",    "mx",
                                            "my", "mz", "gt_qw", "gt_qx", "gt_qy", "gt_qz", "moving"};
constexpr unsigned kGyroBits = 0x7u << kGx, kAccelBits = 0x7u << kAx, kMagBits = 0x7u << kMx,
                   kQuatBits = 0xFu << kQw;
constexpr double kDegToRad = 3.14159265358979323846 / 180.0;
constexpr double kG = 9.80665;  // standard gravity, m/s² per g

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}
std::string_view unquote(std::string_view s) {
  if (s.size() >= 2 && s.front() == '"' && s.back() == '"') return trim(s.substr(1, s.size() - 2));
  return s;
}
std::string lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = (c >= 'A' && c <= 'Z') ? static_cast<char>(c - 'A' + 'a') : c;
  return out;
}
// Messages are one line: control bytes become '?', long text is cut.
std::string sanitize(std::string_view s, size_t max = 40) {
  std::string out;
  for (size_t i = 0; i < s.size() && i < max; ++i) {
    const auto c = static_cast<unsigned char>(s[i]);
    out += (c < 0x20 || c == 0x7F) ? '?' : s[i];
  }
  if (s.size() > max) out += "...";
  return out;
}
std::string quote(std::string_view s) { return "\"" + sanitize(s) + "\""; }
std::string fmt_num(double x) {
  char b[32];
  std::snprintf(b, sizeof b, "%.10g", x);
  return b;
}
std::string hex_byte(char c) {
  char b[8];
  std::snprintf(b, sizeof b, "0x%02X", static_cast<unsigned char>(c));
  return b;
}
std::string brief_list(const std::vector<std::string>& names) {
  std::string out;
  for (size_t i = 0; i < names.size() && i < 8; ++i) out += (i ? ", " : "") + quote(names[i]);
  if (names.size() > 8) out += ", ... " + std::to_string(names.size()) + " columns";
  return out;
}
std::string group_names(unsigned group) {
  std::string out;
  for (int s = 0; s < kSlots; ++s)
    if ((group >> s) & 1u) out += (out.empty() ? "" : ",") + std::string(kSlotNames[s]);
  return out;
}
// First byte that no text CSV contains (tab is fine); branch-free scan so it vectorises.
const char* find_control(const char* b, const char* e) {
  unsigned bad = 0;
  for (const char* c = b; c < e; ++c) {
    const auto u = static_cast<unsigned char>(*c);
    bad |= static_cast<unsigned>((u < 0x20 && u != '\t') | (u == 0x7F));
  }
  if (!bad) return nullptr;
  for (const char* c = b; c < e; ++c) {
    const auto u = static_cast<unsigned char>(*c);
    if ((u < 0x20 && u != '\t') || u == 0x7F) return c;
  }
  return nullptr;
}
bool looks_numeric(const std::string& s) {
  double x;
  const auto r = fast_float::from_chars(s.data(), s.data() + s.size(), x);
  return !s.empty() && r.ec == std::errc() && r.ptr == s.data() + s.size();
}
// Foreign headers: "Time (s)", "Gyroscope X (deg/s)", "accel_y", "Mag Z [uT]", ...
int alias_slot(const std::string& header) {
  std::string base = lower(header);
  const size_t paren = base.find_first_of("([");
  if (paren != std::string::npos) base = std::string(trim(base.substr(0, paren)));
  if (base == "time" || base == "timestamp") return kT;
  if (base.size() < 2) return -1;
  const char axis = base.back();
  if (axis < 'x' || axis > 'z') return -1;
  base.pop_back();
  while (!base.empty() && (base.back() == ' ' || base.back() == '_')) base.pop_back();
  const int a = axis - 'x';
  if (base == "gyroscope" || base == "gyro") return kGx + a;
  if (base == "accelerometer" || base == "accel" || base == "acc") return kAx + a;
  if (base == "magnetometer" || base == "mag") return kMx + a;
  return -1;
}
std::optional<GyroUnits> gyro_units_in(const std::string& header) {
  const std::string s = lower(header);
  if (s.find("deg/s") != std::string::npos || s.find("dps") != std::string::npos ||
      s.find("\xC2\xB0/s") != std::string::npos)
    return GyroUnits::DegPerSec;
  if (s.find("rad/s") != std::string::npos) return GyroUnits::RadPerSec;
  return std::nullopt;
}
std::optional<AccelUnits> accel_units_in(const std::string& header) {
  const std::string s = lower(header);
  if (s.find("(g)") != std::string::npos || s.find("[g]") != std::string::npos) return AccelUnits::G;
  if (s.find("m/s") != std::string::npos) return AccelUnits::MetersPerSec2;
  return std::nullopt;
}
bool header_time_not_seconds(const std::string& header) {
  const std::string s = lower(header);
  for (const char* u : {"(ms)", "[ms]", "(us)", "[us]", "(\xC2\xB5s)", "[\xC2\xB5s]", "(ns)"})
    if (s.find(u) != std::string::npos) return true;
  return false;
}

struct Header {
  std::vector<std::string> names;  // trimmed, unquoted
  std::vector<signed char> slot_of_col;
  std::array<int, kSlots> col_of_slot;
  size_t last_col = 0;  // cells after it are never looked at
};

// Splits a header line on commas outside double quotes.
std::vector<std::string> split_header(std::string_view line) {
  std::vector<std::string> out;
  std::string cell;
  bool quoted = false;
  for (size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (c == '"') {
      if (quoted && i + 1 < line.size() && line[i + 1] == '"') { cell += '"'; ++i; }
      else quoted = !quoted;
    } else if (c == ',' && !quoted) {
      out.push_back(std::string(trim(cell)));
      cell.clear();
    } else {
      cell += c;
    }
  }
  out.push_back(std::string(trim(cell)));
  return out;
}

[[noreturn]] void header_fail(const std::string& name, long line, const std::string& msg) {
  throw InputError(sanitize(name, 4096) + ":" + std::to_string(line) + ": " + msg);
}

Header resolve_header(std::string_view line, long line_no, const std::string& name,
                      const LogOptions& opt) {
  Header h;
  h.names = split_header(line);
  h.slot_of_col.assign(h.names.size(), -1);
  h.col_of_slot.fill(-1);
  const auto claim = [&](int slot, size_t col) {
    h.col_of_slot[slot] = static_cast<int>(col);
    h.slot_of_col[col] = static_cast<signed char>(slot);
  };
  // Finds the one unclaimed column whose name satisfies `match`; two candidates are ambiguous.
  const auto find = [&](int slot, auto match) {
    int found = -1;
    for (size_t c = 0; c < h.names.size(); ++c) {
      if (h.slot_of_col[c] >= 0 || !match(h.names[c])) continue;
      if (found >= 0)
        header_fail(name, line_no, "columns " + quote(h.names[found]) + " and " + quote(h.names[c]) +
                                       " both match " + kSlotNames[slot] + "; choose with --columns");
      found = static_cast<int>(c);
    }
    if (found >= 0) claim(slot, static_cast<size_t>(found));
  };
  for (int s = 0; s < kSlots; ++s) {  // explicit mapping first
    const auto it = opt.columns.find(kSlotNames[s]);
    if (it == opt.columns.end()) continue;
    find(s, [&](const std::string& n) { return n == it->second; });
    if (h.col_of_slot[s] < 0)
      header_fail(name, line_no, "--columns maps " + std::string(kSlotNames[s]) + " to " +
                                     quote(it->second) + ", which is not in the header");
  }
  for (int s = 0; s < kSlots; ++s)
    if (h.col_of_slot[s] < 0) find(s, [&](const std::string& n) { return n == kSlotNames[s]; });
  if (opt.columns.empty())
    for (int s = 0; s < kSlots; ++s)
      if (h.col_of_slot[s] < 0) find(s, [&](const std::string& n) { return alias_slot(n) == s; });

  if (!h.names.empty() && looks_numeric(h.names[0]))
    header_fail(name, line_no, "the first line holds numbers, not column names: the log needs a header row "
                               "(t,gx,gy,gz,ax,ay,az,mx,my,mz) or --columns");
  std::string missing;
  for (int s = 0; s <= kMz; ++s)
    if (h.col_of_slot[s] < 0) missing += (missing.empty() ? "" : ", ") + std::string(kSlotNames[s]);
  if (!missing.empty() && h.names.size() == 1 && h.names[0].find_first_of(";\t") != std::string::npos)
    header_fail(name, line_no, "the header has no commas: the log CSV is comma-separated, not ';' or tab");
  if (!missing.empty())
    header_fail(name, line_no, "missing column(s) " + missing + " (header: " + brief_list(h.names) +
                                   "); name them with --columns, e.g. --columns " +
                                   missing.substr(0, missing.find(',')) + "=\"...\"");
  int gt = 0;
  for (int s = kQw; s <= kQz; ++s) gt += h.col_of_slot[s] >= 0;
  if (gt != 0 && gt != 4)
    header_fail(name, line_no, "ground truth needs all four columns gt_qw, gt_qx, gt_qy, gt_qz");
  for (int s = 0; s < kSlots; ++s)
    if (h.col_of_slot[s] >= 0) h.last_col = std::max(h.last_col, static_cast<size_t>(h.col_of_slot[s]));
  return h;
}

// Units written in the header of a group's columns (nullopt: none); columns that disagree are an error.
template <class Units>
std::optional<Units> header_units(const Header& h, int first, const std::string& name, long line,
                                  std::optional<Units> (*units_in)(const std::string&)) {
  std::optional<Units> u;
  for (int s = first; s < first + 3; ++s) {
    const auto here = units_in(h.names[h.col_of_slot[s]]);
    if (here && u && *here != *u)
      header_fail(name, line, "the header gives different units for " + quote(h.names[h.col_of_slot[first]]) +
                                  " and " + quote(h.names[h.col_of_slot[s]]) + "; set them with a units flag");
    if (here) u = here;
  }
  return u;
}

Eigen::Vector3d apply_map(const AxisMap& m, const Eigen::Vector3d& raw) {
  return {m.sign[0] * raw[m.source[0]], m.sign[1] * raw[m.source[1]], m.sign[2] * raw[m.source[2]]};
}

}  // namespace

Log read_log(const std::string& path, const LogOptions& opt) {
  const InputFile file(path);
  return parse_log(file.text(), path, opt);
}

Log parse_log(std::string_view text, const std::string& name, const LogOptions& opt) {
  detail::validate_options(opt);
  const std::string fname = sanitize(name, 4096);  // for messages: one line whatever the path
  Log log;
  log.path = name;
  const char* p = text.data();
  const char* const end = p + text.size();
  const auto fail = [&](long line, std::string_view col, const std::string& msg) {
    const std::string where = fname + ":" + std::to_string(line);
    throw InputError(col.empty() ? where + ": " + msg : where + ":" + sanitize(col) + ": " + msg);
  };
  if (text.empty()) throw InputError(fname + ": empty file");
  if (text.size() >= 2 && ((text[0] == '\xFF' && text[1] == '\xFE') || (text[0] == '\xFE' && text[1] == '\xFF')))
    throw InputError(fname + ": the file is UTF-16 text, not a UTF-8 CSV; convert it to UTF-8");
  if (text.size() >= 3 && std::memcmp(p, "\xEF\xBB\xBF", 3) == 0) p += 3;
  // Old Mac files end lines with CR alone; everything else ends them with LF (CR stripped).
  const char eol = (std::memchr(p, '\n', end - p) == nullptr && std::memchr(p, '\r', end - p)) ? '\r' : '\n';

  Header h;
  bool have_header = false;
  long line_no = 0;
  double tscale = 1, gscale = 1, ascale = 1, prev_t = -std::numeric_limits<double>::infinity();
  Eigen::Vector3d last_accel = Eigen::Vector3d::Zero(), prev_mag = Eigen::Vector3d::Zero();
  bool have_accel = false, have_mag = false;
  long dropped = 0, held = 0, data_rows = 0, outside = 0;
  std::vector<detail::Reading> accel_readings;
  GyroUnits gyro_units = GyroUnits::RadPerSec;
  AccelUnits accel_units = AccelUnits::MetersPerSec2;
  double v[kSlots] = {};
  const auto line_int = [](long l) { return static_cast<int>(std::min<long>(l, 2147483647L)); };

  while (p < end) {
    const char* nl = static_cast<const char*>(std::memchr(p, eol, end - p));
    const char* lend = nl ? nl : end;
    const char* lbeg = p;
    p = nl ? nl + 1 : end;
    ++line_no;
    while (lend > lbeg && (lend[-1] == '\r' || lend[-1] == ' ' || lend[-1] == '\t')) --lend;
    if (const char* bad = find_control(lbeg, lend))
      fail(line_no, "", "the file is not a text CSV (control byte " + hex_byte(*bad) + " on this line)");
    // Blank, whitespace-only and comma-only lines carry nothing.
    const char* q = lbeg;
    while (q < lend && (*q == ' ' || *q == '\t' || *q == ',')) ++q;
    if (q == lend) continue;

    if (!have_header) {
      h = resolve_header(std::string_view(lbeg, lend - lbeg), line_no, name, opt);
      have_header = true;
      const auto gu = opt.gyro_units ? opt.gyro_units : header_units(h, kGx, name, line_no, &gyro_units_in);
      const auto au = opt.accel_units ? opt.accel_units : header_units(h, kAx, name, line_no, &accel_units_in);
      gyro_units = gu.value_or(GyroUnits::RadPerSec);
      accel_units = au.value_or(AccelUnits::MetersPerSec2);
      gscale = gyro_units == GyroUnits::DegPerSec ? kDegToRad : 1.0;
      ascale = (accel_units == AccelUnits::G ? kG : 1.0) * (opt.accel_sign == AccelSign::Gravity ? -1.0 : 1.0);
      tscale = opt.time_units == TimeUnits::Milliseconds ? 1e-3 : opt.time_units == TimeUnits::Microseconds ? 1e-6 : 1.0;
      if (opt.time_units == TimeUnits::Seconds && header_time_not_seconds(h.names[h.col_of_slot[kT]]))
        log.warnings.push_back(fname + ": the time column " + quote(h.names[h.col_of_slot[kT]]) +
                               " does not look like seconds; pass --time-units if it is not");
      log.has_moving_column = h.col_of_slot[kMoving] >= 0;
      continue;
    }

    // Cells: only those of mapped columns are parsed; `present` has one bit per slot.
    unsigned present = 0;
    size_t col = 0;
    for (const char* c = lbeg;; ++col) {
      const char* ce = c;
      while (ce < lend && *ce != ',') ++ce;
      const int slot = col < h.slot_of_col.size() ? h.slot_of_col[col] : -1;
      if (slot >= 0) {
        std::string_view cell = unquote(trim(std::string_view(c, ce - c)));
        if (!cell.empty()) {
          const char* b = cell.data();
          const char* e = b + cell.size();
          if (*b == '+' && e - b > 1 && b[1] != '-' && b[1] != '+') ++b;
          double x = 0;
          const auto r = fast_float::from_chars(b, e, x);
          if (r.ec != std::errc() || r.ptr != e) fail(line_no, h.names[col], "not a number: " + quote(cell));
          if (!std::isfinite(x)) fail(line_no, h.names[col], "not a finite number: " + quote(cell));
          // No sensor or clock reads 1e30; the bound also keeps unit scaling from overflowing to inf.
          if (std::abs(x) > 1e30) fail(line_no, h.names[col], "too large to be a reading: " + quote(cell));
          v[slot] = x;
          present |= 1u << slot;
        }
      }
      if (ce >= lend || col >= h.last_col) break;
      c = ce + 1;
    }
    if ((present & (kGyroBits | kAccelBits | kMagBits | kQuatBits)) == 0) continue;
    if (++data_rows == 1) {  // growing big vectors costs more than the parse: size from the first row
      const size_t rows = static_cast<size_t>(end - lbeg) / std::max<size_t>(p - lbeg, 40) + 16;
      reserve_huge(log.imu, rows);
      reserve_huge(log.mag, rows);
      reserve_huge(accel_readings, rows);
      if (h.col_of_slot[kQw] >= 0) reserve_huge(log.truth, rows);
    }
    const auto col_name = [&](int slot) -> const std::string& { return h.names[h.col_of_slot[slot]]; };
    for (const unsigned group : {kGyroBits, kAccelBits, kMagBits, kQuatBits}) {
      if ((present & group) == 0 || (present & group) == group) continue;
      int s = 0;
      while (!((group >> s) & 1u) || ((present >> s) & 1u)) ++s;
      fail(line_no, col_name(s), "empty cell in a partly filled group (" + group_names(group) + ")");
    }
    if (!(present & (1u << kT))) fail(line_no, col_name(kT), "empty time in a row with samples");
    const double t = v[kT] * tscale;
    if (t < prev_t)
      fail(line_no, col_name(kT), "time goes backwards (" + fmt_num(v[kT]) + " after " + fmt_num(prev_t / tscale) + ")");
    prev_t = t;
    const bool keep = t >= opt.from && t <= opt.to;
    outside += !keep;
    const int li = line_int(line_no);
    bool moving = true;
    if (present & (1u << kMoving)) {
      if (v[kMoving] != 0 && v[kMoving] != 1) fail(line_no, col_name(kMoving), "moving must be 0 or 1, not " + fmt_num(v[kMoving]));
      moving = v[kMoving] == 1;
    }
    if (present & kAccelBits) {
      last_accel = apply_map(opt.accel_axes, Eigen::Vector3d(v[kAx], v[kAy], v[kAz]) * ascale);
      have_accel = true;
      if (keep) accel_readings.push_back({last_accel, li});
    }
    if ((present & kGyroBits) && keep) {
      if (!have_accel) ++dropped;
      else log.imu.push_back({t, apply_map(opt.gyro_axes, Eigen::Vector3d(v[kGx], v[kGy], v[kGz]) * gscale), last_accel, li});
    }
    if (present & kMagBits) {
      const Eigen::Vector3d m(v[kMx], v[kMy], v[kMz]);
      const bool repeat = have_mag && m == prev_mag;
      prev_mag = m;
      have_mag = true;
      if (keep && repeat) ++held;
      else if (keep) log.mag.push_back({t, apply_map(opt.mag_axes, m), li});
    }
    if (present & kQuatBits) {
      const Eigen::Vector4d qv(v[kQw], v[kQx], v[kQy], v[kQz]);
      const double n = qv.norm();
      if (!(n > 0) || !std::isfinite(n)) fail(line_no, col_name(kQw), "ground-truth quaternion has zero norm");
      const double k = std::abs(n - 1) > 1e-12 ? 1 / n : 1;  // unit already: keep the bits (round trip)
      if (keep) log.truth.push_back({t, Eigen::Quaterniond(qv[0] * k, qv[1] * k, qv[2] * k, qv[3] * k), moving, li});
    }
  }

  if (!have_header) throw InputError(fname + ": no header row (the file has only blank lines)");
  if (data_rows == 0) throw InputError(fname + ": no data rows after the header");
  log.data_rows = line_int(data_rows);
  log.held_mag_rows = line_int(held);
  if (held > 0)
    log.warnings.push_back(fname + ": " + std::to_string(held) +
                           " magnetometer rows repeat the previous value (held by the logger) and are not new samples");
  if (dropped > 0)
    log.warnings.push_back(fname + ": " + std::to_string(dropped) +
                           " gyro rows before the first accelerometer reading were dropped");

  detail::CheckContext ctx{fname, gyro_units, accel_units, {}, opt.allow_saturation, outside > 0};
  const AxisMap* maps[3] = {&opt.gyro_axes, &opt.accel_axes, &opt.mag_axes};
  for (int g = 0; g < 3; ++g)
    for (int i = 0; i < 3; ++i) ctx.columns[3 * g + i] = h.names[h.col_of_slot[kGx + 3 * g + maps[g]->source[i]]];
  detail::check_log(log, accel_readings, ctx);
  return log;
}

namespace {
void put(std::string& out, double x) {
  char b[32];
  const auto r = std::to_chars(b, b + sizeof b, x);  // shortest form that reads back exactly
  out += ',';
  out.append(b, r.ptr);
}
}  // namespace

std::string format_log_csv(const Log& log) {
  const bool moving = log.has_moving_column, gt = moving || !log.truth.empty();
  std::string out = "t,gx,gy,gz,ax,ay,az,mx,my,mz";
  if (gt) out += ",gt_qw,gt_qx,gt_qy,gt_qz";
  if (moving) out += ",moving";
  out += '\n';
  out.reserve(out.size() + log.imu.size() * 140 + log.mag.size() * 60 + log.truth.size() * 60);
  size_t i = 0, j = 0, k = 0;
  constexpr double inf = std::numeric_limits<double>::infinity();
  // Merge the three time-ordered streams; a row takes at most one sample of each at its time.
  while (i < log.imu.size() || j < log.mag.size() || k < log.truth.size()) {
    const double ti = i < log.imu.size() ? log.imu[i].t : inf;
    const double tj = j < log.mag.size() ? log.mag[j].t : inf;
    const double tk = k < log.truth.size() ? log.truth[k].t : inf;
    const double t = std::min({ti, tj, tk});
    // !(x > t) rather than x == t, so that a NaN time cannot stall the merge.
    const bool use_i = i < log.imu.size() && !(ti > t), use_j = j < log.mag.size() && !(tj > t),
               use_k = k < log.truth.size() && !(tk > t);
    char b[32];
    out.append(b, std::to_chars(b, b + sizeof b, t).ptr);
    if (use_i) {
      for (int a = 0; a < 3; ++a) put(out, log.imu[i].gyro[a]);
      for (int a = 0; a < 3; ++a) put(out, log.imu[i].accel[a]);
      ++i;
    } else {
      out += ",,,,,,";
    }
    if (use_j) {
      for (int a = 0; a < 3; ++a) put(out, log.mag[j].mag[a]);
      ++j;
    } else {
      out += ",,,";
    }
    if (use_k) {
      const auto& q = log.truth[k].q_b2t;
      for (double c : {q.w(), q.x(), q.y(), q.z()}) put(out, c);
      if (moving) out += log.truth[k].moving ? ",1" : ",0";
      ++k;
    } else if (gt) {
      out += moving ? ",,,,," : ",,,,";
    }
    out += '\n';
  }
  return out;
}

}  // namespace ironcal::app
