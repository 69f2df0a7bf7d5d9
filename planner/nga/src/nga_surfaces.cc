// Step 1: mega-surfaces, finger-sized regions of near-parallel triangles.
#include <algorithm>
#include <numbers>
#include <cmath>
#include <numeric>
#include <cstdint>
#include <queue>

#include <spdlog/spdlog.h>

#include "nga_internal.h"
#include "ngarig/planner/nga.h"

namespace ngarig::planner {
namespace {

struct Region {
  double area = 0;
  Eigen::Vector3d sum_n = Eigen::Vector3d::Zero();   // sum of A n
  Eigen::Vector3d sum_c = Eigen::Vector3d::Zero();   // sum of A c
  std::vector<int> faces;
};

// See BuildMegaSurfaces: the normals averaged over a ball of radius r (same half-space only).
std::vector<Eigen::Vector3d> PadScaleNormals(const PreparedMesh& p, const std::vector<Eigen::Vector3d>& normals,
                                             double r) {
  const int nf = static_cast<int>(normals.size());
  Eigen::Vector3d lo = p.centroids[0];
  for (const auto& c : p.centroids) lo = lo.cwiseMin(c);
  const auto cell_of = [&](const Eigen::Vector3d& c) {
    return Eigen::Vector3i(static_cast<int>((c.x() - lo.x()) / r), static_cast<int>((c.y() - lo.y()) / r),
                           static_cast<int>((c.z() - lo.z()) / r));
  };
  // Cells are keyed x + X (y + Y z), X and Y one more than the largest index (so x + 1 never wraps).
  int64_t cx = 1, cy = 1;
  for (const auto& c : p.centroids) {
    const Eigen::Vector3i k = cell_of(c);
    cx = std::max<int64_t>(cx, k.x() + 2);
    cy = std::max<int64_t>(cy, k.y() + 2);
  }
  const auto key = [&](const Eigen::Vector3i& k) { return k.x() + cx * (k.y() + cy * k.z()); };
  std::vector<std::pair<int64_t, int>> order(nf);
  for (int f = 0; f < nf; ++f) order[f] = {key(cell_of(p.centroids[f])), f};
  std::sort(order.begin(), order.end());
  // Structure of arrays in cell order (so the inner loop vectorises): position, area-weighted
  // normal, unit normal.
  std::vector<float> px(nf), py(nf), pz(nf), ax(nf), ay(nf), az(nf), ux(nf), uy(nf), uz(nf);
  std::vector<int64_t> keys(nf);
  for (int k = 0; k < nf; ++k) {
    const int f = order[k].second;
    const Eigen::Vector3d& c = p.centroids[f];
    const Eigen::Vector3d an = p.areas[f] * normals[f];
    px[k] = static_cast<float>(c.x());
    py[k] = static_cast<float>(c.y());
    pz[k] = static_cast<float>(c.z());
    ax[k] = static_cast<float>(an.x());
    ay[k] = static_cast<float>(an.y());
    az[k] = static_cast<float>(an.z());
    ux[k] = static_cast<float>(normals[f].x());
    uy[k] = static_cast<float>(normals[f].y());
    uz[k] = static_cast<float>(normals[f].z());
    keys[k] = order[k].first;
  }
  const float r2 = static_cast<float>(r * r);
  std::vector<Eigen::Vector3d> out(nf);
  const int blocks = std::min(nf, 64);
  detail::ParallelTasks(blocks, [&](int b) {
    const int k0 = static_cast<int>(static_cast<int64_t>(nf) * b / blocks);
    const int k1 = static_cast<int>(static_cast<int64_t>(nf) * (b + 1) / blocks);
    int64_t last_key = -1;
    std::pair<int, int> ranges[9];  // per (dy, dz), the items of the cells x-1 .. x+1 (contiguous)
    for (int k = k0; k < k1; ++k) {
      if (keys[k] != last_key) {
        last_key = keys[k];
        const Eigen::Vector3i c = cell_of(p.centroids[order[k].second]);
        int n = 0;
        for (int dz = -1; dz <= 1; ++dz)
          for (int dy = -1; dy <= 1; ++dy) {
            if (c.y() + dy < 0 || c.z() + dz < 0) {
              ranges[n++] = {0, 0};
              continue;
            }
            const int64_t first = key(Eigen::Vector3i(std::max(c.x() - 1, 0), c.y() + dy, c.z() + dz));
            const int64_t final = key(Eigen::Vector3i(c.x() + 1, c.y() + dy, c.z() + dz));
            const auto lo_it = std::lower_bound(keys.begin(), keys.end(), first);
            const auto hi_it = std::upper_bound(lo_it, keys.end(), final);
            ranges[n++] = {static_cast<int>(lo_it - keys.begin()), static_cast<int>(hi_it - keys.begin())};
          }
      }
      const float qx = px[k], qy = py[k], qz = pz[k], nx = ux[k], ny = uy[k], nz = uz[k];
      float sx = 0, sy = 0, sz = 0;
      for (const auto& [i0, i1] : ranges)
        for (int i = i0; i < i1; ++i) {
          const float dx = px[i] - qx, dy = py[i] - qy, dz = pz[i] - qz;
          const bool in = (dx * dx + dy * dy + dz * dz <= r2) & (ux[i] * nx + uy[i] * ny + uz[i] * nz > 0.0f);
          const float w = in ? 1.0f : 0.0f;
          sx += w * ax[i];
          sy += w * ay[i];
          sz += w * az[i];
        }
      const int f = order[k].second;
      const Eigen::Vector3d sum(sx, sy, sz);
      const double len = sum.norm();
      out[f] = len > 0 ? Eigen::Vector3d(sum / len) : normals[f];
    }
  });
  return out;
}

}  // namespace

std::vector<MegaSurface> BuildMegaSurfaces(const PreparedMesh& p, const NgaOptions& o) {
  const int nf = static_cast<int>(p.mesh.faces.size());
  const double cos_par = std::cos(o.parallelism_deg * detail::kDeg);
  const double cap = o.pad_area_m2;
  const double max_r = o.max_patch_radius_m > 0 ? o.max_patch_radius_m : 1.2 * std::sqrt(cap / std::numbers::pi);
  const double max_r2 = max_r * max_r;

  // Growth normals: face normals averaged (area-weighted) over their edge neighbours, `passes`
  // times, so that scan noise does not break a smooth surface into slivers. The regions' own
  // normals are the mean of the true face normals.
  std::vector<Eigen::Vector3d> gn = p.normals;
  for (int pass = 0; pass < o.normal_smoothing; ++pass) {
    std::vector<Eigen::Vector3d> next(nf);
    for (int f = 0; f < nf; ++f) {
      Eigen::Vector3d sum = p.areas[f] * gn[f];
      for (int k = p.adj_start[f]; k < p.adj_start[f + 1]; ++k) {
        const int g = p.adj[k];
        // Only across soft edges: a box's sharp edges stay sharp.
        if (gn[g].dot(gn[f]) >= cos_par) sum += p.areas[g] * gn[g];
      }
      const double len = sum.norm();
      next[f] = len > 0 ? Eigen::Vector3d(sum / len) : gn[f];
    }
    gn = std::move(next);
  }
  // Growth normals at the finger-pad scale (normal_radius_m > 0): the area-weighted mean normal of
  // the faces whose centroids lie within the radius and that face the same half-space (so the far
  // side of a thin part does not cancel), so that a reconstructed surface's millimetre lumps do not
  // cut a smooth surface into slivers. Faces are binned in cubes of the radius's edge, sorted by
  // cube, and each face visits the 27 cubes around its own.
  if (o.normal_radius_m > 0 && nf > 0)
    gn = PadScaleNormals(p, gn, o.normal_radius_m);

  std::vector<int> order;
  order.reserve(nf);
  for (int f = 0; f < nf; ++f)
    if (p.areas[f] > 0 && p.normals[f].squaredNorm() > 0.5) order.push_back(f);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return p.areas[a] > p.areas[b]; });

  std::vector<int> label(nf, -1);
  std::vector<int> tried(nf, -1);  // region that last rejected the face
  std::vector<Region> regions;
  using Item = std::pair<double, int>;  // (squared distance to the seed, face)
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> heap;

  for (int seed : order) {
    if (label[seed] >= 0) continue;
    const int r = static_cast<int>(regions.size());
    Region reg;
    reg.area = p.areas[seed];
    reg.sum_n = p.areas[seed] * p.normals[seed];
    Eigen::Vector3d sum_gn = p.areas[seed] * gn[seed];  // growth normals' sum
    reg.sum_c = p.areas[seed] * p.centroids[seed];
    reg.faces.push_back(seed);
    label[seed] = r;
    const Eigen::Vector3d origin = p.centroids[seed];
    auto push_neighbours = [&](int f) {
      for (int k = p.adj_start[f]; k < p.adj_start[f + 1]; ++k) {
        const int g = p.adj[k];
        if (label[g] < 0 && tried[g] != r && p.areas[g] > 0 && p.normals[g].squaredNorm() > 0.5) {
          tried[g] = r;  // queued once per region
          heap.emplace((p.centroids[g] - origin).squaredNorm(), g);
        }
      }
    };
    push_neighbours(seed);
    while (!heap.empty() && reg.area < cap) {
      if (heap.top().first > max_r2) break;  // nearest first: the rest is farther still
      const int f = heap.top().second;
      heap.pop();
      if (label[f] >= 0) continue;
      if (reg.area + p.areas[f] > cap) continue;
      // Within the parallelism angle of the region's mean normal, and of its seed's (which keeps
      // the mean from drifting along a curved surface).
      const Eigen::Vector3d mean = sum_gn.normalized();
      if (gn[f].dot(mean) < cos_par || gn[f].dot(gn[seed]) < cos_par) continue;
      label[f] = r;
      reg.area += p.areas[f];
      reg.sum_n += p.areas[f] * p.normals[f];
      sum_gn += p.areas[f] * gn[f];
      reg.sum_c += p.areas[f] * p.centroids[f];
      reg.faces.push_back(f);
      push_neighbours(f);
    }
    while (!heap.empty()) heap.pop();
    regions.push_back(std::move(reg));
  }

  // Merge small leftovers into their most parallel neighbouring region (union-find over regions).
  const int nr = static_cast<int>(regions.size());
  std::vector<int> parent(nr);
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  if (o.min_patch_fraction > 0) {
    const double small = o.min_patch_fraction * cap, largest = (1 + o.min_patch_fraction) * cap;
    for (int r = 0; r < nr; ++r) {
      if (find(r) != r || regions[r].area >= small) continue;
      const Eigen::Vector3d nr_mean = regions[r].sum_n.normalized();
      int best = -1;
      double best_cos = cos_par;
      for (int f : regions[r].faces)
        for (int k = p.adj_start[f]; k < p.adj_start[f + 1]; ++k) {
          const int g = p.adj[k];
          if (label[g] < 0) continue;
          const int q = find(label[g]);
          if (q == r) continue;
          if (regions[q].area + regions[r].area > largest) continue;
          const Eigen::Vector3d qn = regions[q].sum_n.normalized();
          const double c = qn.dot(nr_mean);
          if (!(c > best_cos || (c == best_cos && best >= 0 && q < best))) continue;
          // Every face of the leftover must also be parallel to the receiving region.
          bool all = true;
          for (int h : regions[r].faces) all = all && gn[h].dot(qn) >= cos_par;
          if (all) {
            best_cos = c;
            best = q;
          }
        }
      if (best < 0) continue;
      Region& dst = regions[best];
      dst.area += regions[r].area;
      dst.sum_n += regions[r].sum_n;
      dst.sum_c += regions[r].sum_c;
      dst.faces.insert(dst.faces.end(), regions[r].faces.begin(), regions[r].faces.end());
      regions[r].faces.clear();
      parent[r] = best;
    }
  }

  std::vector<MegaSurface> out;
  out.reserve(nr);
  for (int r = 0; r < nr; ++r) {
    if (find(r) != r) continue;
    Region& reg = regions[r];
    MegaSurface s;
    s.area_m2 = reg.area;
    s.centroid = reg.sum_c / reg.area;
    const double len = reg.sum_n.norm();
    s.normal = len > 0 ? Eigen::Vector3d(reg.sum_n / len) : Eigen::Vector3d::UnitZ();
    std::sort(reg.faces.begin(), reg.faces.end());
    s.faces = std::move(reg.faces);
    out.push_back(std::move(s));
  }
  if (spdlog::should_log(spdlog::level::debug) && !out.empty()) {
    std::vector<double> a;
    for (const auto& m : out) a.push_back(m.area_m2 / cap);
    std::sort(a.begin(), a.end());
    const auto q = [&](double f) { return a[static_cast<std::size_t>(f * static_cast<double>(a.size() - 1))]; };
    spdlog::debug("mega-surfaces: {} from {} faces; area / pad: p10 {:.2f} p50 {:.2f} p90 {:.2f}", out.size(), nf, q(0.1),
                  q(0.5), q(0.9));
  }
  return out;
}

}  // namespace ngarig::planner
