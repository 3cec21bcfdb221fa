// refine_attitude_noise summed in two parts (the thinned long logs' two threads) against the
// one-part sum: the second part starts with the bias chain stepped to the split and the first
// part's sum since the last chain change, so only the order of the additions may differ.
#include "ironcal/refine_solver.hpp"

#include <gtest/gtest.h>

#include <random>
#include <vector>

using namespace ironcal;

namespace {

struct Sample {
  double t = 0;
  Eigen::Vector3d m_raw;
  Eigen::Quaterniond q_b2t;
  Eigen::Matrix3d bias_sensitivity;
  int chain = 0;
};

// n samples turning about a tilted axis, their attitude chain changing at `changes`.
std::vector<Sample> samples(std::size_t n, const std::vector<std::size_t>& changes, std::mt19937& rng) {
  std::normal_distribution<double> noise(0.0, 0.01);
  std::vector<Sample> out(n);
  int chain = 0;
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t c : changes) chain += i == c;
    Sample& s = out[i];
    s.t = 0.01 * static_cast<double>(i);
    s.q_b2t = Eigen::Quaterniond(Eigen::AngleAxisd(0.02 * static_cast<double>(i), Eigen::Vector3d(0.3, -0.2, 1).normalized()) *
                                 Eigen::AngleAxisd(0.4 * std::sin(0.003 * static_cast<double>(i)), Eigen::Vector3d::UnitX()));
    s.m_raw = s.q_b2t.conjugate() * Eigen::Vector3d(0.2, 0, 0.4) + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    s.bias_sensitivity = Eigen::Matrix3d::Identity() * (0.01 * static_cast<double>(i % 500)) + Eigen::Matrix3d::Constant(noise(rng));
    s.chain = chain;
  }
  return out;
}

RefineMatrix<double> attitude_noise(const std::vector<Sample>& obs, int chains, bool chained, std::size_t parallel_from) {
  const std::size_t n = obs.size();
  std::vector<Vec3<double>> r(n);
  std::vector<double> r2(n), scratch(n);
  std::vector<char> rejected(n, 0);
  std::vector<float> weight(n);
  for (std::size_t i = 0; i < n; ++i) {
    rejected[i] = i % 37 == 5;
    weight[i] = 0.5f + 0.5f * static_cast<float>(i % 7) / 7;
  }
  std::vector<RefineChain<double>> chain_state(static_cast<std::size_t>(chains));
  for (int c = 0; c < chains; ++c) chain_state[static_cast<std::size_t>(c)].psi = 0.3 * c;
  RefineWorkspace<double> ws{{r.data(), n}, {r2.data(), n}, {scratch.data(), n}, {rejected.data(), n},
                             {weight.data(), n}, {chain_state.data(), chain_state.size()}, 0};
  RefineEstimate<double> est;
  est.p.head<12>() << 0.01, 1, 0.02, 0, -0.03, 0, 1.1, 0.01, 0.02, 0, 0, 0.9;
  est.p(kRefTanIncl) = 1.5;
  if (chained) est.p.segment<3>(kRefGyroBias) << 1e-3, -2e-3, 5e-4;
  RefineParams<double> par;
  par.attitude_noise_parallel_samples = parallel_from;
  return refine_attitude_noise(ws, Span<const Sample>{obs.data(), n}, est, 0.25, 1e-6, par);
}

}  // namespace

TEST(AttitudeNoiseParts, TwoPartsSumWhatOnePartSums) {
  std::mt19937 rng(7);
  struct Case {
    std::vector<std::size_t> changes;
    bool chained;
    int recur = 0;  // > 0: chain ids taken modulo this, so that a chain comes back after another
  };
  // 1000 samples: a chained sum splits at 600, an unchained one at 500; chain changes at, before
  // and away from the split.
  const Case cases[] = {{{300, 600}, true},      {{500}, true},          {{}, true},
                        {{599}, true},           {{500}, false},         {{200, 700}, false},
                        {{300, 550, 800}, true, 2}, {{200, 450, 700}, false, 2}};
  for (const Case& c : cases) {
    std::vector<Sample> obs = samples(1000, c.changes, rng);
    if (c.recur > 0)
      for (Sample& s : obs) s.chain %= c.recur;
    const int chains = c.recur > 0 ? c.recur : static_cast<int>(c.changes.size()) + 1;
    const RefineMatrix<double> one = attitude_noise(obs, chains, c.chained, std::numeric_limits<std::size_t>::max());
    const RefineMatrix<double> two = attitude_noise(obs, chains, c.chained, 0);
    ASSERT_GT(one.norm(), 0);
    EXPECT_LT((two - one).norm(), 1e-10 * one.norm()) << "changes " << c.changes.size() << ", chained " << c.chained;
    EXPECT_EQ(one, attitude_noise(obs, chains, c.chained, 1001));  // below the threshold: one part
  }
}
