// Step 2 (facing couples, eq. 2), step 3 (the quadratic criterion, eq. 3) and step 4 (positioning).
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <map>
#include <numbers>
#include <unordered_map>

#include "nga_internal.h"
#include "ngarig/planner/nga.h"

namespace ngarig::planner {
namespace {

struct CellHash {
  std::size_t operator()(const Eigen::Vector3i& c) const {
    return (static_cast<std::size_t>(c[0]) * 73856093u) ^ (static_cast<std::size_t>(c[1]) * 19349663u) ^
           (static_cast<std::size_t>(c[2]) * 83492791u);
  }
};

}  // namespace

std::vector<FacingCouple> FindFacingCouples(const std::vector<MegaSurface>& s, const NgaOptions& o) {
  const int n = static_cast<int>(s.size());
  const double dmax = o.max_opening_m, dmax2 = dmax * dmax;
  const double cos_a = std::cos(o.MaxFacingRad()), cos_a2 = cos_a * cos_a;

  // Compact copies (the loop below touches every pair of nearby surfaces).
  std::vector<Eigen::Vector3d> cen(n), nrm(n);
  for (int i = 0; i < n; ++i) {
    cen[i] = s[i].centroid;
    nrm[i] = s[i].normal;
  }
  // Facing surfaces have nearly opposite normals: the angle between n_i and -n_j is at most
  // alpha_i + alpha_j <= 2 alpha_max, a cheap test before the geometry.
  const double cos_2a = std::cos(std::min(2 * o.MaxFacingRad(), std::numbers::pi));
  // Uniform grid over the centroids, cell d_max: partners of i lie in the 27 cells around i's.
  std::unordered_map<Eigen::Vector3i, std::vector<int>, CellHash> grid;
  std::vector<Eigen::Vector3i> cell(n);
  for (int i = 0; i < n; ++i) {
    cell[i] = (cen[i] / dmax).array().floor().cast<int>();
    grid[cell[i]].push_back(i);  // indices ascending within a cell
  }
  // Contiguous ranges of i, concatenated in order afterwards: the same pairs in the same order on any
  // number of workers. (Surface i only looks at j > i, so the early ranges cost more: many ranges.)
  const int ranges = std::min(n, 64);
  std::vector<std::vector<std::pair<int, int>>> range_pairs(static_cast<std::size_t>(ranges));
  detail::ParallelTasks(ranges, [&](int rg) {
    std::vector<std::pair<int, int>>& pairs = range_pairs[static_cast<std::size_t>(rg)];
    std::vector<int> partners;
    const int i_end = static_cast<int>(static_cast<long>(n) * (rg + 1) / ranges);
    for (int i = static_cast<int>(static_cast<long>(n) * rg / ranges); i < i_end; ++i) {
      partners.clear();
      const Eigen::Vector3d ci = cen[i], ni = nrm[i];
      for (int dz = -1; dz <= 1; ++dz)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx) {
            auto it = grid.find(cell[i] + Eigen::Vector3i(dx, dy, dz));
            if (it == grid.end()) continue;
            for (int j : it->second) {
              if (j <= i || -ni.dot(nrm[j]) < cos_2a - 1e-12) continue;
              const Eigen::Vector3d pij = cen[j] - ci;
              const double d2 = pij.squaredNorm();
              if (d2 >= dmax2 || d2 <= 0) continue;
              const double ca = -pij.dot(ni);  // |p| cos(alpha_i), alpha_i from p to -n_i
              if (ca <= 0 || ca * ca < cos_a2 * d2) continue;
              const double cb = pij.dot(nrm[j]);  // |p| cos(alpha_j), from -p to -n_j
              if (cb <= 0 || cb * cb < cos_a2 * d2) continue;
              partners.push_back(j);
            }
          }
      std::sort(partners.begin(), partners.end());
      for (int j : partners) pairs.emplace_back(i, j);
    }
  });
  std::vector<std::pair<int, int>> pairs;
  {
    std::size_t total = 0;
    for (const auto& v : range_pairs) total += v.size();
    pairs.reserve(total);
    for (auto& v : range_pairs) {
      pairs.insert(pairs.end(), v.begin(), v.end());
      std::vector<std::pair<int, int>>().swap(v);
    }
  }

  // The normaliser of eq. (3)'s inner sum: N_i (the paper), or the partners' area sum_j S_j.
  std::vector<double> count(n, 0.0);
  for (const auto& [i, j] : pairs) {
    count[i] += o.partner_area_weights ? s[j].area_m2 : 1.0;
    count[j] += o.partner_area_weights ? s[i].area_m2 : 1.0;
  }
  // Initial influences zeta_i (influence_area_power: 0 -> 1, the paper; 1 -> S_i / pad).
  std::vector<double> zeta0(n, 1.0);
  if (o.influence_area_power > 0)
    for (int i = 0; i < n; ++i) zeta0[i] = std::pow(s[i].area_m2 / o.pad_area_m2, o.influence_area_power);
  std::vector<FacingCouple> out(pairs.size());
  const int blocks = static_cast<int>(std::min<std::size_t>(pairs.size(), 64));
  detail::ParallelTasks(blocks, [&](int b) {
    const std::size_t k_end = pairs.size() * static_cast<std::size_t>(b + 1) / static_cast<std::size_t>(blocks);
    for (std::size_t k = pairs.size() * static_cast<std::size_t>(b) / static_cast<std::size_t>(blocks); k < k_end;
         ++k) {
      const auto [i, j] = pairs[k];
      FacingCouple& c = out[k];
      c.id = static_cast<int>(k);
      c.i = i;
      c.j = j;
      const Eigen::Vector3d pij = s[j].centroid - s[i].centroid;
      c.distance_m = pij.norm();
      const double ai = std::acos(std::clamp(-pij.dot(s[i].normal) / c.distance_m, -1.0, 1.0));
      const double aj = std::acos(std::clamp(pij.dot(s[j].normal) / c.distance_m, -1.0, 1.0));
      c.alpha_rad = std::max(ai, aj);
      const Eigen::Vector3d dn = s[j].normal - s[i].normal;
      const double len = dn.norm();
      c.closing = len > 1e-12 ? Eigen::Vector3d(dn / len) : Eigen::Vector3d(pij / c.distance_m);
      c.midpoint = 0.5 * (s[i].centroid + s[j].centroid);
      c.area_m2 = s[i].area_m2 + s[j].area_m2;
      c.weight = zeta0[i] * s[j].area_m2 / count[i] + zeta0[j] * s[i].area_m2 / count[j];
    }
  });
  return out;
}

double DefinitenessRamp(double value, double threshold, double ramp) {
  const double lo = threshold * (1 - ramp), hi = threshold * (1 + ramp);
  if (!(hi > lo)) return value >= threshold ? 1.0 : 0.0;
  return std::clamp((value - lo) / (hi - lo), 0.0, 1.0);
}

Eigen::Vector3d CanonicalDirection(const Eigen::Vector3d& u) {
  if (std::abs(u.z()) > 0.1) return u.z() < 0 ? Eigen::Vector3d(-u) : u;
  if (std::abs(u.x()) > 0.1) return u.x() < 0 ? Eigen::Vector3d(-u) : u;
  return u.y() < 0 ? Eigen::Vector3d(-u) : u;
}

CriterionSolution SolveCriterion(const std::vector<FacingCouple>& couples, const std::vector<double>& influence,
                                 const NgaOptions& o) {
  Eigen::Matrix3d m = Eigen::Matrix3d::Zero();
  double total = 0;
  for (std::size_t k = 0; k < couples.size(); ++k) {
    const double w = couples[k].weight * (influence.empty() ? 1.0 : influence[k]);
    if (w <= 0) continue;
    m.noalias() += w * couples[k].closing * couples[k].closing.transpose();
    total += w;
  }
  CriterionSolution s;
  s.total_weight = total;
  if (total <= 0) return s;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(m);
  s.eigenvalues = es.eigenvalues().cwiseMax(0.0);
  s.eigenvectors = es.eigenvectors();
  const double l1 = s.eigenvalues[0], l2 = s.eigenvalues[1], l3 = s.eigenvalues[2];
  s.eigen_gap = l3 > 0 ? std::clamp((l2 - l1) / l3, 0.0, 1.0) : 0.0;
  s.ill_defined = s.eigen_gap < o.ill_defined_gap;
  if (s.ill_defined && l3 > 0 && (l3 - l2) / l3 >= o.ill_defined_gap)
    s.free_plane_normal = CanonicalDirection(s.eigenvectors.col(2));
  s.direction = CanonicalDirection(s.eigenvectors.col(0).normalized());
  return s;
}

Positioning PositionAxes(const std::vector<MegaSurface>& surfaces, const std::vector<FacingCouple>& couples,
                         const std::vector<double>& influence, const Eigen::Vector3d& u, const NgaOptions& o) {
  Positioning pos;
  const double sin_t = std::sin(o.influent_deg * detail::kDeg);
  std::vector<double> w;
  for (std::size_t k = 0; k < couples.size(); ++k) {
    const double wk = couples[k].weight * (influence.empty() ? 1.0 : influence[k]);
    if (wk <= 0 || std::abs(u.dot(couples[k].closing)) > sin_t) continue;
    pos.influent.push_back(static_cast<int>(k));
    w.push_back(wk);
    pos.influent_weight += wk;
  }
  if (pos.influent.empty()) return pos;

  // Project the midpoints on the plane perpendicular to u; occupied grid cells connected through
  // their 8 neighbours form the classes.
  Eigen::Vector3d e1, e2;
  detail::PlaneBasis(u, &e1, &e2);
  const double h = o.cluster_radius_m;
  // Cells as sorted (key, member) pairs; a class is a connected set of occupied cells.
  struct Cell {
    int64_t x, y;
    int member;  // index into pos.influent
    bool operator<(const Cell& o) const { return x != o.x ? x < o.x : (y != o.y ? y < o.y : member < o.member); }
  };
  std::vector<Cell> cells;
  cells.reserve(pos.influent.size());
  for (std::size_t a = 0; a < pos.influent.size(); ++a) {
    const Eigen::Vector3d& mp = couples[pos.influent[a]].midpoint;
    cells.push_back({static_cast<int64_t>(std::floor(mp.dot(e1) / h)),
                     static_cast<int64_t>(std::floor(mp.dot(e2) / h)), static_cast<int>(a)});
  }
  std::sort(cells.begin(), cells.end());
  // Distinct occupied cells: [start[k], start[k + 1]) in `cells`.
  std::vector<int> start;
  for (int k = 0; k < static_cast<int>(cells.size()); ++k)
    if (k == 0 || cells[k].x != cells[k - 1].x || cells[k].y != cells[k - 1].y) start.push_back(k);
  const int ncell = static_cast<int>(start.size());
  start.push_back(static_cast<int>(cells.size()));
  auto find_cell = [&](int64_t x, int64_t y) {
    const Cell key{x, y, -1};
    const auto it = std::lower_bound(cells.begin(), cells.end(), key);
    if (it == cells.end() || it->x != x || it->y != y) return -1;
    const int k = static_cast<int>(it - cells.begin());
    return static_cast<int>(std::lower_bound(start.begin(), start.end() - 1, k) - start.begin());
  };
  std::vector<int> cell_class(ncell, -1);
  std::vector<std::vector<int>> members;  // indices into pos.influent
  for (int k0 = 0; k0 < ncell; ++k0) {
    if (cell_class[k0] >= 0) continue;
    const int cls = static_cast<int>(members.size());
    members.emplace_back();
    std::vector<int> stack{k0};
    cell_class[k0] = cls;
    while (!stack.empty()) {
      const int k = stack.back();
      stack.pop_back();
      for (int q = start[k]; q < start[k + 1]; ++q) members[cls].push_back(cells[q].member);
      const int64_t cx = cells[start[k]].x, cy = cells[start[k]].y;
      for (int64_t dx = -1; dx <= 1; ++dx)
        for (int64_t dy = -1; dy <= 1; ++dy) {
          if (!dx && !dy) continue;
          const int nb = find_cell(cx + dx, cy + dy);
          if (nb >= 0 && cell_class[nb] < 0) {
            cell_class[nb] = cls;
            stack.push_back(nb);
          }
        }
    }
  }

  std::vector<double> best_zeta(surfaces.size(), -1.0);  // per surface, within the class
  for (auto& mem : members) {
    std::sort(mem.begin(), mem.end());
    AxisClass c;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    for (int a : mem) {
      const FacingCouple& fc = couples[pos.influent[a]];
      c.couples.push_back(fc.id);
      c.weight += w[a];
      sum += w[a] * fc.midpoint;
      const double z = influence.empty() ? 1.0 : influence[fc.id];
      for (int sidx : {fc.i, fc.j}) best_zeta[sidx] = std::max(best_zeta[sidx], z);
    }
    for (int a : mem)
      for (int sidx : {couples[pos.influent[a]].i, couples[pos.influent[a]].j})
        if (best_zeta[sidx] >= 0) {
          c.area_m2 += surfaces[sidx].area_m2;
          c.effective_area_m2 += surfaces[sidx].area_m2 * best_zeta[sidx];
          best_zeta[sidx] = -1.0;
        }
    c.point = sum / c.weight;
    if (c.weight < o.min_class_fraction * pos.influent_weight) {
      ++pos.dropped_classes;
      continue;
    }
    pos.classes.push_back(std::move(c));
  }
  std::stable_sort(pos.classes.begin(), pos.classes.end(), [](const AxisClass& a, const AxisClass& b) {
    return a.effective_area_m2 != b.effective_area_m2 ? a.effective_area_m2 > b.effective_area_m2
                                                      : a.weight > b.weight;
  });
  return pos;
}

}  // namespace ngarig::planner
