#include "pipeline/chains.hpp"

#include "ironcal/conventions.hpp"

#include <algorithm>
#include <cmath>

namespace ironcal::app {

int chain_count(const std::vector<Observation>& obs) {
  int n = obs.empty() ? 0 : 1;
  for (const Observation& o : obs) n = std::max(n, o.chain + 1);
  return n;
}

int main_chain(const std::vector<Observation>& obs) {
  std::vector<long> count(std::max(chain_count(obs), 1), 0);
  for (const Observation& o : obs) ++count[o.chain];
  return static_cast<int>(std::max_element(count.begin(), count.end()) - count.begin());
}

std::vector<Observation> chain_subset(const std::vector<Observation>& obs, int c) {
  std::vector<Observation> out;
  for (const Observation& o : obs)
    if (o.chain == c) out.push_back(o);
  return out;
}

std::vector<double> align_chain_headings(std::vector<Observation>& obs, const GlobalInitResult<double>& gi, int main) {
  const int chains = chain_count(obs);
  std::vector<double> angle(chains, 0.0);
  if (chains < 2) return angle;
  // Σ|R_ψ·v − f|² depends on the chain only through V = Σ v (its calibrated field in its strapdown
  // frame): heading_rotation(ψ)·V points north, along f's horizontal part, for ψ = atan2(−Vx, Vy).
  std::vector<Eigen::Vector2d> sum(chains, Eigen::Vector2d::Zero());
  for (const Observation& o : obs) {
    const Eigen::Vector3d v = o.q_b2t * (gi.S.col(0) + gi.S.rightCols<3>() * o.m_raw);
    sum[o.chain] += v.head<2>();
  }
  const double psi_main = std::atan2(-sum[main].x(), sum[main].y());
  for (int c = 0; c < chains; ++c)
    if (c != main && sum[c].squaredNorm() > 0) angle[c] = wrap_pi(std::atan2(-sum[c].x(), sum[c].y()) - psi_main);
  std::vector<Eigen::Quaterniond> turn(chains);
  std::vector<Eigen::Matrix3d> turn_m(chains);
  for (int c = 0; c < chains; ++c) {
    turn_m[c] = heading_rotation(angle[c]);
    turn[c] = Eigen::Quaterniond(turn_m[c]);
  }
  for (Observation& o : obs) {
    if (o.chain == main) continue;
    o.q_b2t = (turn[o.chain] * o.q_b2t).normalized();
    o.bias_sensitivity = turn_m[o.chain] * o.bias_sensitivity;
  }
  return angle;
}

}  // namespace ironcal::app
