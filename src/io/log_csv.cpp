// Log CSV reader: one pass over the text (two parts on two threads for long logs), string_view
// cells, fast_float numbers, no per-cell allocation. Option parsers and the checks of the
// samples are in log_checks.cpp, the writer in log_csv_write.cpp.
#include "io/log_csv.hpp"

#include "io/dataflash.hpp"
#include "io/files.hpp"
#include "io/text.hpp"
#include "io/ulog.hpp"
#include "ironcal/conventions.hpp"
#include "util/errors.hpp"
#include "util/memory.hpp"
#include "util/parallel.hpp"

#include <fast_float/fast_float.h>

#ifdef __SSE2__
#include <emmintrin.h>
#endif

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>

namespace ironcal::app {

namespace {

// Slots: the canonical columns, in the order of their bits in a row's `present` mask.
enum Slot { kT, kGx, kGy, kGz, kAx, kAy, kAz, kMx, kMy, kMz, kQw, kQx, kQy, kQz, kMoving,
            kCurrent, kLat, kLon, kAlt, kUtc, kFw, kFx, kFy, kFz, kSlots };
constexpr const char* const* kSlotNames = kLogColumns;
static_assert(std::size(kLogColumns) == kSlots, "one slot per column of the log CSV");
constexpr unsigned kGyroBits = 0x7u << kGx, kAccelBits = 0x7u << kAx, kMagBits = 0x7u << kMx,
                   kQuatBits = 0xFu << kQw, kCurrentBits = 1u << kCurrent, kFixBits = 0x7u << kLat,
                   kFcBits = 0xFu << kFw;
// A row carries a sample of one of these groups or nothing.
constexpr unsigned kSampleBits = kGyroBits | kAccelBits | kMagBits | kQuatBits | kCurrentBits | kFixBits | kFcBits;
constexpr double kDegToRad = 3.14159265358979323846 / 180.0;
constexpr double kG = kStandardGravity<double>;  // m/s² per g

std::string_view unquote(std::string_view s) {
  if (s.size() >= 2 && s.front() == '"' && s.back() == '"') return trim_blanks(s.substr(1, s.size() - 2));
  return s;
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
// The first byte at or after p that a text line may not hold (a control byte other than tab, or
// DEL), end if none: the end-of-line byte is one, so one pass finds both a line's end and any
// byte it may not hold (16 bytes at a time where SSE2 is there).
const char* first_control(const char* p, const char* end) {
#ifdef __SSE2__
  const __m128i tab = _mm_set1_epi8('\t'), del = _mm_set1_epi8(0x7F), top = _mm_set1_epi8(0x1F);
  for (; end - p >= 16; p += 16) {
    const __m128i v = _mm_loadu_si128(reinterpret_cast<const __m128i*>(p));
    const __m128i control = _mm_cmpeq_epi8(_mm_min_epu8(v, top), v);  // v <= 0x1F, unsigned
    const __m128i bad = _mm_or_si128(_mm_andnot_si128(_mm_cmpeq_epi8(v, tab), control), _mm_cmpeq_epi8(v, del));
    if (const int m = _mm_movemask_epi8(bad)) return p + __builtin_ctz(static_cast<unsigned>(m));
  }
#endif
  for (; p < end; ++p) {
    const auto u = static_cast<unsigned char>(*p);
    if ((u < 0x20 && u != '\t') || u == 0x7F) return p;
  }
  return end;
}
// The first byte in [b, e) that no text CSV contains (tab is fine), or null.
const char* find_control(const char* b, const char* e) {
  const char* c = first_control(b, e);
  return c == e ? nullptr : c;
}
bool looks_numeric(const std::string& s) {
  double x;
  const auto r = fast_float::from_chars(s.data(), s.data() + s.size(), x);
  return !s.empty() && r.ec == std::errc() && r.ptr == s.data() + s.size();
}
// "mx (uT)" -> "mx": the name before a unit in parentheses or brackets, as written.
std::string without_unit(const std::string& header) {
  const size_t paren = header.find_first_of("([");
  return paren == std::string::npos || paren == 0 ? "" : std::string(trim_blanks(std::string_view(header).substr(0, paren)));
}
// Foreign headers: "Time (s)", "Gyroscope X (deg/s)", "accel_y", "Mag Z [uT]", ...
int alias_slot(const std::string& header) {
  std::string base = lower_ascii(header);
  const size_t paren = base.find_first_of("([");
  if (paren != std::string::npos) base = std::string(trim_blanks(base.substr(0, paren)));
  if (base == "time" || base == "timestamp" || base == "t") return kT;
  for (int s = kCurrent; s < kSlots; ++s)  // "current (A)", "lat (deg)", ...: the written form
    if (base == kLogColumns[s]) return s;
  if (base.size() < 2) return -1;
  const char axis = base.back();
  if (axis < 'x' || axis > 'z') return -1;
  base.pop_back();
  while (!base.empty() && (base.back() == ' ' || base.back() == '_')) base.pop_back();
  const int a = axis - 'x';
  // "g", "a", "m": the canonical names with a unit, "mx (uT)" (DESIGN.md "Log CSV").
  if (base == "gyroscope" || base == "gyro" || base == "g") return kGx + a;
  if (base == "accelerometer" || base == "accel" || base == "acc" || base == "a") return kAx + a;
  if (base == "magnetometer" || base == "mag" || base == "m") return kMx + a;
  return -1;
}
std::optional<GyroUnits> gyro_units_in(const std::string& header) {
  const std::string s = lower_ascii(header);
  if (s.find("deg/s") != std::string::npos || s.find("dps") != std::string::npos ||
      s.find("\xC2\xB0/s") != std::string::npos)
    return GyroUnits::DegPerSec;
  if (s.find("rad/s") != std::string::npos) return GyroUnits::RadPerSec;
  return std::nullopt;
}
std::optional<AccelUnits> accel_units_in(const std::string& header) {
  const std::string s = lower_ascii(header);
  if (s.find("(g)") != std::string::npos || s.find("[g]") != std::string::npos) return AccelUnits::G;
  if (s.find("m/s") != std::string::npos) return AccelUnits::MetersPerSec2;
  return std::nullopt;
}
bool header_time_not_seconds(const std::string& header) {
  const std::string s = lower_ascii(header);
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
      out.push_back(std::string(trim_blanks(cell)));
      cell.clear();
    } else {
      cell += c;
    }
  }
  out.push_back(std::string(trim_blanks(cell)));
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
  for (int s = 0; s < kSlots; ++s)  // the canonical name and its unit, "mx (uT)", as convert writes it
    if (h.col_of_slot[s] < 0) find(s, [&](const std::string& n) { return without_unit(n) == kSlotNames[s]; });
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
  int gt = 0, fc = 0, fix = 0;
  for (int s = kQw; s <= kQz; ++s) gt += h.col_of_slot[s] >= 0;
  if (gt != 0 && gt != 4)
    header_fail(name, line_no, "ground truth needs all four columns gt_qw, gt_qx, gt_qy, gt_qz");
  for (int s = kFw; s <= kFz; ++s) fc += h.col_of_slot[s] >= 0;
  if (fc != 0 && fc != 4)
    header_fail(name, line_no, "the flight controller's attitude needs all four columns fc_qw, fc_qx, fc_qy, fc_qz");
  for (int s = kLat; s <= kAlt; ++s) fix += h.col_of_slot[s] >= 0;
  if (fix != 0 && fix != 3) header_fail(name, line_no, "a GNSS fix needs all three columns lat, lon, alt");
  for (int s = 0; s < kSlots; ++s)
    if (h.col_of_slot[s] >= 0) h.last_col = std::max(h.last_col, static_cast<size_t>(h.col_of_slot[s]));
  return h;
}

/// The magnetometer's unit from its header text ("Magnetometer X (uT)", "mag_x [mGauss]"), or "log".
std::string field_units_in_header(const std::string& header) {
  const std::string h = lower_ascii(header);
  for (const char* u : {"(ut)", "[ut]", "(\xC2\xB5t)", "[\xC2\xB5t]", "_ut"}) if (h.find(u) != std::string::npos) return "uT";
  for (const char* u : {"mgauss", "(mg)", "[mg]", "_mg"}) if (h.find(u) != std::string::npos) return "mGauss";
  for (const char* u : {"gauss", "(ga)", "[ga]", "_ga"}) if (h.find(u) != std::string::npos) return "gauss";
  return "log";
}

/// The magnetometer's unit: --mag-units, else the one its three headers give ("log" when none
/// does). InputError where the headers disagree with each other or with the flag.
std::string mag_units_of(const Header& h, const LogOptions& opt, const std::string& name, long line) {
  std::string u = "log";
  for (int s = kMx; s <= kMz; ++s) {
    const std::string here = field_units_in_header(h.names[h.col_of_slot[s]]);
    if (here != "log" && u != "log" && here != u)
      header_fail(name, line, "the header gives different units for " + quote(h.names[h.col_of_slot[kMx]]) +
                                  " and " + quote(h.names[h.col_of_slot[s]]) + "; set them with --mag-units");
    if (here != "log") u = here;
  }
  if (!opt.mag_units.empty() && u != "log" && parse_mag_units(opt.mag_units) != u)
    header_fail(name, line, "--mag-units " + parse_mag_units(opt.mag_units) + " conflicts with the header's " + u + " (" +
                                quote(h.names[h.col_of_slot[kMx]]) + "); leave the flag out or correct it");
  return resolve_mag_units(opt.mag_units, u, sanitize(name, 4096));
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

struct Scales {
  double t = 1, gyro = 1, accel = 1;
};
struct HeaderUnits {
  GyroUnits gyro;
  AccelUnits accel;
  Scales scales;
};
// The units of the header's columns: the flags', else the header text's, else rad/s and m/s².
HeaderUnits header_units_of(const Header& h, const LogOptions& opt, const std::string& name, long line_no) {
  const auto gu = opt.gyro_units ? opt.gyro_units : header_units(h, kGx, name, line_no, &gyro_units_in);
  const auto au = opt.accel_units ? opt.accel_units : header_units(h, kAx, name, line_no, &accel_units_in);
  HeaderUnits u{gu.value_or(GyroUnits::RadPerSec), au.value_or(AccelUnits::MetersPerSec2), {}};
  u.scales.gyro = u.gyro == GyroUnits::DegPerSec ? kDegToRad : 1.0;
  u.scales.accel = (u.accel == AccelUnits::G ? kG : 1.0) * (opt.accel_sign == AccelSign::Gravity ? -1.0 : 1.0);
  u.scales.t = opt.time_units == TimeUnits::Milliseconds ? 1e-3 : opt.time_units == TimeUnits::Microseconds ? 1e-6 : 1.0;
  return u;
}

// One part of the data rows, parsed alone. The first part's state is exact; a later part starts
// without the rows before it, so it keeps what the merge needs to give the serial result.
struct Part {
  std::vector<ImuSample> imu;
  std::vector<MagSample> mag;
  std::vector<TruthSample> truth;
  std::vector<CurrentSample> current;
  std::vector<PositionFix> position;
  std::vector<TruthSample> fc_attitude;
  std::vector<detail::Reading> accel_readings;
  // While every kept accelerometer reading is the accel of exactly one IMU sample (the usual
  // log: both on every row), the readings are not stored: check_log takes them from `imu`.
  bool readings_are_imu = true;
  void store_readings() {
    if (!readings_are_imu) return;
    readings_are_imu = false;
    reserve_huge(accel_readings, imu.capacity());
    for (const ImuSample& s : imu) accel_readings.push_back({s.accel, s.line});
  }
  long last_line = 0, data_rows = 0, dropped = 0, held = 0, outside = 0;
  double first_t = 0, last_t = -std::numeric_limits<double>::infinity();
  bool any_data = false;
  Eigen::Vector3d last_accel = Eigen::Vector3d::Zero();
  bool have_accel = false;
  size_t imu_waiting_for_accel = 0;  // later part: leading gyro samples before its first accel row
  Eigen::Vector3d first_mag = Eigen::Vector3d::Zero(), last_mag = Eigen::Vector3d::Zero();
  bool have_mag = false, first_mag_kept = false;
};

// The line at p, without its end of line and trailing CR, spaces and tabs; p moves past it.

// The next line (trailing '\r', ' ', '\t' left out) and in *bad the first control byte inside it
// (null: none), found in one pass.
std::string_view next_text_line(const char*& p, const char* end, char eol, const char** bad) {
  const char* lbeg = p;
  const char* q = first_control(p, end);
  const char* lend = q;
  *bad = nullptr;
  if (q == end || *q == eol) {
    p = q == end ? end : q + 1;
  } else {
    const char* r = q;  // a '\r' may only start the blanks before the end of the line
    while (r < end && (*r == '\r' || *r == ' ' || *r == '\t')) ++r;
    if (*q == '\r' && (r == end || *r == eol)) {
      p = r == end ? end : r + 1;
    } else {
      *bad = q;
      const char* nl = static_cast<const char*>(std::memchr(q, eol, end - q));
      lend = nl ? nl : end;
      p = nl ? nl + 1 : end;
    }
  }
  while (lend > lbeg && (lend[-1] == '\r' || lend[-1] == ' ' || lend[-1] == '\t')) --lend;
  return {lbeg, static_cast<size_t>(lend - lbeg)};
}

std::string not_text_message(char bad) {
  return "the file is not a text CSV (control byte " + hex_byte(bad) + " on this line)";
}

int line_int(long l) { return static_cast<int>(std::min<long>(l, 2147483647L)); }

// The battery current, GNSS fix and flight controller's attitude of a row (docs/logs.md).
template <class Fail>
void read_extras(const double* v, unsigned present, double t, bool keep, int line, Fail zero_norm, Part& out) {
  if (!keep) return;
  if (present & kCurrentBits) out.current.push_back({t, v[kCurrent]});
  if (present & kFixBits) {
    PositionFix f{t, v[kLat] * kDegToRad, v[kLon] * kDegToRad, v[kAlt]};
    if (present & (1u << kUtc)) f.unix_s = v[kUtc];
    out.position.push_back(f);
  }
  if (present & kFcBits) {
    const Eigen::Vector4d q(v[kFw], v[kFx], v[kFy], v[kFz]);
    if (!(q.norm() > 0)) zero_norm(kFw);
    const double k = std::abs(q.norm() - 1) > 1e-12 ? 1 / q.norm() : 1;
    out.fc_attitude.push_back({t, Eigen::Quaterniond(q[0] * k, q[1] * k, q[2] * k, q[3] * k), true, line});
  }
}

// Parses the data rows in [b, e); lines are counted from `first_line` + 1 (0 for a later part).
// `reserve_end` bounds the text the part's buffers are sized for (the whole file for the first).
void parse_rows(const char* b, const char* e, const char* reserve_end, char eol, long first_line,
                const Header& h, const Scales& sc, const LogOptions& opt, const std::string& fname,
                bool first_part, bool mapped_file, Part& out) {
  long line_no = first_line;
  const auto fail = [&](long line, std::string_view col, const std::string& msg) {
    const std::string where = fname + ":" + std::to_string(line);
    throw InputError(col.empty() ? where + ": " + msg : where + ":" + sanitize(col) + ": " + msg);
  };
  double v[kSlots] = {};
  // The buffers are sized from the first row, so fault them in step by step as they fill.
  FillAhead<std::vector<ImuSample>> imu_ahead;
  FillAhead<std::vector<MagSample>> mag_ahead;
  FillAhead<std::vector<TruthSample>> truth_ahead;
  FillAhead<std::vector<detail::Reading>> accel_ahead;
  const char* p = b;
  MappedReadWindow window(b, e, mapped_file);
  while (p < e) {
    window(p);
    const char* bad = nullptr;
    const std::string_view line = next_text_line(p, e, eol, &bad);
    const char *lbeg = line.data(), *lend = lbeg + line.size();
    ++line_no;
    if (bad) fail(line_no, "", not_text_message(*bad));
    // Cells: only those of mapped columns are parsed; `present` has one bit per slot. Blank,
    // whitespace-only and comma-only lines carry nothing and end with present == 0.
    unsigned present = 0;
    size_t col = 0;
    for (const char* c = lbeg;; ++col) {
      const int slot = col < h.slot_of_col.size() ? h.slot_of_col[col] : -1;
      // The usual cell, a bare number ending at a comma or the line's end, is parsed in place;
      // anything else (blanks, quotes, '+', empty, out of range) takes the general path below.
      if (slot >= 0 && c < lend && *c != '+') {
        double x = 0;
        const auto r = fast_float::from_chars(c, lend, x);
        if (r.ec == std::errc() && (r.ptr == lend || *r.ptr == ',') && std::abs(x) <= 1e30) {
          v[slot] = x;
          present |= 1u << slot;
          if (r.ptr >= lend || col >= h.last_col) break;
          c = r.ptr + 1;
          continue;
        }
      }
      const char* ce = static_cast<const char*>(std::memchr(c, ',', lend - c));
      if (!ce) ce = lend;
      if (slot >= 0) {
        std::string_view cell = unquote(trim_blanks(std::string_view(c, ce - c)));
        if (!cell.empty()) {
          const char* cb = cell.data();
          const char* ceb = cb + cell.size();
          if (*cb == '+' && ceb - cb > 1 && cb[1] != '-' && cb[1] != '+') ++cb;
          double x = 0;
          const auto r = fast_float::from_chars(cb, ceb, x);
          if (r.ec != std::errc() || r.ptr != ceb) fail(line_no, h.names[col], "not a number: " + quote(cell));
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
    if ((present & kSampleBits) == 0) continue;
    if (++out.data_rows == 1) {  // growing big vectors costs more than the parse: size from the first row
      // An eighth more: later rows may be longer (more digits), and one growth copies the whole
      // vector into fresh pages; storage reserved and never written costs no memory.
      const size_t est = static_cast<size_t>(reserve_end - lbeg) / std::max<size_t>(p - lbeg, 40);
      const size_t rows = est + est / 8 + 16;
      reserve_huge(out.imu, rows);
      reserve_huge(out.mag, rows);
      if (h.col_of_slot[kQw] >= 0 && h.slot_of_col[h.col_of_slot[kQw]] == kQw) reserve_huge(out.truth, rows);
    }
    const auto col_name = [&](int slot) -> const std::string& { return h.names[h.col_of_slot[slot]]; };
    for (const unsigned group : {kGyroBits, kAccelBits, kMagBits, kQuatBits, kFixBits, kFcBits}) {
      if ((present & group) == 0 || (present & group) == group) continue;
      int s = 0;
      while (!((group >> s) & 1u) || ((present >> s) & 1u)) ++s;
      fail(line_no, col_name(s), "empty cell in a partly filled group (" + group_names(group) + ")");
    }
    if (!(present & (1u << kT))) fail(line_no, col_name(kT), "empty time in a row with samples");
    const double t = v[kT] * sc.t;
    if (t < out.last_t)
      fail(line_no, col_name(kT), "time goes backwards (" + fmt_num(v[kT]) + " after " + fmt_num(out.last_t / sc.t) + ")");
    if (!out.any_data) out.first_t = t;
    out.any_data = true;
    out.last_t = t;
    const bool keep = opt.keeps(t);
    out.outside += !keep;
    const int li = line_int(line_no);
    bool moving = true;
    if (present & (1u << kMoving)) {
      if (v[kMoving] != 0 && v[kMoving] != 1) fail(line_no, col_name(kMoving), "moving must be 0 or 1, not " + fmt_num(v[kMoving]));
      moving = v[kMoving] == 1;
    }
    if (present & kAccelBits) {
      out.last_accel = opt.accel_axes.apply(Eigen::Vector3d(v[kAx], v[kAy], v[kAz]) * sc.accel);
      out.have_accel = true;
      if (keep && !(present & kGyroBits)) out.store_readings();
      if (keep && !out.readings_are_imu) out.accel_readings.push_back({out.last_accel, li}), accel_ahead(out.accel_readings);
    }
    // A gyro row that reuses an earlier reading (or waits for one) breaks the one-to-one match.
    if (keep && (present & kGyroBits) && !(present & kAccelBits) && (out.have_accel || !first_part)) out.store_readings();
    if ((present & kGyroBits) && keep) {
      const Eigen::Vector3d g = opt.gyro_axes.apply(Eigen::Vector3d(v[kGx], v[kGy], v[kGz]) * sc.gyro);
      if (out.have_accel) out.imu.push_back({t, g, out.last_accel, li}), imu_ahead(out.imu);
      else if (first_part) ++out.dropped;
      else out.imu.push_back({t, g, Eigen::Vector3d::Zero(), li}), ++out.imu_waiting_for_accel, imu_ahead(out.imu);
    }
    if (present & kMagBits) {
      const Eigen::Vector3d m(v[kMx], v[kMy], v[kMz]);
      const bool repeat = out.have_mag && m == out.last_mag;
      if (!out.have_mag) out.first_mag = m, out.first_mag_kept = keep;
      out.last_mag = m;
      out.have_mag = true;
      if (keep && repeat) ++out.held;
      else if (keep) out.mag.push_back({t, opt.mag_axes.apply(m), li}), mag_ahead(out.mag);
    }
    if (present & kQuatBits) {
      const Eigen::Vector4d qv(v[kQw], v[kQx], v[kQy], v[kQz]);
      const double n = qv.norm();
      if (!(n > 0) || !std::isfinite(n)) fail(line_no, col_name(kQw), "ground-truth quaternion has zero norm");
      const double k = std::abs(n - 1) > 1e-12 ? 1 / n : 1;  // unit already: keep the bits (round trip)
      if (keep) out.truth.push_back({t, Eigen::Quaterniond(qv[0] * k, qv[1] * k, qv[2] * k, qv[3] * k), moving, li}), truth_ahead(out.truth);
    }
    if (present & (kCurrentBits | kFixBits | kFcBits)) read_extras(v, present, t, keep, li, [&](int s) { fail(line_no, col_name(s), "quaternion has zero norm"); }, out);
  }
  out.last_line = line_no;
}

// Appends src[from..] to dst, then frees src. In steps: the pages of src copied so far go back
// to the kernel before dst's next step is faulted in, so dst takes them instead of fresh pages
// and the merge's peak is about one part less.
template <class Sample> void append_shifted(std::vector<Sample>& dst, std::vector<Sample>& src, size_t from, long lines) {
  reserve_huge(dst, dst.size() + src.size() - from);
  const size_t step = std::max<size_t>((size_t(4) << 20) / sizeof(Sample), 1);
  for (size_t i = from; i < src.size();) {
    const size_t n = std::min(step, src.size() - i);
    populate_for_writing(dst.data() + dst.size(), n * sizeof(Sample));
    for (const size_t e = i + n; i < e; ++i) {
      dst.push_back(src[i]);
      dst.back().line = line_int(dst.back().line + lines);
    }
    discard_huge_pages(src.data(), i * sizeof(Sample));
  }
  std::vector<Sample>().swap(src);
}

// Appends the later part to `a` as if its rows had been parsed after a's; `a` is then the
// result, so only what the result needs is merged (there are two parts). False where b's first
// row goes back in time: the serial parse then gives the message.
bool merge_parts(Part& a, Part& b) {
  if (b.any_data && a.any_data && b.first_t < a.last_t) return false;
  const long lines = a.last_line;  // b counted its lines from 0
  size_t skip_imu = 0;
  if (a.have_accel) {
    for (size_t i = 0; i < b.imu_waiting_for_accel; ++i) b.imu[i].accel = a.last_accel;
  } else {
    skip_imu = b.imu_waiting_for_accel;
    a.dropped += static_cast<long>(b.imu_waiting_for_accel);
  }
  size_t skip_mag = 0;
  if (a.have_mag && b.have_mag && b.first_mag == a.last_mag && b.first_mag_kept) {
    skip_mag = 1;  // the logger held a's last value into b's first row
    ++a.held;
  }
  if (!a.readings_are_imu || !b.readings_are_imu) {  // before a.imu takes b's samples
    a.store_readings();
    b.store_readings();
    append_shifted(a.accel_readings, b.accel_readings, 0, lines);
  }
  append_shifted(a.imu, b.imu, skip_imu, lines);
  append_shifted(a.mag, b.mag, skip_mag, lines);
  append_shifted(a.truth, b.truth, 0, lines);
  append_shifted(a.fc_attitude, b.fc_attitude, 0, lines);
  a.current.insert(a.current.end(), b.current.begin(), b.current.end());
  a.position.insert(a.position.end(), b.position.begin(), b.position.end());
  a.data_rows += b.data_rows;
  a.dropped += b.dropped;
  a.held += b.held;
  a.outside += b.outside;
  return true;
}

}  // namespace

Log read_log(const std::string& path, const LogOptions& opt) {
  const InputFile file(path, false);
  if (is_ulog(file.text())) {  // recognised by content
    LogOptions mapped = opt;
    mapped.mapped_file = file.mapped();
    return parse_ulog(file.text(), path, mapped);
  }
  if (is_dataflash(file.text())) return file.populate(), parse_dataflash(file.text(), path, opt);
  return detail::parse_log_in_parts(file.text(), path, opt, detail::kParseInPartsBytes, file.mapped());
}

Log parse_log(std::string_view text, const std::string& name, const LogOptions& opt) {
  return detail::parse_log_in_parts(text, name, opt, detail::kParseInPartsBytes);
}

Log detail::parse_log_in_parts(std::string_view text, const std::string& name, const LogOptions& opt,
                               size_t min_bytes_to_split, bool mapped_file) {
  validate_options(opt);
  const std::string fname = sanitize(name, 4096);  // for messages: one line whatever the path
  Log log;
  log.path = name;
  log.gyro_axes = opt.gyro_axes;
  const char* p = text.data();
  const char* const end = p + text.size();
  if (text.empty()) throw InputError(fname + ": empty file");
  if (text.size() >= 2 && ((text[0] == '\xFF' && text[1] == '\xFE') || (text[0] == '\xFE' && text[1] == '\xFF')))
    throw InputError(fname + ": the file is UTF-16 text, not a UTF-8 CSV; convert it to UTF-8");
  if (text.size() >= 3 && std::memcmp(p, "\xEF\xBB\xBF", 3) == 0) p += 3;
  // Old Mac files end lines with CR alone; everything else ends them with LF (CR stripped).
  const char eol = (std::memchr(p, '\n', end - p) == nullptr && std::memchr(p, '\r', end - p)) ? '\r' : '\n';

  // The header: the first line that carries anything.
  long line_no = 0;
  std::string_view header_line;
  while (p < end && header_line.empty()) {
    const char* bad = nullptr;
    const std::string_view line = next_text_line(p, end, eol, &bad);
    const char *lbeg = line.data(), *lend = lbeg + line.size();
    ++line_no;
    if (bad) throw InputError(fname + ":" + std::to_string(line_no) + ": " + not_text_message(*bad));
    const char* q = lbeg;
    while (q < lend && (*q == ' ' || *q == '\t' || *q == ',')) ++q;
    if (q != lend) header_line = std::string_view(lbeg, lend - lbeg);
  }
  if (header_line.empty()) throw InputError(fname + ": no header row (the file has only blank lines)");
  Header h = resolve_header(header_line, line_no, name, opt);
  const HeaderUnits units = header_units_of(h, opt, name, line_no);
  const GyroUnits gyro_units = units.gyro;
  const AccelUnits accel_units = units.accel;
  const Scales sc = units.scales;
  if (opt.time_units == TimeUnits::Seconds && header_time_not_seconds(h.names[h.col_of_slot[kT]]))
    log.warnings.push_back(fname + ": the time column " + quote(h.names[h.col_of_slot[kT]]) +
                           " does not look like seconds; pass --time-units if it is not");
  if (!opt.read_ground_truth) {  // the columns stay checked in the header, their cells unread
    for (int s = kQw; s <= kMoving; ++s)
      if (h.col_of_slot[s] >= 0) h.slot_of_col[h.col_of_slot[s]] = -1;
    h.last_col = 0;
    for (int s = 0; s < kSlots; ++s)
      if ((s < kQw || s > kMoving) && h.col_of_slot[s] >= 0) h.last_col = std::max(h.last_col, static_cast<size_t>(h.col_of_slot[s]));
  }
  log.has_moving_column = opt.read_ground_truth && h.col_of_slot[kMoving] >= 0;
  log.field_units = mag_units_of(h, opt, name, line_no);
  log.reading = reading_of(opt, gyro_units, accel_units, "+y");

  // Long logs: two parts on two threads, split at a line break, merged (docs/performance.md).
  // Any error in them is reported by the serial parse, so every message is the serial one.
  Part part;
  const char* split = end - p >= static_cast<std::ptrdiff_t>(min_bytes_to_split) && min_bytes_to_split > 0
                          ? static_cast<const char*>(std::memchr(p + (end - p) / 2, eol, end - (p + (end - p) / 2)))
                          : nullptr;
  bool merged = false;
  if (split) {
    Part later;
    try {
      run_in_parallel([&] { parse_rows(p, split + 1, end, eol, line_no, h, sc, opt, fname, true, mapped_file, part); },
                      [&] { parse_rows(split + 1, end, end, eol, 0, h, sc, opt, fname, false, mapped_file, later); });
      if (mapped_file) release_mapped_pages(text.data(), text.size());  // the merge reads no text
      merged = merge_parts(part, later);
    } catch (const InputError&) {
    }
    if (!merged) part = Part{};
  }
  if (!merged) parse_rows(p, end, end, eol, line_no, h, sc, opt, fname, true, mapped_file, part);

  if (part.data_rows == 0) throw InputError(fname + ": no data rows after the header");
  log.imu = std::move(part.imu);
  log.mag = std::move(part.mag);
  log.truth = std::move(part.truth);
  log.current = std::move(part.current);
  log.position = std::move(part.position);
  log.fc_attitude = std::move(part.fc_attitude);
  log.data_rows = line_int(part.data_rows);
  log.held_mag_rows = line_int(part.held);
  if (part.held > 0)
    log.notes.push_back(fname + ": " + std::to_string(part.held) +
                           " magnetometer rows repeat the previous value (held by the logger) and are not new samples");
  if (part.dropped > 0)
    log.notes.push_back(fname + ": " + std::to_string(part.dropped) +
                           " gyro rows before the first accelerometer reading were dropped");

  detail::CheckContext ctx{fname, gyro_units, accel_units, {}, opt.allow_saturation, part.outside > 0};
  const AxisMap* maps[3] = {&opt.gyro_axes, &opt.accel_axes, &opt.mag_axes};
  for (int g = 0; g < 3; ++g)
    for (int i = 0; i < 3; ++i) ctx.columns[3 * g + i] = h.names[h.col_of_slot[kGx + 3 * g + maps[g]->source[i]]];
  detail::check_log(log, part.readings_are_imu ? nullptr : &part.accel_readings, ctx);
  return log;
}

// A stream is parsed as a first part of one line at a time: the Part keeps what the rows before
// it set (last accelerometer reading, last time, held magnetometer value), its vectors are
// emptied after each line.
struct LogCsvLines::Impl {
  std::string name, fname;
  LogOptions opt;
  std::optional<Header> header;
  GyroUnits gyro_units = GyroUnits::RadPerSec;
  AccelUnits accel_units = AccelUnits::MetersPerSec2;
  Scales scales;
  std::string field_units = "log";
  long line_no = 0;
  Part part;
};

LogCsvLines::LogCsvLines(const std::string& name, const LogOptions& opt) : impl_(std::make_unique<Impl>()) {
  detail::validate_options(opt);
  impl_->name = name;
  impl_->fname = sanitize(name, 4096);
  impl_->opt = opt;
  impl_->opt.read_ground_truth = false;  // a live stream has no ground truth to use
}
LogCsvLines::~LogCsvLines() = default;
LogCsvLines::LogCsvLines(LogCsvLines&&) noexcept = default;
LogCsvLines& LogCsvLines::operator=(LogCsvLines&&) noexcept = default;

bool LogCsvLines::has_header() const { return impl_->header.has_value(); }
long LogCsvLines::line() const { return impl_->line_no; }
const std::string& LogCsvLines::field_units() const { return impl_->field_units; }

void LogCsvLines::check(Log& log) const {
  const Impl& s = *impl_;
  if (!s.header) throw InputError(s.fname + ": no header row");
  detail::CheckContext ctx{s.fname, s.gyro_units, s.accel_units, {}, s.opt.allow_saturation, false};
  const AxisMap* maps[3] = {&s.opt.gyro_axes, &s.opt.accel_axes, &s.opt.mag_axes};
  for (int g = 0; g < 3; ++g)
    for (int i = 0; i < 3; ++i) ctx.columns[3 * g + i] = s.header->names[s.header->col_of_slot[kGx + 3 * g + maps[g]->source[i]]];
  detail::check_log(log, nullptr, ctx);
}

LineSamples LogCsvLines::push(std::string_view line) {
  Impl& s = *impl_;
  ++s.line_no;
  if (s.line_no == 1 && line.size() >= 3 && std::memcmp(line.data(), "\xEF\xBB\xBF", 3) == 0) line.remove_prefix(3);
  while (!line.empty() && (line.back() == '\r' || line.back() == ' ' || line.back() == '\t')) line.remove_suffix(1);
  if (!s.header) {
    if (const char* bad = find_control(line.data(), line.data() + line.size()))
      throw InputError(s.fname + ":" + std::to_string(s.line_no) + ": " + not_text_message(*bad));
    if (line.find_first_not_of(" \t,") == std::string_view::npos) return {};
    Header h = resolve_header(line, s.line_no, s.name, s.opt);
    const HeaderUnits units = header_units_of(h, s.opt, s.name, s.line_no);
    s.gyro_units = units.gyro;
    s.accel_units = units.accel;
    s.scales = units.scales;
    for (int slot = kQw; slot < kSlots; ++slot)  // checked in the header, never read
      if (h.col_of_slot[slot] >= 0) h.slot_of_col[h.col_of_slot[slot]] = -1;
    h.last_col = 0;
    for (int slot = 0; slot < kQw; ++slot) h.last_col = std::max(h.last_col, static_cast<size_t>(h.col_of_slot[slot]));
    s.field_units = mag_units_of(h, s.opt, s.name, s.line_no);
    s.header = std::move(h);
    return {};
  }
  const char* b = line.data();
  parse_rows(b, b + line.size(), b + line.size(), '\n', s.line_no - 1, *s.header, s.scales, s.opt, s.fname, true, false, s.part);
  LineSamples out;
  if (!s.part.imu.empty()) out.imu = s.part.imu.back();
  if (!s.part.mag.empty()) out.mag = s.part.mag.back();
  s.part.imu.clear();
  s.part.mag.clear();
  s.part.truth.clear();
  s.part.accel_readings.clear();
  return out;
}

}  // namespace ironcal::app
