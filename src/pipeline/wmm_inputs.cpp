// What a WMM evaluation is given at the edges: dates as decimal years, and the CLI's location and
// date strings (wmm.hpp).
#include "ironcal/conventions.hpp"
#include "pipeline/wmm.hpp"
#include "util/errors.hpp"

#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>
#include <vector>

namespace ironcal::app {
namespace {

constexpr double kSecondsPerDay = 86400.0;

bool is_leap_year(int year) { return (year % 4 == 0 && year % 100 != 0) || year % 400 == 0; }

int days_in_month(int year, int month) {
  static constexpr int kDays[] = {31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31};
  return month == 2 && is_leap_year(year) ? 29 : kDays[month - 1];
}

bool exists(const CalendarDate& d) { return d.month >= 1 && d.month <= 12 && d.day >= 1 && d.day <= days_in_month(d.year, d.month); }

/// Days from 1970-01-01 to `d` in the proleptic Gregorian calendar (H. Hinnant's days_from_civil:
/// years counted from March, so the leap day falls at the end of each counted year).
long days_since_unix_epoch(const CalendarDate& d) {
  const long year = d.month <= 2 ? d.year - 1 : d.year;
  const long era = (year >= 0 ? year : year - 399) / 400;
  const long year_of_era = year - era * 400;
  const long day_of_year = (153 * (d.month > 2 ? d.month - 3 : d.month + 9) + 2) / 5 + d.day - 1;
  const long day_of_era = year_of_era * 365 + year_of_era / 4 - year_of_era / 100 + day_of_year;
  return era * 146097 + day_of_era - 719468;
}

/// The year whose 1 January 00:00 UTC is the last at or before `day` (days since 1970-01-01).
int year_containing(long day) {
  int year = 1970 + static_cast<int>(std::floor(static_cast<double>(day) / 365.2425));
  while (days_since_unix_epoch({year, 1, 1}) > day) --year;
  while (days_since_unix_epoch({year + 1, 1, 1}) <= day) ++year;
  return year;
}

/// Whole days since 1970-01-01 of a Unix time; refuses what no calendar day can hold.
long unix_day(double unix_seconds) {
  constexpr double kLimit_s = 1e15;  // about 30 million years either side
  if (!(std::abs(unix_seconds) < kLimit_s)) throw std::invalid_argument("Unix time out of range: " + std::to_string(unix_seconds));
  return static_cast<long>(std::floor(unix_seconds / kSecondsPerDay));
}

std::vector<std::string_view> split_on_commas(std::string_view s) {
  std::vector<std::string_view> parts;
  for (size_t start = 0;;) {
    const size_t comma = s.find(',', start);
    parts.push_back(s.substr(start, comma == std::string_view::npos ? std::string_view::npos : comma - start));
    if (comma == std::string_view::npos) return parts;
    start = comma + 1;
  }
}

/// A whole, finite decimal number, or throws InputError naming `what`.
double parse_number(std::string_view text, std::string_view flag, const char* what) {
  const std::string s(text);
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(s.c_str(), &end);
  if (s.empty() || end != s.c_str() + s.size() || errno == ERANGE || !std::isfinite(v))
    throw InputError(std::string(flag) + ": " + what + " \"" + s + "\" is not a number");
  return v;
}

}  // namespace

double decimal_year_from_date(const CalendarDate& date) {
  if (!exists(date)) throw std::invalid_argument("no such day: " + format_calendar_date(date));
  const long day_of_year = days_since_unix_epoch(date) - days_since_unix_epoch({date.year, 1, 1});
  return date.year + static_cast<double>(day_of_year) / (is_leap_year(date.year) ? 366 : 365);
}

double decimal_year_from_unix_seconds(double unix_seconds) {
  const int year = year_containing(unix_day(unix_seconds));
  const double year_start_s = days_since_unix_epoch({year, 1, 1}) * kSecondsPerDay;
  const double year_length_s = (is_leap_year(year) ? 366 : 365) * kSecondsPerDay;
  return year + (unix_seconds - year_start_s) / year_length_s;
}

CalendarDate calendar_date_from_unix_seconds(double unix_seconds) {
  const long day = unix_day(unix_seconds);
  CalendarDate d{year_containing(day), 1, 1};
  long remaining = day - days_since_unix_epoch(d);
  while (remaining >= days_in_month(d.year, d.month)) remaining -= days_in_month(d.year, d.month++);
  d.day = static_cast<int>(remaining) + 1;
  return d;
}

GeodeticPosition parse_location(std::string_view spec, std::string_view flag) {
  const std::vector<std::string_view> parts = split_on_commas(spec);
  if (parts.size() < 2 || parts.size() > 3)
    throw InputError(std::string(flag) + ": expected LAT,LON[,ALT_M] (degrees, metres above the WGS-84 ellipsoid), got \"" +
                     std::string(spec) + "\"");
  const double lat = parse_number(parts[0], flag, "latitude");
  const double lon = parse_number(parts[1], flag, "longitude");
  const double height = parts.size() == 3 ? parse_number(parts[2], flag, "height") : 0.0;
  if (std::abs(lat) > 90) throw InputError(std::string(flag) + ": latitude " + std::string(parts[0]) + " is outside -90..90 degrees");
  if (lon < -180 || lon > 360) throw InputError(std::string(flag) + ": longitude " + std::string(parts[1]) + " is outside -180..360 degrees");
  return {deg2rad(lat), deg2rad(lon), height};
}

CalendarDate parse_calendar_date(std::string_view spec, std::string_view flag) {
  const std::string s(spec);
  bool shaped = s.size() == 10 && s[4] == '-' && s[7] == '-';
  for (size_t i = 0; shaped && i < s.size(); ++i) shaped = i == 4 || i == 7 || std::isdigit(static_cast<unsigned char>(s[i]));
  if (!shaped) throw InputError(std::string(flag) + ": expected YYYY-MM-DD, got \"" + s + "\"");
  const CalendarDate d{std::stoi(s.substr(0, 4)), std::stoi(s.substr(5, 2)), std::stoi(s.substr(8, 2))};
  if (!exists(d)) throw InputError(std::string(flag) + ": " + s + " is not a day of the calendar");
  return d;
}

std::string format_calendar_date(const CalendarDate& date) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02d", date.year, date.month, date.day);
  return buf;
}

}  // namespace ironcal::app
