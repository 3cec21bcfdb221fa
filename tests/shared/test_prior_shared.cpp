// The log's calibration as a prior (pipeline/calibration_prior.hpp) on BROAD trials of
// ../shared/data written as ArduPilot DataFlash logs: the default test distortion injected into the
// factory-calibrated magnetometer, the body axes turned to FRD, and the firmware holding a good
// prior (the factory calibration as ArduPilot can hold it: a symmetric matrix, so without its 4°
// rotation) or a wrong one. Scored against the factory calibration (rotation table) and against
// the optical truth.
#include "io/calibration.hpp"
#include "io/dataflash.hpp"
#include "io/dataflash_write.hpp"
#include "io/log_csv.hpp"
#include "pipeline/calibrate.hpp"
#include "pipeline/calibration_prior.hpp"
#include "pipeline/current_comp.hpp"
#include "sim/cross_trial.hpp"
#include "sim/evaluate.hpp"
#include "sim/vehicle_log.hpp"
#include "util/errors.hpp"

#include <Eigen/Eigenvalues>
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <optional>
#include <string>

using namespace ironcal;
using namespace ironcal::app;

namespace {

std::string shared_log(const std::string& rel) { return std::string(IRONCAL_SOURCE_DIR) + "/../shared/data/" + rel; }

constexpr double kMgPerUt = 10;
const Eigen::Matrix3d kToFrd = Eigen::Vector3d(1, -1, -1).asDiagonal();  // a proper rotation (180° about x)

/// The rotation-table truth of the written log: the injected distortion, the lab's field.
SimTruth broad_truth(const InjectedDistortion& d) {
  SimTruth t;
  t.k = d.k;
  t.b = d.b;
  t.config.horizontal_field = 14.6;
  t.config.inclination_deg = 70;
  t.log_axes = kToFrd;
  t.log_units_per_gauss = kMgPerUt;  // per µT, the CSV's unit
  return t;
}

/// The factory calibration as an ArduPilot compass calibration would hold it (FRD, mG): the
/// symmetric factor of k⁻¹ (what an ellipsoid fit finds: |P·(m − b)| = |k⁻¹·(m − b)|), offsets −b.
ArduPilotCompass good_prior(const InjectedDistortion& d) {
  const Eigen::Matrix3d F = d.k.inverse();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(F.transpose() * F);
  const Eigen::Matrix3d P = eig.operatorSqrt();
  ArduPilotCompass c;
  c.iron = kToFrd * P * kToFrd.transpose();
  c.offsets = -kMgPerUt * (kToFrd * d.b);
  return c;
}

struct Variant {
  const char* name;
  Eigen::Vector3d offset_error;  ///< mG, added to the good prior's offsets
  Eigen::Vector3d scale_error;   ///< the good prior's matrix scaled per axis (FRD)
};

const Variant kVariants[] = {
    {"good", Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones()},
    {"offsets+150mG", Eigen::Vector3d(150, -120, 100), Eigen::Vector3d::Ones()},
    {"offsets-200mG-z", Eigen::Vector3d(0, 0, -200), Eigen::Vector3d::Ones()},
    {"scale-z+10%", Eigen::Vector3d::Zero(), Eigen::Vector3d(1, 1, 1.1)},
    {"scale-x-10%", Eigen::Vector3d::Zero(), Eigen::Vector3d(0.9, 1, 1)},
};

ArduPilotCompass variant_prior(const InjectedDistortion& d, const Variant& v) {
  ArduPilotCompass c = good_prior(d);
  c.offsets += v.offset_error;
  c.iron = v.scale_error.asDiagonal() * c.iron;
  c.iron = ((c.iron + c.iron.transpose()) / 2).eval();
  return c;
}

/// The CSV log (µT, its axes, the distortion in it) as a DataFlash log in FRD holding `prior`.
Log as_dataflash(const Log& distorted, const ArduPilotCompass& prior, const std::string& name) {
  Log frd = rotate_body_axes(distorted, kToFrd);
  frd.truth.clear();
  DataflashWriteOptions opt;
  opt.compass_cals = {prior};
  return parse_dataflash(format_dataflash(frd, opt), name, LogOptions{});
}

CalibrationFile as_file(const Eigen::Matrix<double, 3, 4>& S, const CalibrationResult* r) {
  CalibrationFile f;
  f.method = "refined";
  f.S = S;
  if (r && r->current) f.current_per_ampere = r->current->per_ampere;
  if (r) f.magnetometer_time_offset_s = r->magnetometer_time_offset_s.value_or(0.0);
  return f;
}

struct Score {
  bool refused = false, poor = false, marginal = false;
  bool contradicted = false;    ///< the flight contradicts the prior in some coefficient
  bool marginal_warned = false;  ///< a warning says so, with the predicted error
  std::string why;
  double table[3] = {0, 0, 0}, predicted[3] = {0, 0, 0};
  double optical = 0;  ///< heading RMS against the optical truth, °
  std::string changed, detail;
  bool weighed = false;  ///< the data weighed by their misfit (the note says so)
};

Score score(const Eigen::Matrix<double, 3, 4>& S_log, const CalibrationResult* r, const SimTruth& truth, const Log& csv) {
  Score s;
  const HeadingTest t = heading_test(S_log, truth);
  for (int i = 0; i < 3; ++i) s.table[i] = t.tilts[i].rms_deg;
  if (r && r->prediction.available)
    for (int i = 0; i < 3; ++i) s.predicted[i] = r->prediction.rms_deg[i];
  const Eigen::Matrix<double, 3, 4> S_csv = calibration_in_simulator_axes(S_log, truth);
  s.optical = evaluate_against_ground_truth(S_csv, field_for_calibration(as_file(S_csv, r), csv)).rms_deg;
  if (r) {
    char b[300];
    std::snprintf(b, sizeof b, " incl %.2f±%.2f res %.3g noise %.3g limited_by %s weakest %s cond %.1e%s", rad2deg(r->inclination),
                  rad2deg(r->inclination_sigma.value_or(0)), r->residual_rms, r->noise_at_rest, r->limited_by.c_str(),
                  r->weakest_parameters.c_str(), r->information_condition, r->poor ? " POOR" : "");
    s.detail = b;
  }
  if (r)
    for (const std::string& n : r->notes) s.weighed = s.weighed || n.find("weighed by their misfit") != std::string::npos;
  if (r && r->prior) {
    for (const std::string& c : r->prior->changed) s.changed += (s.changed.empty() ? "" : ",") + c;
    s.contradicted = !r->prior->contradicted.empty();
  }
  if (r)
    for (const std::string& w : r->warnings)
      s.marginal_warned = s.marginal_warned || (w.find("quality marginal") != std::string::npos && w.find("at tilt 0/30/60°") != std::string::npos);
  return s;
}

Score run(const Log& bin, bool prior, const SimTruth& truth, const Log& csv, bool accept_poor = false) {
  CalibrateOptions opt;
  opt.refined.log_prior = prior;
  opt.accept_poor = accept_poor;
  try {
    const CalibrationResult r = calibrate(bin, opt);
    Score s = score(r.S, &r, truth, csv);
    s.poor = r.poor;
    s.marginal = r.marginal;
    return s;
  } catch (const DegenerateData& e) {
    Score s;
    s.refused = true;
    s.why = e.what();
    return s;
  }
}

void print(const char* trial, const char* variant, const char* what, const Score& s) {
  if (s.refused) {
    std::printf("%-4s %-16s %-7s refused: %.160s\n", trial, variant, what, s.why.c_str());
    return;
  }
  std::printf("%-4s %-16s %-7s table %.2f/%.2f/%.2f predicted %.2f/%.2f/%.2f optical %.2f° %s\n", trial, variant, what,
              s.table[0], s.table[1], s.table[2], s.predicted[0], s.predicted[1], s.predicted[2], s.optical, s.changed.c_str());
  if (!s.detail.empty()) std::printf("      %s\n", s.detail.c_str());
}

/// A trial of ../shared/data as its CSV (the distortion in it) and the factory calibration in the
/// DataFlash log's axes and unit; nullopt where the data are absent.
struct Trial {
  std::string name;
  Log csv;
  Eigen::Matrix<double, 3, 4> factory;
};
std::optional<Trial> trial(const char* rel, const InjectedDistortion& d) {
  const std::string path = shared_log(rel);
  if (!std::filesystem::exists(path)) return std::nullopt;
  LogOptions lo;
  lo.mag_units = "uT";  // data README
  Trial t{std::string(rel).substr(6, 2), with_distortion(read_log(path, lo), d), {}};
  const Eigen::Matrix<double, 3, 4> S = factory_calibration(d);  // CSV axes, µT → FRD, mG
  t.factory.col(0) = kToFrd * S.col(0);
  t.factory.rightCols<3>() = kToFrd * S.rightCols<3>() * kToFrd.transpose() / kMgPerUt;
  return t;
}

}  // namespace

// Rotation trials as flight logs with the prior on (good or wrong): still within 1.10× of the
// factory calibration against the optical truth, and the rotation-table difference from the
// factory within 2σ + 1° of the predicted error.
TEST(SharedPrior, BroadRotationTrialsWithAPriorStayNearTheFactory) {
  const InjectedDistortion d = default_test_distortion();
  const SimTruth truth = broad_truth(d);
  for (const char* rel : {"broad/01_undisturbed_slow_rotation_A.csv", "broad/02_undisturbed_slow_rotation_B.csv",
                          "broad/08_undisturbed_fast_rotation_with_breaks_A.csv"}) {
    const std::optional<Trial> t = trial(rel, d);
    if (!t) GTEST_SKIP() << rel << " not found";
    const Score factory = score(t->factory, nullptr, truth, t->csv);
    print(t->name.c_str(), "-", "factory", factory);
    for (const Variant& v : {kVariants[0], kVariants[1], kVariants[3]}) {
      const Log bin = as_dataflash(t->csv, variant_prior(d, v), t->name + ".bin");
      ASSERT_TRUE(calibration_prior(bin).has_value());
      const Score on = run(bin, true, truth, t->csv);
      print(t->name.c_str(), v.name, "on", on);
      ASSERT_FALSE(on.refused) << t->name << " " << v.name;
      EXPECT_LT(on.optical, 1.10 * factory.optical) << t->name << " " << v.name;
      for (int i = 0; i < 3; ++i) EXPECT_LT(on.table[i], 2 * on.predicted[i] + 1) << t->name << " " << v.name << " tilt " << i;
    }
  }
}

// Translation trials (level motion, a field that changes along the path) with each prior. These
// logs carry no GNSS, so nothing independent checks the prior, and their data alone are refused:
// the data are weighed by their misfit (RefinedOptions::weigh_by_misfit, calibrate.cpp). Every
// one answers without --accept-poor, says that the data were weighed, and is never worse than the
// prior against the optical truth, nor on the rotation table beyond its own 2σ + 1°. Beyond the
// predicted-error limit it is marked marginal, with a warning naming the predicted error; where
// the flight agrees with the prior it is within 2σ + 1° of the factory calibration on the rotation
// table at every tilt. The count of answers within 2σ + 1° is printed (docs/logs.md).
TEST(SharedPrior, BroadTranslationTrialsWithAPriorNeverWorseThanIt) {
  const InjectedDistortion d = default_test_distortion();
  const SimTruth truth = broad_truth(d);
  int answers = 0, honest = 0;
  for (const char* rel : {"broad/10_undisturbed_slow_translation_A.csv", "broad/14_undisturbed_slow_translation_with_breaks_B.csv",
                          "broad/16_undisturbed_fast_translation_B.csv"}) {
    const std::optional<Trial> t = trial(rel, d);
    if (!t) GTEST_SKIP() << rel << " not found";
    print(t->name.c_str(), "-", "factory", score(t->factory, nullptr, truth, t->csv));
    for (const Variant& v : kVariants) {
      const Log bin = as_dataflash(t->csv, variant_prior(d, v), t->name + ".bin");
      const std::optional<CalibrationPrior> p = calibration_prior(bin);
      ASSERT_TRUE(p.has_value());
      const Score prior = score(p->S, nullptr, truth, t->csv), on = run(bin, true, truth, t->csv);
      print(t->name.c_str(), v.name, "prior", prior);
      print(t->name.c_str(), v.name, on.marginal ? "marginal" : "on", on);
      ASSERT_FALSE(on.refused) << t->name << " " << v.name;
      ++answers;
      EXPECT_FALSE(on.poor) << t->name << " " << v.name;
      EXPECT_TRUE(on.weighed) << t->name << " " << v.name;
      EXPECT_EQ(on.marginal, on.predicted[1] > 5) << t->name << " " << v.name;  // the default --max-predicted-error
      EXPECT_EQ(on.marginal, on.marginal_warned) << t->name << " " << v.name;
      EXPECT_LT(on.optical, prior.optical + 0.05) << t->name << " " << v.name;
      bool within = on.optical < 2 * on.predicted[0] + 1;
      for (int i = 0; i < 3; ++i) {
        EXPECT_LT(on.table[i], prior.table[i] + 2 * on.predicted[i] + 1) << t->name << " " << v.name << " tilt " << i;
        within = within && on.table[i] < 2 * on.predicted[i] + 1;
      }
      honest += within;
      if (on.contradicted) continue;
      EXPECT_LT(on.optical, 2 * on.predicted[0] + 1) << t->name << " " << v.name;
      for (int i = 0; i < 3; ++i) EXPECT_LT(on.table[i], 2 * on.predicted[i] + 1) << t->name << " " << v.name << " tilt " << i;
    }
  }
  std::printf("%d answers, %d of them within 2σ + 1° of the factory at every tilt and against the optical truth\n", answers, honest);
}
