// The log checks decide on medians by counting (log_checks.cpp): the decisions must be those of
// the sorted median, here recomputed by sorting, on random logs whose medians sit at the limits.
#include "io/log_csv.hpp"
#include "util/errors.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <random>

namespace ironcal::app {
namespace {

double sorted_median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

// A log of n IMU samples whose gyro and accelerometer magnitudes are drawn from `gyro_norms` and
// `accel_norms` (each along one axis), with a steady magnetometer.
SampleArrays arrays_of(const std::vector<double>& gyro_norms, const std::vector<double>& accel_norms) {
  SampleArrays a;
  for (size_t k = 0; k < gyro_norms.size(); ++k) {
    a.imu_t.push_back(0.01 * static_cast<double>(k));
    a.gyro.push_back(Eigen::Vector3d(0, 0, gyro_norms[k]) * (k % 2 ? 1 : -1));
    a.accel.push_back(Eigen::Vector3d(0, accel_norms[k], 0));
    a.mag_t.push_back(a.imu_t.back());
    a.mag.push_back(Eigen::Vector3d(0.2 + 1e-3 * static_cast<double>(k % 7), 0.1, -0.3));
  }
  return a;
}

std::string error_of(const SampleArrays& a) {
  try {
    log_from_arrays(a, "log");
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(LogChecks, MedianDecisionsAreTheSortedMedians) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 400; ++trial) {
    const size_t n = 10 + rng() % 41;  // odd and even counts
    // Two values each, in proportions around one half, so that the median falls on either side.
    const double g_low = 0.5, g_high = trial % 3 == 0 ? 20.0 : 25.0;  // 20 itself is not above 20
    const double a_low = 1.0, a_high = trial % 4 == 0 ? 2.0 : trial % 4 == 1 ? 0.5 : 9.8;
    const size_t g_cut = n / 2 - 2 + rng() % 5, a_cut = n / 2 - 2 + rng() % 5;
    std::vector<double> gn(n), an(n);
    for (size_t k = 0; k < n; ++k) gn[k] = k < g_cut ? g_low : g_high, an[k] = k < a_cut ? a_low : a_high;
    std::shuffle(gn.begin(), gn.end(), rng);
    std::shuffle(an.begin(), an.end(), rng);
    const double gmed = sorted_median(gn), amed = sorted_median(an);
    const std::string e = error_of(arrays_of(gn, an));
    SCOPED_TRACE("n " + std::to_string(n) + " gyro median " + std::to_string(gmed) + " accel median " + std::to_string(amed));
    if (gmed > 20) {
      EXPECT_NE(e.find("pass --gyro-units deg/s"), std::string::npos) << e;
      char median_text[64];
      std::snprintf(median_text, sizeof median_text, "(median %.4g)", gmed);
      EXPECT_NE(e.find(median_text), std::string::npos) << e;
    } else if (amed > 0.5 && amed < 2) {
      EXPECT_NE(e.find("about 1 if the log is in g"), std::string::npos) << e;
    } else {
      EXPECT_EQ(e, "");
    }
  }
}

TEST(LogChecks, GapRuleFollowsTheSortedMedianInterval) {
  // Intervals whose median sits on either side of 0.1 s, where the gap threshold leaves 1 s
  // (dyadic, so that the times' differences are the intervals exactly).
  std::mt19937 rng(3);
  for (int trial = 0; trial < 200; ++trial) {
    const size_t n = 20 + rng() % 21;
    const size_t cut = n / 2 - 2 + rng() % 5;
    std::vector<double> dt(n);
    for (size_t k = 0; k < n; ++k) dt[k] = k < cut ? 0.0625 : 0.125;
    std::shuffle(dt.begin(), dt.end(), rng);
    dt[rng() % n] = 1.125;  // a gap for a threshold of 1 s, not for one of 1.25 s
    std::vector<double> t{0};
    for (const double d : dt) t.push_back(t.back() + d);
    const double gap = std::max(10 * sorted_median(dt), 1.0);
    const StreamRate r = stream_rate(t);
    size_t expected = 0;
    for (const double d : dt) expected += d > gap;
    EXPECT_EQ(r.gaps.size(), expected) << "median " << sorted_median(dt);
  }
}

}  // namespace
}  // namespace ironcal::app
