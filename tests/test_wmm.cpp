// The World Magnetic Model 2025 (src/pipeline/wmm.hpp): the compiled-in coefficients against the
// shipped file, NOAA's published test values, the technical report's worked example and pole
// values, physical bounds over the globe, and the date and location helpers.
#include "ironcal/conventions.hpp"
#include "pipeline/wmm.hpp"
#include "util/errors.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace {

using namespace ironcal::app;
using ironcal::deg2rad;
using ironcal::rad2deg;

constexpr double kNanoteslaPerTesla = 1e9;
// NOAA prints D and I with two decimals.
constexpr double kTwoDecimalRounding_deg = 0.005 + 1e-9;

Eigen::Vector3d ned_nT(const MagneticField& f) { return f.ned_tesla * kNanoteslaPerTesla; }

MagneticField wmm_at(double lat_deg, double lon_deg, double height_m, double year) {
  return magnetic_field(wmm2025(), {deg2rad(lat_deg), deg2rad(lon_deg), height_m}, year);
}

std::string source_file(const std::string& relative) { return std::string(IRONCAL_SOURCE_DIR) + "/" + relative; }

/// Rows of whitespace-separated numbers, '#' lines skipped.
std::vector<std::vector<double>> numeric_rows(const std::string& path) {
  std::ifstream in(path);
  EXPECT_TRUE(in) << path;
  std::vector<std::vector<double>> rows;
  for (std::string line; std::getline(in, line);) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    rows.emplace_back();
    for (double v; fields >> v;) rows.back().push_back(v);
  }
  return rows;
}

}  // namespace

TEST(Wmm2025Coefficients, EmbeddedTableEqualsTheShippedFile) {
  std::ifstream cof(source_file("data/wmm/WMM2025.COF"));
  ASSERT_TRUE(cof);
  double epoch = 0;
  std::string name, release, line;
  cof >> epoch >> name >> release;
  std::getline(cof, line);
  EXPECT_EQ(epoch, wmm2025().epoch_year);
  EXPECT_EQ(name, wmm2025().name);
  EXPECT_EQ(wmm2025().valid_until_year, 2030.0);
  size_t i = 0;
  while (std::getline(cof, line) && line.rfind("9999", 0) != 0) {
    GaussCoefficient c;
    std::istringstream(line) >> c.n >> c.m >> c.g >> c.h >> c.g_dot >> c.h_dot;
    ASSERT_LT(i, wmm2025().coefficients.size()) << line;
    const GaussCoefficient& e = wmm2025().coefficients[i++];
    EXPECT_EQ(e.n, c.n) << line;
    EXPECT_EQ(e.m, c.m) << line;
    EXPECT_EQ(e.g, c.g) << line;
    EXPECT_EQ(e.h, c.h) << line;
    EXPECT_EQ(e.g_dot, c.g_dot) << line;
    EXPECT_EQ(e.h_dot, c.h_dot) << line;
  }
  EXPECT_EQ(i, 90u);  // degrees 1-12, orders 0-n
  EXPECT_EQ(i, wmm2025().coefficients.size());
}

// The test value of ../shared/data/wmm/README.md (row 4 of NOAA's WMM2025_TestValues.txt).
TEST(Wmm2025NoaaTestValues, PublishedReferencePoint) {
  const MagneticField f = wmm_at(43, 93, 65000, 2025.0);
  EXPECT_NEAR(ned_nT(f).x(), 24299.852822, 1e-3);
  EXPECT_NEAR(ned_nT(f).y(), 210.517066, 1e-3);
  EXPECT_NEAR(ned_nT(f).z(), 50037.923998, 1e-3);
  EXPECT_NEAR(f.total_tesla * kNanoteslaPerTesla, 55626.621348, 1e-3);
  EXPECT_NEAR(rad2deg(f.declination_rad), 0.50, kTwoDecimalRounding_deg);
  EXPECT_NEAR(rad2deg(f.inclination_rad), 64.10, kTwoDecimalRounding_deg);
  EXPECT_TRUE(f.date_in_validity);
}

// All 100 points (tests/data/wmm/README.md says where they come from). NOAA's X, H and F depart
// from an exact evaluation by up to 7e-4 nT, its Y and Z by under 3e-6 nT.
TEST(Wmm2025NoaaTestValues, AllHundredPoints) {
  const auto rows = numeric_rows(source_file("tests/data/wmm/WMM2025_TestValues_main_field.txt"));
  ASSERT_EQ(rows.size(), 100u);
  for (const std::vector<double>& r : rows) {
    ASSERT_EQ(r.size(), 11u);
    const MagneticField f = wmm_at(r[2], r[3], r[1] * 1000, r[0]);
    const std::string where = "row at " + std::to_string(r[0]) + ", " + std::to_string(r[2]) + ", " + std::to_string(r[3]);
    EXPECT_NEAR(rad2deg(f.declination_rad), r[4], kTwoDecimalRounding_deg) << where;
    EXPECT_NEAR(rad2deg(f.inclination_rad), r[5], kTwoDecimalRounding_deg) << where;
    EXPECT_NEAR(f.horizontal_tesla * kNanoteslaPerTesla, r[6], 1e-3) << where;
    EXPECT_NEAR(ned_nT(f).x(), r[7], 1e-3) << where;
    EXPECT_NEAR(ned_nT(f).y(), r[8], 1e-5) << where;
    EXPECT_NEAR(ned_nT(f).z(), r[9], 1e-5) << where;
    EXPECT_NEAR(f.total_tesla * kNanoteslaPerTesla, r[10], 1e-3) << where;
  }
}

// NOAA's shorter table (WMM2025_TEST_VALUES.txt of the product page, 0.1 nT), as copied in
// Mayitzin/ahrs, ahrs/utils/WMM2025/WMM2025_TEST_VALUES.txt; it has a longitude of 240°.
TEST(Wmm2025NoaaTestValues, RoundedProductPageTable) {
  struct Row { double year, height_km, lat, lon, x, y, z, h, f, incl, decl; };
  const Row rows[] = {
      {2025.0, 0, 80, 0, 6521.6, 145.9, 54791.5, 6523.2, 55178.5, 83.21, 1.28},
      {2025.0, 0, 0, 120, 39677.8, -109.6, -10580.2, 39677.9, 41064.3, -14.93, -0.16},
      {2025.0, 0, -80, 240, 6117.5, 15751.9, -52022.5, 16898.1, 54698.2, -72.00, 68.78},
      {2025.0, 100, 80, 0, 6216.0, 92.4, 52598.8, 6216.7, 52964.9, 83.26, 0.85},
      {2025.0, 100, 0, 120, 37688.6, -96.2, -10152.1, 37688.7, 39032.1, -15.08, -0.15},
      {2025.0, 100, -80, 240, 5907.6, 14780.3, -49540.7, 15917.1, 52035.0, -72.19, 68.21},
      {2027.5, 0, 80, 0, 6500.8, 294.5, 54869.4, 6507.5, 55253.9, 83.24, 2.59},
      {2027.5, 0, 0, 120, 39701.6, -167.4, -10381.8, 39702.0, 41036.9, -14.65, -0.24},
      {2027.5, 0, -80, 240, 6200.7, 15730.3, -51783.7, 16908.3, 54474.2, -71.92, 68.49},
      {2027.5, 100, 80, 0, 6196.7, 233.8, 52670.5, 6201.1, 53034.3, 83.29, 2.16},
      {2027.5, 100, 0, 120, 37711.5, -148.7, -9969.8, 37711.8, 39007.4, -14.81, -0.23},
      {2027.5, 100, -80, 240, 5984.0, 14760.1, -49317.7, 15927.0, 51825.7, -72.10, 67.93},
  };
  const double half_last_digit_nT = 0.05 + 1e-3;
  for (const Row& r : rows) {
    const MagneticField f = wmm_at(r.lat, r.lon, r.height_km * 1000, r.year);
    const Eigen::Vector3d b = ned_nT(f);
    EXPECT_NEAR(b.x(), r.x, half_last_digit_nT) << r.year << " " << r.lat << " " << r.lon;
    EXPECT_NEAR(b.y(), r.y, half_last_digit_nT);
    EXPECT_NEAR(b.z(), r.z, half_last_digit_nT);
    EXPECT_NEAR(f.horizontal_tesla * kNanoteslaPerTesla, r.h, half_last_digit_nT);
    EXPECT_NEAR(f.total_tesla * kNanoteslaPerTesla, r.f, half_last_digit_nT);
    EXPECT_NEAR(rad2deg(f.inclination_rad), r.incl, kTwoDecimalRounding_deg);
    EXPECT_NEAR(rad2deg(f.declination_rad), r.decl, kTwoDecimalRounding_deg);
  }
}

// The technical report's worked example (its Table 3: 2027.5, 100 km, 80° S, 240° E), every
// printed value, as reproduced with 10 decimals in a third-party test (tests/data/wmm/README.md).
TEST(Wmm2025TechnicalReport, WorkedExampleToItsPrintedDigits) {
  const GeodeticPosition where{deg2rad(-80.0), deg2rad(240.0), 100000.0};
  const GeocentricPosition at = geocentric_from_geodetic(where);
  EXPECT_NEAR(std::atan2(at.sin_latitude, at.cos_latitude), -1.3951289589, 1e-10);
  EXPECT_NEAR(at.radius_m, 6457402.3484473705, 1e-6);
  const Eigen::Vector3d geocentric = geocentric_field_tesla(wmm2025(), at, 2027.5) * kNanoteslaPerTesla;
  EXPECT_NEAR(geocentric.x(), 5928.0241392588, 1e-7);
  EXPECT_NEAR(geocentric.y(), 14760.1359757868, 1e-7);
  EXPECT_NEAR(geocentric.z(), -49324.4273570284, 1e-7);
  const MagneticField f = magnetic_field(wmm2025(), where, 2027.5);
  EXPECT_NEAR(ned_nT(f).x(), 5983.9760496518, 1e-7);
  EXPECT_NEAR(ned_nT(f).y(), 14760.1359757868, 1e-7);
  EXPECT_NEAR(ned_nT(f).z(), -49317.6706154255, 1e-7);
  EXPECT_NEAR(f.total_tesla * kNanoteslaPerTesla, 51825.6907172314, 1e-7);
  EXPECT_NEAR(f.horizontal_tesla * kNanoteslaPerTesla, 15927.0079860130, 1e-7);
  EXPECT_NEAR(f.declination_rad, 1.1856308407, 1e-10);
  EXPECT_NEAR(f.inclination_rad, -1.2584221541, 1e-10);
}

// The report's field above each geographic pole at 6371.2 km from the centre on 2025.0, longitude
// 0, one decimal (as reproduced in the same third-party test): cos φ' is exactly 0 here.
TEST(Wmm2025TechnicalReport, FieldAtTheGeographicPolesWhereCosLatitudeIsZero) {
  const Eigen::Vector3d north = geocentric_field_tesla(wmm2025(), {1.0, 0.0, 0.0, 6371200.0}, 2025.0) * kNanoteslaPerTesla;
  EXPECT_NEAR(north.x(), 1709.5, 0.05);
  EXPECT_NEAR(north.y(), 417.8, 0.05);
  EXPECT_NEAR(north.z(), 56517.5, 0.05);
  const Eigen::Vector3d south = geocentric_field_tesla(wmm2025(), {-1.0, 0.0, 0.0, 6371200.0}, 2025.0) * kNanoteslaPerTesla;
  EXPECT_NEAR(south.x(), 14185.8, 0.05);
  EXPECT_NEAR(south.y(), -8732.7, 0.05);
  EXPECT_NEAR(south.z(), -51366.5, 0.05);
}

TEST(Wmm2025Physics, PolesAreFiniteAndContinuous) {
  for (double pole : {90.0, -90.0})
    for (double lon : {-121.5, 0.0, 77.0, 180.0})
      for (double height : {0.0, 100000.0}) {
        const MagneticField at = wmm_at(pole, lon, height, 2026.5);
        ASSERT_TRUE(ned_nT(at).allFinite() && std::isfinite(at.declination_rad) && std::isfinite(at.inclination_rad));
        const MagneticField near = wmm_at(pole - std::copysign(1e-7, pole), lon, height, 2026.5);
        EXPECT_LT((ned_nT(at) - ned_nT(near)).norm(), 0.01) << pole << " " << lon;
      }
}

TEST(Wmm2025Physics, TotalIntensityWithinTheEarthsRange) {
  // 22–67 µT at the surface at the epoch (the South Atlantic anomaly is the low end, 22.08 µT).
  for (double lat = -90; lat <= 90; lat += 2)
    for (double lon = -180; lon < 180; lon += 2) {
      const double f = wmm_at(lat, lon, 0, 2025.0).total_tesla;
      EXPECT_GT(f, 22e-6) << lat << " " << lon;
      EXPECT_LT(f, 67e-6) << lat << " " << lon;
    }
  // The anomaly keeps weakening: by 2030.0 its low reaches 21.94 µT at the surface, 21.86 µT at 10 km.
  for (double year : {2027.5, 2030.0})
    for (double height : {-1000.0, 10000.0})
      for (double lat = -90; lat <= 90; lat += 5)
        for (double lon = -180; lon < 180; lon += 5) {
          const double f = wmm_at(lat, lon, height, year).total_tesla;
          EXPECT_GT(f, 21.5e-6);
          EXPECT_LT(f, 67.5e-6);
        }
}

TEST(Wmm2025Physics, InclinationNearVerticalAtTheDipPolesAndZeroOnTheDipEquator) {
  double steepest_down = -90, steepest_up = 90;
  for (double lat = 60; lat <= 90; lat += 0.25)
    for (double lon = -180; lon < 180; lon += 1) {
      steepest_down = std::max(steepest_down, rad2deg(wmm_at(lat, lon, 0, 2025.0).inclination_rad));
      steepest_up = std::min(steepest_up, rad2deg(wmm_at(-lat, lon, 0, 2025.0).inclination_rad));
    }
  EXPECT_GT(steepest_down, 89.9);
  EXPECT_LT(steepest_up, -89.9);
  // The report places the 2025.0 north dip pole at 85.76° N, 139.30° E (§1.6, as reproduced above).
  const MagneticField pole = wmm_at(85.76, 139.30, 0, 2025.0);
  EXPECT_GT(rad2deg(pole.inclination_rad), 89.9);
  EXPECT_LT(pole.horizontal_tesla, 100e-9);
  // On every meridian the field turns from up to down once within 30° of the equator; there I = 0.
  for (double lon = -180; lon < 180; lon += 15) {
    double south = -30, north = 30;
    ASSERT_LT(wmm_at(south, lon, 0, 2025.0).inclination_rad, 0) << lon;
    ASSERT_GT(wmm_at(north, lon, 0, 2025.0).inclination_rad, 0) << lon;
    while (north - south > 1e-9) {
      const double mid = 0.5 * (south + north);
      (wmm_at(mid, lon, 0, 2025.0).inclination_rad < 0 ? south : north) = mid;
    }
    const MagneticField equator = wmm_at(south, lon, 0, 2025.0);
    EXPECT_NEAR(rad2deg(equator.inclination_rad), 0, 1e-5) << lon;
    EXPECT_GT(equator.horizontal_tesla, 20e-6) << lon;
  }
  for (double lon = -180; lon < 180; lon += 30) {
    EXPECT_GT(rad2deg(wmm_at(60, lon, 0, 2025.0).inclination_rad), 45) << lon;
    EXPECT_LT(rad2deg(wmm_at(-60, lon, 0, 2025.0).inclination_rad), -45) << lon;
  }
}

TEST(Wmm2025, SaysWhetherTheDateIsInsideItsValidityButStillAnswers) {
  EXPECT_FALSE(wmm_at(45, 10, 0, 2024.99).date_in_validity);
  EXPECT_TRUE(wmm_at(45, 10, 0, 2025.0).date_in_validity);
  EXPECT_TRUE(wmm_at(45, 10, 0, 2030.0).date_in_validity);
  const MagneticField late = wmm_at(45, 10, 0, 2031.0);
  EXPECT_FALSE(late.date_in_validity);
  EXPECT_GT(late.total_tesla, 40e-6);
}

TEST(WmmDates, DecimalYearFromCalendarDate) {
  EXPECT_DOUBLE_EQ(decimal_year_from_date({2025, 1, 1}), 2025.0);
  EXPECT_DOUBLE_EQ(decimal_year_from_date({2025, 7, 2}), 2025.0 + 182.0 / 365);
  EXPECT_DOUBLE_EQ(decimal_year_from_date({2024, 3, 1}), 2024.0 + 60.0 / 366);
  EXPECT_DOUBLE_EQ(decimal_year_from_date({2028, 12, 31}), 2028.0 + 365.0 / 366);
  EXPECT_DOUBLE_EQ(decimal_year_from_date({2000, 2, 29}), 2000.0 + 59.0 / 366);
  EXPECT_DOUBLE_EQ(decimal_year_from_date({2100, 3, 1}), 2100.0 + 59.0 / 365);  // 2100 is not a leap year
  EXPECT_THROW(decimal_year_from_date({2025, 2, 29}), std::invalid_argument);
  EXPECT_THROW(decimal_year_from_date({2025, 13, 1}), std::invalid_argument);
}

TEST(WmmDates, DecimalYearAndDayFromUnixSeconds) {
  EXPECT_DOUBLE_EQ(decimal_year_from_unix_seconds(0), 1970.0);
  EXPECT_DOUBLE_EQ(decimal_year_from_unix_seconds(1735689600), 2025.0);               // 2025-01-01T00:00Z
  EXPECT_DOUBLE_EQ(decimal_year_from_unix_seconds(1735689600 + 43200), 2025.0 + 0.5 / 365);
  EXPECT_DOUBLE_EQ(decimal_year_from_unix_seconds(951782400), 2000.0 + 59.0 / 366);    // 2000-02-29T00:00Z
  EXPECT_DOUBLE_EQ(decimal_year_from_unix_seconds(1893455999), 2029.0 + (365 * 86400.0 - 1) / (365 * 86400.0));
  EXPECT_DOUBLE_EQ(decimal_year_from_unix_seconds(-86400), 1969.0 + 364.0 / 365);
  EXPECT_EQ(format_calendar_date(calendar_date_from_unix_seconds(951782400)), "2000-02-29");
  EXPECT_EQ(format_calendar_date(calendar_date_from_unix_seconds(1735689599)), "2024-12-31");
  EXPECT_EQ(format_calendar_date(calendar_date_from_unix_seconds(1772323200)), "2026-03-01");
  EXPECT_EQ(format_calendar_date(calendar_date_from_unix_seconds(-1)), "1969-12-31");
  EXPECT_THROW(decimal_year_from_unix_seconds(std::nan("")), std::invalid_argument);
  EXPECT_THROW(calendar_date_from_unix_seconds(1e300), std::invalid_argument);
  for (double t = 0; t < 2e9; t += 86400 * 37.3) {
    const CalendarDate d = calendar_date_from_unix_seconds(t);
    EXPECT_LE(decimal_year_from_date(d), decimal_year_from_unix_seconds(t));
    EXPECT_LT(decimal_year_from_unix_seconds(t) - decimal_year_from_date(d), 1.0 / 365 + 1e-12);
  }
}

TEST(WmmInputs, ParsesLocationAndDate) {
  const GeodeticPosition p = parse_location("43,93,65000");
  EXPECT_DOUBLE_EQ(p.latitude_rad, deg2rad(43.0));
  EXPECT_DOUBLE_EQ(p.longitude_rad, deg2rad(93.0));
  EXPECT_EQ(p.height_m, 65000);
  const GeodeticPosition q = parse_location("-33.5,-70.25");
  EXPECT_DOUBLE_EQ(q.latitude_rad, deg2rad(-33.5));
  EXPECT_EQ(q.height_m, 0);
  const CalendarDate d = parse_calendar_date("2028-02-29");
  EXPECT_EQ(d.year, 2028);
  EXPECT_EQ(d.month, 2);
  EXPECT_EQ(d.day, 29);
}

TEST(WmmInputs, RefusesBadLocationAndDateWithOneLine) {
  for (const char* bad : {"", "43", "43,93,1,2", "abc,93", "43,93x", "43,,0", "91,0", "-90.5,0", "0,361", "nan,0", "43,inf"}) {
    try {
      parse_location(bad);
      ADD_FAILURE() << "accepted \"" << bad << "\"";
    } catch (const InputError& e) {
      const std::string m = e.what();
      EXPECT_EQ(m.rfind("--location: ", 0), 0u) << m;
      EXPECT_EQ(m.find('\n'), std::string::npos) << m;
    }
  }
  for (const char* bad : {"", "2025-1-1", "2025/01/01", "2025-02-29", "2025-13-01", "+025-01-01", "2025-01-01T"})
    EXPECT_THROW(parse_calendar_date(bad), InputError) << bad;
}
