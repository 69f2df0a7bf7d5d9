// The visual hull, coarse to fine (paper Fig. 11): cells of 2^L voxels are classified against every
// silhouette by the bounding rectangle of their projected corners and the masks' integral images:
// empty in one view -> gone; full in every view that sees them -> solid; otherwise split in eight.
// Voxels of the finest level are tested at their centres.
#include <atomic>
#include <cmath>
#include <mutex>
#include <spdlog/spdlog.h>

#include "ngarig/planner/reconstruction.h"
#include "parallel.h"
#include "view_set_impl.h"

namespace ngarig::planner {
namespace {

enum class CellState { kEmpty, kFull, kBoundary };
enum class ViewVerdict { kOutside, kEmpty, kFull, kPartial };

struct Cell {
  int level;
  int x, y, z;  // in cells of this level
};

// How one view sees the axis-aligned box [lo, lo + edge].
ViewVerdict Classify(const PreparedView& v, const Eigen::Vector3f& lo, float edge) {
  float u0, v0, w0;
  v.Project(lo.x(), lo.y(), lo.z(), u0, v0, w0);
  const float* P = v.Pf.data();
  const float ax[3] = {P[0] * edge, P[4] * edge, P[8] * edge};
  const float ay[3] = {P[1] * edge, P[5] * edge, P[9] * edge};
  const float az[3] = {P[2] * edge, P[6] * edge, P[10] * edge};
  float umin = 1e30f, umax = -1e30f, vmin = 1e30f, vmax = -1e30f;
  int behind = 0;
  for (int k = 0; k < 8; ++k) {
    const float hu = u0 + ((k & 1) ? ax[0] : 0.f) + ((k & 2) ? ay[0] : 0.f) + ((k & 4) ? az[0] : 0.f);
    const float hv = v0 + ((k & 1) ? ax[1] : 0.f) + ((k & 2) ? ay[1] : 0.f) + ((k & 4) ? az[1] : 0.f);
    const float hw = w0 + ((k & 1) ? ax[2] : 0.f) + ((k & 2) ? ay[2] : 0.f) + ((k & 4) ? az[2] : 0.f);
    if (hw <= 1e-6f) {
      ++behind;
      continue;
    }
    const float u = hu / hw, vv = hv / hw;
    umin = std::min(umin, u);
    umax = std::max(umax, u);
    vmin = std::min(vmin, vv);
    vmax = std::max(vmax, vv);
  }
  if (behind == 8) return ViewVerdict::kOutside;  // wholly behind the camera: no information
  if (behind > 0) return ViewVerdict::kPartial;   // straddles the camera's plane
  const int c0 = PixelIndex(umin), c1 = PixelIndex(umax), r0 = PixelIndex(vmin), r1 = PixelIndex(vmax);
  if (c1 < 0 || r1 < 0 || c0 >= v.w || r0 >= v.h) return ViewVerdict::kOutside;
  const int cc0 = std::max(c0, 0), cc1 = std::min(c1, v.w - 1), rr0 = std::max(r0, 0), rr1 = std::min(r1, v.h - 1);
  const int area = (cc1 - cc0 + 1) * (rr1 - rr0 + 1);
  const int ms = v.mask_sum.Count(cc0, rr0, cc1, rr1);
  const bool clipped = cc0 != c0 || cc1 != c1 || rr0 != r0 || rr1 != r1;
  if (!clipped && ms == area) return ViewVerdict::kFull;
  const int vs = v.valid_sum.Count(cc0, rr0, cc1, rr1);
  if (vs == 0) return ViewVerdict::kOutside;
  if (!clipped && ms == 0 && vs == area) return ViewVerdict::kEmpty;
  return ViewVerdict::kPartial;
}

// veto: views that must see the cell wholly as background to remove it (1: any one view, the plain
// hull; 2: a miss in one view's silhouette does not cut the hull). A lone empty verdict counts as no vote.
CellState ClassifyCell(const std::vector<PreparedView>& views, const Eigen::Vector3f& lo, float edge, int min_views,
                       int veto, std::size_t& projections) {
  int full = 0, seen = 0, empty = 0;
  bool partial = false;
  for (const auto& v : views) {
    if (!v.used) continue;
    ++projections;
    switch (Classify(v, lo, edge)) {
      case ViewVerdict::kEmpty:
        if (++empty >= veto) return CellState::kEmpty;
        break;
      case ViewVerdict::kFull: ++full; ++seen; break;
      case ViewVerdict::kPartial: partial = true; ++seen; break;
      case ViewVerdict::kOutside: break;
    }
  }
  // Fewer views than min_views can see any part of the cell: none of its voxels can be kept.
  if (seen < min_views) return CellState::kEmpty;
  if (partial) return CellState::kBoundary;
  return full >= min_views ? CellState::kFull : CellState::kEmpty;
}

// The finest test: the voxel's centre on the silhouette in every view whose (valid) image it lies in.
bool VoxelSolid(const std::vector<PreparedView>& views, const Eigen::Vector3f& c, int min_views, int veto,
                std::size_t& projections) {
  int seen = 0, outside = 0;
  for (const auto& v : views) {
    if (!v.used) continue;
    ++projections;
    float u, vv, w;
    v.Project(c.x(), c.y(), c.z(), u, vv, w);
    if (w <= 1e-6f) continue;
    const int x = PixelIndex(u / w), y = PixelIndex(vv / w);
    if (x < 0 || y < 0 || x >= v.w || y >= v.h) continue;
    if (!v.valid.at<uint8_t>(y, x)) continue;
    if (!v.mask.at<uint8_t>(y, x)) {
      if (++outside >= veto) return false;
      continue;
    }
    ++seen;
  }
  return seen >= min_views;
}

}  // namespace

VoxelGrid VisualHull(const ViewSet& set, const ReconstructionOptions& o, HullStats* stats) {
  o.Check();
  const auto& views = set.impl().views;
  const int threads = o.threads;
  int used = 0;
  for (const auto& v : views) used += v.used;
  if (used == 0)
    throw ReconstructionError("every silhouette is empty: no view sees the object (check the silhouette method and "
                              "its threshold, and that the object is in the frames)");
  if (used < std::max(2, o.min_views))
    throw InputError("reconstruction: " + std::to_string(used) + " view(s) see the object; a visual hull needs at least " +
                     std::to_string(std::max(2, o.min_views)) +
                     " (one view's silhouette is a cone without end: the region grew to metres and ran out of memory)");
  const int min_views =
      std::min(used, std::max(o.min_views, static_cast<int>(std::ceil(o.min_view_fraction * used - 1e-9))));
  const int veto = std::clamp(o.hull_veto_views, 1, std::max(1, used - min_views));
  const double s = o.voxel_m();
  const double ground = o.ground_margin_mm * 1e-3;
  Eigen::AlignedBox3d region = o.region.isEmpty() ? set.AutomaticRegion(o.ground_plane, ground) : o.region;
  if (o.ground_plane) region.min().z() = std::max(region.min().z(), ground);
  if (region.isEmpty() || !(region.sizes().array() > 0).all())
    throw ReconstructionError("the region to search is empty (below the plate?)");
  const int L = o.coarse_levels;
  const int scale = 1 << L;
  const double S = s * scale;
  Eigen::Vector3d corner;                // lower corner of fine voxel (0, 0, 0)
  std::vector<Cell> full;                // solid cells of any level
  std::vector<Eigen::Vector3i> voxels;   // solid finest voxels
  Eigen::AlignedBox3i box;               // of the solid voxels, finest indices
  std::atomic<std::size_t> projections{0}, tested{0};
  // The automatic region is a guess from the cameras: when the hull touches its side, the region
  // grows there by half its size and the hull is made again (at most three times).
  for (int attempt = 0;; ++attempt) {
    full.clear();
    voxels.clear();
    box.setEmpty();
    const Eigen::Vector3i n((region.sizes() / S).array().ceil().cast<int>().max(1));
    corner = region.min();
    const long long fine_total = static_cast<long long>(n.x()) * n.y() * n.z() * scale * scale * scale;
    if (fine_total > 4'000'000'000LL)
      throw InputError("reconstruction: the region " + std::to_string(region.sizes().x()) + " x " +
                       std::to_string(region.sizes().y()) + " x " + std::to_string(region.sizes().z()) +
                       " m at " + std::to_string(o.voxel_mm) + " mm voxels is too large; give a smaller region or larger voxels (--voxel-mm, and --max-voxel-px 0 to keep them)");
    spdlog::debug("hull: region ({:.3f} {:.3f} {:.3f})..({:.3f} {:.3f} {:.3f}), {} levels, {}x{}x{} top cells",
                  region.min().x(), region.min().y(), region.min().z(), region.max().x(), region.max().y(),
                  region.max().z(), L, n.x(), n.y(), n.z());

    std::vector<Cell> current;
    current.reserve(static_cast<std::size_t>(n.prod()));
    for (int z = 0; z < n.z(); ++z)
      for (int y = 0; y < n.y(); ++y)
        for (int x = 0; x < n.x(); ++x) current.push_back({L, x, y, z});
    std::mutex mu;
    for (int level = L; level >= 0 && !current.empty(); --level) {
      const double edge = s * (1 << level);
      std::vector<Cell> next;
      tested += current.size();
      ParallelRange(threads, current.size(), 256, [&](std::size_t b, std::size_t e) {
        std::vector<Cell> lf, ln;
        std::vector<Eigen::Vector3i> lv;
        std::size_t proj = 0;
        for (std::size_t i = b; i < e; ++i) {
          const Cell& c = current[i];
          const Eigen::Vector3d lo = corner + edge * Eigen::Vector3d(c.x, c.y, c.z);
          if (level == 0) {
            const Eigen::Vector3f centre = (lo + Eigen::Vector3d::Constant(0.5 * s)).cast<float>();
            if (VoxelSolid(views, centre, min_views, veto, proj)) lv.emplace_back(c.x, c.y, c.z);
            continue;
          }
          switch (ClassifyCell(views, lo.cast<float>(), static_cast<float>(edge), min_views, veto, proj)) {
            case CellState::kEmpty: break;
            case CellState::kFull: lf.push_back(c); break;
            case CellState::kBoundary:
              for (int k = 0; k < 8; ++k)
                ln.push_back({level - 1, 2 * c.x + (k & 1), 2 * c.y + ((k >> 1) & 1), 2 * c.z + ((k >> 2) & 1)});
              break;
          }
        }
        projections += proj;
        std::lock_guard lock(mu);
        full.insert(full.end(), lf.begin(), lf.end());
        next.insert(next.end(), ln.begin(), ln.end());
        voxels.insert(voxels.end(), lv.begin(), lv.end());
      });
      current = std::move(next);
    }
    if (full.empty() && voxels.empty())
      throw ReconstructionError("the visual hull is empty: the silhouettes have no common part (check the camera poses "
                                "and the masks, e.g. with the pictures in reconstruction/pictures)");
    // Bounding box in finest indices, then the dense grid around it.
    for (const auto& c : full) {
      const int k = 1 << c.level;
      box.extend(Eigen::Vector3i(c.x * k, c.y * k, c.z * k));
      box.extend(Eigen::Vector3i(c.x * k + k - 1, c.y * k + k - 1, c.z * k + k - 1));
    }
    for (const auto& v : voxels) box.extend(v);
    if (!o.region.isEmpty() || attempt == 3 || (full.empty() && voxels.empty())) break;
    const Eigen::Vector3i last = n * scale - Eigen::Vector3i::Ones();
    bool grown = false;
    const Eigen::Vector3d grow = 0.5 * region.sizes();
    for (int k = 0; k < 3; ++k) {
      if (box.min()(k) <= 0 && !(k == 2 && o.ground_plane)) {
        region.min()(k) -= grow(k);
        grown = true;
      }
      if (box.max()(k) >= last(k)) {
        region.max()(k) += grow(k);
        grown = true;
      }
    }
    if (!grown) break;
    spdlog::info("visual hull: the object touches the side of the automatic region; searching a larger one "
                 "({:.3f} x {:.3f} x {:.3f} m)", region.sizes().x(), region.sizes().y(), region.sizes().z());
  }
  const int pad = 1 + static_cast<int>(std::ceil(o.bbox_margin_mm * 1e-3 / s - 1e-9));
  const Eigen::Vector3i lo = box.min() - Eigen::Vector3i::Constant(pad);
  const Eigen::Vector3i dims = box.sizes() + Eigen::Vector3i::Constant(1 + 2 * pad);
  // The dense grid (and colouring's per-voxel arrays, ~20 bytes a voxel) must fit: a hull from a few
  // views is a long cone (3 Middlebury views: 1.9 x 1.9 x 2.8 m, bad_alloc after 25 s, issue #22).
  const long long grid_voxels = static_cast<long long>(dims.x()) * dims.y() * dims.z();
  if (grid_voxels > kMaxGridVoxels)
    throw InputError("reconstruction: the visual hull spans " + std::to_string(dims.x() * s) + " x " +
                     std::to_string(dims.y() * s) + " x " + std::to_string(dims.z() * s) + " m, " +
                     std::to_string(grid_voxels) + " voxels of " + std::to_string(o.voxel_mm) + " mm (at most " +
                     std::to_string(kMaxGridVoxels) + "): with " + std::to_string(used) +
                     " views the silhouettes do not bound the object; give more views, a region (--region) or larger voxels (--voxel-mm, and --max-voxel-px 0 to keep them)");
  VoxelGrid grid(corner + s * (lo.cast<double>() + Eigen::Vector3d::Constant(0.5)), s, dims);
  for (const auto& c : full) {
    const int k = 1 << c.level;
    for (int z = 0; z < k; ++z)
      for (int y = 0; y < k; ++y)
        for (int x = 0; x < k; ++x)
          grid.occupied[grid.Index(c.x * k + x - lo.x(), c.y * k + y - lo.y(), c.z * k + z - lo.z())] = 1;
  }
  for (const auto& v : voxels) grid.occupied[grid.Index(v.x() - lo.x(), v.y() - lo.y(), v.z() - lo.z())] = 1;
  if (stats) {
    stats->region = region;
    stats->bbox = grid.SolidBounds();
    stats->cells_tested = tested;
    stats->projections = projections;
    stats->voxels = grid.Count();
    stats->grid_voxels = grid.size();
  }
  return grid;
}

}  // namespace ngarig::planner
