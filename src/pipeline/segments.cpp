#include "pipeline/segments.hpp"

#include "util/memory.hpp"

#include "io/text.hpp"
#include "ironcal/conventions.hpp"
#include "pipeline/motion.hpp"

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <algorithm>
#include <climits>
#include <cmath>

namespace ironcal::app {
namespace {

/// Sufficient statistics of a block of samples (m centred on the log's mean, R = R_b2t).
struct Sums {
  Eigen::Matrix3d mm = Eigen::Matrix3d::Zero();  // Σ m mᵀ
  Eigen::Matrix3d rm[3];                         // Σ R_iᵀ mᵀ, R_i row i of R
  Eigen::Vector3d r[3];                          // Σ R_iᵀ
  Eigen::Vector3d m = Eigen::Vector3d::Zero();
  double n = 0;

  Sums() {
    for (int i = 0; i < 3; ++i) rm[i].setZero(), r[i].setZero();
  }
  void add(const Eigen::Matrix3d& R, const Eigen::Vector3d& mc) {
    mm.noalias() += mc * mc.transpose();
    for (int i = 0; i < 3; ++i) rm[i].noalias() += R.row(i).transpose() * mc.transpose(), r[i] += R.row(i).transpose();
    m += mc;
    n += 1;
  }
  Sums operator-(const Sums& o) const {
    Sums s;
    s.mm = mm - o.mm, s.m = m - o.m, s.n = n - o.n;
    for (int i = 0; i < 3; ++i) s.rm[i] = rm[i] - o.rm[i], s.r[i] = r[i] - o.r[i];
    return s;
  }
};

/// The closed form of refine.hpp with one offset per block: R·(T·m + c_j) ≈ e with T shared,
/// e = [−sin ψ0, cos ψ0, −tan θ] (horizontal field 1). Offsets eliminated per block, then
/// cost(e) = eᵀMe is minimised over ψ0 and tan θ (a 2×2 eigenproblem): the heading and the
/// inclination are refitted for every split, so a blend of two hard irons cannot bias them.
struct Fit {
  double cost = INFINITY;  // Σ |R·(T·m + c_j) − e|², horizontal-field units
  Eigen::Vector3d e = Eigen::Vector3d::Zero();
  Eigen::Matrix3d T = Eigen::Matrix3d::Zero();
  std::vector<Eigen::Vector3d> c;  // per block, for the centred m
};

Fit fit_blocks(const std::vector<Sums>& blocks, bool with_parameters) {
  Eigen::Matrix3d W = Eigen::Matrix3d::Zero(), Bt[3];
  for (int i = 0; i < 3; ++i) Bt[i].setZero();
  Eigen::Matrix3d Q = Eigen::Matrix3d::Zero();
  double n = 0;
  for (const Sums& s : blocks) {
    if (s.n <= 0) continue;
    W += s.mm - s.m * s.m.transpose() / s.n;
    for (int i = 0; i < 3; ++i) {
      Bt[i] += s.rm[i] - s.r[i] * s.m.transpose() / s.n;
      for (int k = 0; k < 3; ++k) Q(i, k) += s.r[i].dot(s.r[k]) / s.n;
    }
    n += s.n;
  }
  Fit f;
  W.diagonal().array() += 1e-12 * W.trace() + 1e-300;  // m at rest in every block: T undetermined
  const Eigen::LDLT<Eigen::Matrix3d> Wf(W);
  Eigen::Matrix3d X[3];
  for (int i = 0; i < 3; ++i) X[i] = Wf.solve(Bt[i].transpose()).transpose();  // Bt_i W⁻¹
  for (int i = 0; i < 3; ++i)
    for (int k = 0; k < 3; ++k) Q(i, k) += X[i].cwiseProduct(Bt[k]).sum();
  Eigen::Matrix3d M = n * Eigen::Matrix3d::Identity() - Q;
  M = 0.5 * (M + M.transpose()).eval();
  // Minimise over tan θ (free), then over the unit horizontal part; a level-only range leaves
  // the vertical free.
  const bool vertical = M(2, 2) > 1e-9 * n;
  const Eigen::Matrix2d Mh = vertical ? Eigen::Matrix2d(M.topLeftCorner<2, 2>() - M.topRightCorner<2, 1>() * M.bottomLeftCorner<1, 2>() / M(2, 2))
                                      : Eigen::Matrix2d(M.topLeftCorner<2, 2>());
  const double tr = Mh.trace(), det = Mh.determinant();
  const double lmin = 0.5 * (tr - std::sqrt(std::max(0.0, tr * tr - 4 * det)));
  f.cost = std::max(0.0, lmin);
  if (!with_parameters) return f;
  Eigen::Vector2d h = std::abs(Mh(0, 1)) > 1e-300 ? Eigen::Vector2d(Mh(0, 1), lmin - Mh(0, 0))
                                                  : (Mh(0, 0) <= Mh(1, 1) ? Eigen::Vector2d(1, 0) : Eigen::Vector2d(0, 1));
  h.normalize();
  f.e = Eigen::Vector3d(h(0), h(1), vertical ? -(M(2, 0) * h(0) + M(2, 1) * h(1)) / M(2, 2) : 0.0);
  Eigen::Matrix3d Cy = Eigen::Matrix3d::Zero();  // Σ (Rᵀe)(m − m̄_j)ᵀ
  for (int i = 0; i < 3; ++i) Cy += f.e(i) * Bt[i];
  f.T = Wf.solve(Cy.transpose()).transpose();
  for (const Sums& s : blocks) {
    Eigen::Vector3d y = Eigen::Vector3d::Zero();
    for (int i = 0; i < 3; ++i) y += f.e(i) * s.r[i];
    f.c.push_back(s.n > 0 ? Eigen::Vector3d((y - f.T * s.m) / s.n) : Eigen::Vector3d::Zero());
  }
  return f;
}

/// Above this many samples the search runs on every k-th one: a 0.5 s cell still holds dozens,
/// and the thresholds are per sample (σ) or physical, so they do not depend on k.
constexpr size_t kDetectSamples = 100000;

/// Every stride-th observation, with its attitude from `attitudes` where given: the search's
/// samples, read in place (a copy of a long log's would be memory faulted in for nothing).
struct StridedSamples {
  const std::vector<Observation>& all;
  size_t stride = 1;
  const std::vector<Eigen::Quaterniond>* attitudes = nullptr;
  size_t size() const { return (all.size() + stride - 1) / stride; }
  const Observation& operator[](size_t k) const { return all[k * stride]; }
  const Observation& front() const { return all.front(); }
  const Observation& back() const { return (*this)[size() - 1]; }
  const Eigen::Quaterniond& q(size_t k) const { return attitudes ? (*attitudes)[k * stride] : all[k * stride].q_b2t; }
};

SegmentDetection detect_on_all(const StridedSamples& obs, const SegmentOptions& opt) {
  SegmentDetection d;
  if (obs.size() < 100) return d;
  const double t0 = obs.front().t, g = opt.grid_s;
  const int cells = static_cast<int>((obs.back().t - t0) / g) + 1;
  const int min_cells = static_cast<int>(std::ceil(opt.min_segment_s / g));
  const int margin_cells = static_cast<int>(std::ceil(opt.margin_s / g));

  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (size_t k = 0; k < obs.size(); ++k) mean += obs[k].m_raw;
  mean /= static_cast<double>(obs.size());  // centring keeps the prefix differences accurate
  // Prefix sums per grid cell, and the samples of cells at rest (attitude within 0.6° of the
  // cell's first): at rest b = m − K·φ takes the whole attitude error, which grows after minutes
  // of motion (gyro scale errors), so a split next to rest needs a larger jump.
  std::vector<Sums> prefix(cells + 1);
  std::vector<double> rest(cells + 1, 0);
  size_t k = 0;
  for (int c = 0; c < cells; ++c) {
    prefix[c + 1] = prefix[c];
    const size_t first = k;
    bool still = true;
    for (; k < obs.size() && (obs[k].t - t0) / g < c + 1; ++k) {
      prefix[c + 1].add(obs.q(k).toRotationMatrix(), obs[k].m_raw - mean);
      still = still && obs.q(k).angularDistance(obs.q(first)) < 0.01;
    }
    rest[c + 1] = rest[c] + (still ? static_cast<double>(k - first) : 0);
  }
  auto block = [&](int lo, int hi) { return prefix[hi] - prefix[lo]; };
  auto rest_share = [&](int lo, int hi) {
    const double n = prefix[hi].n - prefix[lo].n;
    return n > 0 ? (rest[hi] - rest[lo]) / n : 0;
  };

  // Binary segmentation by pairs: a magnet put on and taken off inside a range is a bump that
  // no single split fits, so the best two splits are searched (on a coarse stride, then refined
  // on the grid). Each accepted change leaves its margins out of the ranges searched next.
  auto cost3 = [&](int lo, int s1, int s2, int hi) {
    return fit_blocks({block(lo, s1), block(s1, s2), block(s2, hi)}, false).cost;
  };
  std::vector<int> change_cells;
  std::vector<std::pair<int, int>> todo{{0, cells}};
  while (!todo.empty() && static_cast<int>(change_cells.size()) < opt.max_changes) {
    const int lo = todo.back().first, hi = todo.back().second;  // clang 14 cannot capture a structured binding
    todo.pop_back();
    if (hi - lo < 2 * min_cells) continue;
    // s1 == lo means one split only (at s2).
    const int stride = std::max(1, (hi - lo) / 150);
    int b1 = lo, b2 = -1;
    double best = INFINITY;
    auto consider = [&](int s1, int s2) {
      if (s2 - s1 < min_cells || hi - s2 < min_cells || (s1 > lo && s1 - lo < min_cells)) return;
      const double c = cost3(lo, s1, s2, hi);
      if (c < best) best = c, b1 = s1, b2 = s2;
    };
    for (int s2 = lo + min_cells; s2 <= hi - min_cells; s2 += stride) {
      consider(lo, s2);
      for (int s1 = lo + min_cells; s1 <= s2 - min_cells; s1 += stride) consider(s1, s2);
    }
    if (b2 < 0) continue;
    for (int pass = 0; pass < 2 && stride > 1; ++pass) {  // refine each split with the other fixed
      const int c1 = b1, c2 = b2;
      if (c1 > lo)
        for (int s1 = std::max(lo + 1, c1 - stride); s1 <= c1 + stride; ++s1) consider(s1, c2);
      for (int s2 = c2 - stride; s2 <= c2 + stride; ++s2) consider(b1, s2);
    }
    std::vector<int> splits;
    if (b1 > lo) splits.push_back(b1);
    splits.push_back(b2);
    std::vector<Sums> parts;
    std::vector<int> edges{lo};
    for (int sp : splits) edges.push_back(sp);
    edges.push_back(hi);
    for (size_t i = 0; i + 1 < edges.size(); ++i) parts.push_back(block(edges[i], edges[i + 1]));
    const Fit f = fit_blocks(parts, true);
    // Noise and model error at the grid's scale: the fit with one offset per cell.
    std::vector<Sums> per_cell;
    for (int c = lo; c < hi; ++c) per_cell.push_back(block(c, c + 1));
    const double dof = std::max(1.0, 3 * block(lo, hi).n - 3.0 * (hi - lo) - 11);
    const double sigma = std::sqrt(fit_blocks(per_cell, false).cost / dof);
    // The jump of T·b, in units of the horizontal field, against the total field |e|.
    std::vector<int> accepted;
    for (size_t i = 0; i < splits.size(); ++i) {
      const double jump = (f.c[i] - f.c[i + 1]).norm();
      const double still = std::max(rest_share(edges[i], edges[i + 1]), rest_share(edges[i + 1], edges[i + 2]));
      const double fraction = opt.min_jump_fraction + still * (opt.min_jump_fraction_at_rest - opt.min_jump_fraction);
      if (jump >= std::max(fraction * f.e.norm(), opt.min_jump_sigmas * sigma))
        accepted.push_back(splits[i]);
    }
    if (accepted.empty()) continue;
    int from = lo;
    for (int sp : accepted) {
      change_cells.push_back(sp);
      todo.push_back({from, sp - margin_cells});
      from = sp + margin_cells;
    }
    todo.push_back({from, hi});
  }
  if (change_cells.empty()) return d;
  std::sort(change_cells.begin(), change_cells.end());

  // The segments less their margins, fitted together with one T; b_j = m̄ − T⁻¹·c_j (raw units).
  std::vector<std::pair<int, int>> ranges;
  for (size_t i = 0; i <= change_cells.size(); ++i) {
    const int lo = i == 0 ? 0 : change_cells[i - 1] + margin_cells;
    const int hi = i == change_cells.size() ? cells : change_cells[i] - margin_cells;
    ranges.push_back({lo, std::max(lo, hi)});
  }
  std::vector<Sums> blocks;
  for (const auto& [lo, hi] : ranges) blocks.push_back(block(lo, hi));
  const Fit fit = fit_blocks(blocks, true);
  const Eigen::FullPivLU<Eigen::Matrix3d> T(fit.T);
  const Eigen::Vector3d phi_nav = fit.e.normalized();
  for (int c : change_cells) d.changes.push_back(t0 + c * g);
  for (size_t i = 0; i < ranges.size(); ++i) {
    DistortionSegment s;
    s.from = i == 0 ? t0 : d.changes[i - 1];
    s.to = i == change_cells.size() ? obs.back().t : d.changes[i];
    s.b = T.isInvertible() ? Eigen::Vector3d(mean - T.solve(fit.c[i])) : Eigen::Vector3d::Constant(NAN);
    s.samples = static_cast<long>(blocks[i].n);
    const double from = i == 0 ? t0 : s.from + opt.margin_s, to = i == change_cells.size() ? s.to : s.to - opt.margin_s;
    std::vector<Observation> part;
    size_t in_part = 0;
    for (size_t k = 0; k < obs.size(); ++k) in_part += obs[k].t >= from && obs[k].t <= to;
    reserve_huge(part, in_part, true);
    for (size_t k = 0; k < obs.size(); ++k)
      if (obs[k].t >= from && obs[k].t <= to) {
        part.push_back(obs[k]);
        part.back().q_b2t = obs.q(k);
      }
    // Rotation: how much the field's direction in body axes varies, Σ |φ − φ̄|².
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    double sq = 0;
    for (const Observation& o : part) {
      const Eigen::Vector3d phi = o.q_b2t.conjugate() * phi_nav;
      sum += phi;
      sq += phi.squaredNorm();
    }
    s.rotation = part.empty() ? 0 : std::max(0.0, sq - sum.squaredNorm() / static_cast<double>(part.size()));
    s.calibratable = part.size() >= 50 && describe_missing_motion(part).empty();
    const MotionSummary m = summarize_motion(part);
    s.at_rest = m.heading_swept_deg < 90 && m.max_tilt_deg < 10;
    d.segments.push_back(s);
    const DistortionSegment* best = d.chosen < 0 ? nullptr : &d.segments[d.chosen];
    if (!best || (s.calibratable && !best->calibratable) || (s.calibratable == best->calibratable && s.rotation > best->rotation)) {
      d.chosen = static_cast<int>(i);
      d.use_from = from;
      d.use_to = to;
    }
  }
  return d;
}

}  // namespace

SegmentDetection detect_distortion_changes(const std::vector<Observation>& obs, const SegmentOptions& opt,
                                           const std::vector<Eigen::Quaterniond>* attitudes) {
  const size_t stride = obs.size() > 2 * kDetectSamples ? obs.size() / kDetectSamples : 1;
  if (stride == 1) return detect_on_all({obs, 1, attitudes}, opt);
  SegmentDetection d = detect_on_all({obs, stride, attitudes}, opt);
  // Each segment's count on all samples, over the same grid cells (margins left out).
  const double t0 = obs.front().t;
  auto cell = [&](double t) { return static_cast<long>(std::floor((t - t0) / opt.grid_s + 1e-9)); };
  const long margin_cells = static_cast<long>(std::ceil(opt.margin_s / opt.grid_s));
  for (size_t i = 0; i < d.segments.size(); ++i) {
    const long lo = i == 0 ? LONG_MIN : cell(d.changes[i - 1]) + margin_cells;
    const long hi = i == d.changes.size() ? LONG_MAX : cell(d.changes[i]) - margin_cells;
    // The cell of a sample grows with its time, so each bound is a partition point.
    auto before = [&](long c) {
      return std::partition_point(obs.begin(), obs.end(), [&](const Observation& o) { return cell(o.t) < c; });
    };
    d.segments[i].samples = std::distance(before(lo), before(hi));
  }
  return d;
}

std::string describe_segments(const SegmentDetection& d) {
  std::string out;
  for (const DistortionSegment& s : d.segments) {
    if (!out.empty()) out += ", ";
    out += printf_to_string("%.1f–%.1f s", s.from, s.to) +
           printf_to_string(" (b = [%.4g %.4g %.4g]", s.b(0), s.b(1), s.b(2));
    out += s.calibratable ? ")" : (s.at_rest ? ", at rest)" : ", too little motion)");
  }
  return out;
}

std::string window_flags(const SegmentDetection& d, int i, const SegmentOptions& opt) {
  const DistortionSegment& s = d.segments[i];
  const double from = i == 0 ? s.from : s.from + opt.margin_s;
  const double to = i + 1 == static_cast<int>(d.segments.size()) ? s.to : s.to - opt.margin_s;
  // Rounded inwards, so the window stays clear of the change.
  return printf_to_string("--from %.1f --to %.1f", std::ceil(from * 10 - 1e-6) / 10, std::floor(to * 10 + 1e-6) / 10);
}

}  // namespace ironcal::app
