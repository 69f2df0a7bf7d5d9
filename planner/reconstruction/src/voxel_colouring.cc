// Voxel colouring with item buffers (Generalized Voxel Coloring, Culbertson, Malzbender & Slabaugh
// 1999): visibility for cameras all around the object. Each pass renders the surface voxels into
// every view (per pixel the nearest voxel's id), tests every surface voxel with the pixels it owns in
// the views that see it (eq. (4) of the paper), and carves the inconsistent ones. The visibility the
// buffers give is a subset of the true one while the model still contains the object, and a voxel
// inconsistent in a subset of its views is inconsistent in all, so carving a whole pass at once is safe.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <spdlog/spdlog.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <memory>
#include <tuple>
#include <utility>

#include "ngarig/planner/reconstruction.h"
#include "parallel.h"
#include "silhouette_rays.h"
#include "view_set_impl.h"

namespace ngarig::planner {
namespace {

constexpr uint32_t kNone = std::numeric_limits<uint32_t>::max();

// Per view, per pixel of the region the grid projects to: the nearest surface voxel and its depth.
// After the first pass only the tiles (kTile x kTile pixels) that carved voxels covered are rendered
// again: elsewhere nothing in front changed.
constexpr int kTile = 8;

// A footprint as kept per view and per voxel (item buffers are re-rendered from these).
struct PackedFootprint {
  int16_t x0 = 0, x1 = -1, y0 = 0, y1 = -1;
  float depth = 0;
  bool ok() const { return x0 <= x1 && y0 <= y1; }
};

// An entry of a tile's list: a slot (its voxel slot_voxel_[slot], its footprint in the view's
// footprint array). Only the slot: every surface voxel is listed in every view, and with the
// footprint inline the lists were the largest part of the memory at 1 mm (issue #16's large workload).
using TileEntry = uint32_t;

struct ItemBuffer {
  cv::Rect roi;                // pixels covered (image coordinates)
  std::vector<uint32_t> id;    // roi.width * roi.height, kNone where no voxel
  std::vector<uint32_t> prev;  // the previous pass's ids (to find the voxels whose pixels changed)
  std::vector<float> depth;
  int tiles_x = 0, tiles_y = 0;
  std::vector<uint8_t> tile_dirty;  // tiles_x * tiles_y
  std::vector<std::vector<TileEntry>> tile_slots;  // per tile, the slots whose footprints touch it
  bool rendered = false;            // the first (full) render was made
  std::size_t At(int x, int y) const {
    return static_cast<std::size_t>(y - roi.y) * static_cast<std::size_t>(roi.width) + static_cast<std::size_t>(x - roi.x);
  }
  std::size_t Tile(int x, int y) const {
    return static_cast<std::size_t>((y - roi.y) / kTile) * static_cast<std::size_t>(tiles_x) +
           static_cast<std::size_t>((x - roi.x) / kTile);
  }
};

// The square of pixels a voxel covers in a view: its centre's projection +- r (pixels), clipped.
struct Footprint {
  int x0, x1, y0, y1;
  float depth;
  bool ok;
};

Footprint FootprintOf(const PreparedView& v, const cv::Rect& roi, const Eigen::Vector3f& c, float half_edge_px_at_1m) {
  float u, vv, w;
  v.Project(c.x(), c.y(), c.z(), u, vv, w);
  Footprint f{0, -1, 0, -1, w, false};
  if (w <= 1e-4f) return f;
  u /= w;
  vv /= w;
  const float r = half_edge_px_at_1m / w;
  f.x0 = std::max(roi.x, static_cast<int>(std::floor(u - r + 0.5f)));
  f.x1 = std::min(roi.x + roi.width - 1, static_cast<int>(std::floor(u + r + 0.5f)));
  f.y0 = std::max(roi.y, static_cast<int>(std::floor(vv - r + 0.5f)));
  f.y1 = std::min(roi.y + roi.height - 1, static_cast<int>(std::floor(vv + r + 0.5f)));
  f.ok = f.x0 <= f.x1 && f.y0 <= f.y1;
  return f;
}

PackedFootprint Pack(const Footprint& f) {
  PackedFootprint p;
  if (!f.ok) return p;
  p.x0 = static_cast<int16_t>(f.x0);
  p.x1 = static_cast<int16_t>(f.x1);
  p.y0 = static_cast<int16_t>(f.y0);
  p.y1 = static_cast<int16_t>(f.y1);
  p.depth = f.depth;
  return p;
}

struct Moments {
  double n = 0;
  double sum[3] = {0, 0, 0};
  double sq[3] = {0, 0, 0};
};

struct Verdict {
  bool tested = false;
  bool consistent = true;
  double deviation = 0;
  double texture = 0;
  double between = 0;
  double robust = 0;
  double measured = 0;  // the one the options test
  int views = 0;
  int pixels = 0;
  uint32_t colour = 0;
  std::vector<VoxelConsistency::ViewSample> samples;  // want_samples_ only
};

class Colouring {
 public:
  Colouring(VoxelGrid& grid, const ViewSet& set, const ReconstructionOptions& o)
      : g_(grid), views_(set.impl().views), o_(o), buffers_(views_.size()) {
    // Splat half width: half the voxel's edge seen from 1 m, widened a little so neighbouring voxels
    // close every gap (over-occlusion only shrinks visibility, which keeps the carving safe).
    for (const auto& v : views_) half_.push_back(static_cast<float>(0.5 * g_.voxel_m * v.f * 1.15));
    const Eigen::Vector3d lo = g_.origin - Eigen::Vector3d::Constant(g_.voxel_m);
    const Eigen::Vector3d hi = g_.origin + g_.voxel_m * g_.dims.cast<double>();
    for (std::size_t i = 0; i < views_.size(); ++i) {
      const auto& v = views_[i];
      // The pixels the grid's box can reach (all of the image if a corner is behind the camera).
      float u0 = 1e30f, u1 = -1e30f, v0 = 1e30f, v1 = -1e30f;
      bool behind = false;
      for (int k = 0; k < 8; ++k) {
        const Eigen::Vector3f p((k & 1 ? hi : lo).x(), (k & 2 ? hi : lo).y(), (k & 4 ? hi : lo).z());
        float hu, hv, hw;
        v.Project(p.x(), p.y(), p.z(), hu, hv, hw);
        if (hw <= 1e-4f) {
          behind = true;
          break;
        }
        u0 = std::min(u0, hu / hw);
        u1 = std::max(u1, hu / hw);
        v0 = std::min(v0, hv / hw);
        v1 = std::max(v1, hv / hw);
      }
      cv::Rect roi(0, 0, v.w, v.h);
      if (!behind) {
        const int m = 3;
        const int x0 = std::max(0, static_cast<int>(std::floor(std::max(u0, -1e6f))) - m);
        const int y0 = std::max(0, static_cast<int>(std::floor(std::max(v0, -1e6f))) - m);
        const int x1 = std::min(v.w - 1, static_cast<int>(std::ceil(std::min(u1, 1e6f))) + m);
        const int y1 = std::min(v.h - 1, static_cast<int>(std::ceil(std::min(v1, 1e6f))) + m);
        roi = x1 >= x0 && y1 >= y0 ? cv::Rect(x0, y0, x1 - x0 + 1, y1 - y0 + 1) : cv::Rect(0, 0, 0, 0);
      }
      auto& b = buffers_[i];
      b.roi = roi;
      const std::size_t n = static_cast<std::size_t>(roi.width) * static_cast<std::size_t>(roi.height);
      b.id.assign(n, kNone);
      b.prev.assign(n, kNone);
      b.depth.assign(n, std::numeric_limits<float>::infinity());
      b.tiles_x = (roi.width + kTile - 1) / kTile;
      b.tiles_y = (roi.height + kTile - 1) / kTile;
      b.tile_dirty.assign(static_cast<std::size_t>(b.tiles_x) * static_cast<std::size_t>(b.tiles_y), 0);
      b.tile_slots.assign(b.tile_dirty.size(), {});
    }
    surface_flag_.assign(g_.size(), 0);
    slot_.assign(g_.size(), kNone);
    footprints_.resize(views_.size());
    for (const uint32_t i : g_.SurfaceVoxels()) {
      AddSlot(i);
      surface_.push_back(i);
      surface_flag_[i] = 1;
      St(i).dirty = 1;
    }
    if (o_.max_carve_depth_mm > 0) ComputeDepthLimit();
    if (o_.threads > 0) arena_ = std::make_unique<tbb::task_arena>(o_.threads);
  }

  const std::vector<uint32_t>& surface() const { return surface_; }

  template <typename F>
  void Run(F&& f) {
    if (arena_) arena_->execute(f);
    else f();
  }

  // Re-renders the item buffers (the first time all of them, then the tiles that carved voxels
  // covered); marks dirty the voxels whose pixels changed.
  void RenderBuffers() {
    std::vector<std::vector<uint32_t>> changed(views_.size());
    Run([&] {
      tbb::parallel_for(0, static_cast<int>(views_.size()), [&](int vi) {
        const auto& v = views_[static_cast<std::size_t>(vi)];
        auto& b = buffers_[static_cast<std::size_t>(vi)];
        const float half = half_[static_cast<std::size_t>(vi)];
        auto& ch = changed[static_cast<std::size_t>(vi)];
        // Footprints of the voxels that became surface voxels since the last render.
        auto& fp = footprints_[static_cast<std::size_t>(vi)];
        const std::size_t first_new = fp.size();
        for (std::size_t k = first_new; k < slot_voxel_.size(); ++k) {
          const Eigen::Vector3i c = g_.Coord(slot_voxel_[k]);
          fp.push_back(Pack(FootprintOf(v, b.roi, g_.Centre(c.x(), c.y(), c.z()).cast<float>(), half)));
        }
        auto for_tiles = [&b](const PackedFootprint& f, auto&& fn) {
          if (!f.ok()) return;
          for (int ty = (f.y0 - b.roi.y) / kTile; ty <= (f.y1 - b.roi.y) / kTile; ++ty)
            for (int tx = (f.x0 - b.roi.x) / kTile; tx <= (f.x1 - b.roi.x) / kTile; ++tx)
              fn(static_cast<std::size_t>(ty) * static_cast<std::size_t>(b.tiles_x) + static_cast<std::size_t>(tx));
        };
        if (!b.rendered) {
          // The first lists hold every surface voxel: sized exactly (growing them by doubling kept
          // half again as much memory, the largest part of the colouring's at 1 mm).
          std::vector<uint32_t> count(b.tile_slots.size(), 0);
          for (std::size_t k = first_new; k < fp.size(); ++k) for_tiles(fp[k], [&](std::size_t t) { ++count[t]; });
          for (std::size_t t = 0; t < count.size(); ++t) b.tile_slots[t].reserve(count[t]);
        }
        for (std::size_t k = first_new; k < fp.size(); ++k)
          for_tiles(fp[k], [&](std::size_t t) { b.tile_slots[t].push_back(static_cast<uint32_t>(k)); });
        if (!b.rendered) {
          b.rendered = true;
          b.id.swap(b.prev);
          std::fill(b.id.begin(), b.id.end(), kNone);
          std::fill(b.depth.begin(), b.depth.end(), std::numeric_limits<float>::infinity());
          for (std::size_t k = 0; k < fp.size(); ++k) {
            const PackedFootprint f = fp[k];
            if (!slot_alive_[k] || !f.ok()) continue;
            const uint32_t id = slot_voxel_[k];
            for (int y = f.y0; y <= f.y1; ++y) {
              const std::size_t row = b.At(f.x0, y);
              for (int x = 0; x <= f.x1 - f.x0; ++x) {
                const std::size_t p = row + static_cast<std::size_t>(x);
                if (f.depth < b.depth[p]) {
                  b.depth[p] = f.depth;
                  b.id[p] = id;
                }
              }
            }
          }
          for (std::size_t p = 0; p < b.id.size(); ++p)
            if (b.id[p] != b.prev[p]) {
              if (b.id[p] != kNone) ch.push_back(b.id[p]);
              if (b.prev[p] != kNone) ch.push_back(b.prev[p]);
            }
          return;
        }
        // The tiles the voxels carved since the last render covered.
        bool any = false;
        for (const uint32_t id : carved_) {
          const PackedFootprint f = fp[slot_[id]];
          if (!f.ok()) continue;
          for_tiles(f, [&](std::size_t t) { b.tile_dirty[t] = 1; });
          any = true;
        }
        if (!any) return;
        auto tile_rows = [&](std::size_t t, auto&& fn) {
          const int tx = static_cast<int>(t % static_cast<std::size_t>(b.tiles_x));
          const int ty = static_cast<int>(t / static_cast<std::size_t>(b.tiles_x));
          const int x0 = b.roi.x + tx * kTile, y0 = b.roi.y + ty * kTile;
          const int x1 = std::min(x0 + kTile, b.roi.x + b.roi.width), y1 = std::min(y0 + kTile, b.roi.y + b.roi.height);
          for (int y = y0; y < y1; ++y) fn(b.At(x0, y), b.At(x1 - 1, y) + 1);
        };
        for (std::size_t t = 0; t < b.tile_dirty.size(); ++t) {
          if (!b.tile_dirty[t]) continue;
          tile_rows(t, [&](std::size_t p0, std::size_t p1) {
            std::copy(b.id.begin() + static_cast<long>(p0), b.id.begin() + static_cast<long>(p1), b.prev.begin() + static_cast<long>(p0));
            std::fill(b.id.begin() + static_cast<long>(p0), b.id.begin() + static_cast<long>(p1), kNone);
            std::fill(b.depth.begin() + static_cast<long>(p0), b.depth.begin() + static_cast<long>(p1),
                      std::numeric_limits<float>::infinity());
          });
        }
        // Every live voxel whose footprint touches a dirty tile, drawn into that tile.
        for (std::size_t t = 0; t < b.tile_dirty.size(); ++t) {
          if (!b.tile_dirty[t]) continue;
          const int tx = static_cast<int>(t % static_cast<std::size_t>(b.tiles_x));
          const int ty = static_cast<int>(t / static_cast<std::size_t>(b.tiles_x));
          const int X0 = b.roi.x + tx * kTile, Y0 = b.roi.y + ty * kTile;
          const int X1 = std::min(X0 + kTile, b.roi.x + b.roi.width) - 1, Y1 = std::min(Y0 + kTile, b.roi.y + b.roi.height) - 1;
          auto& list = b.tile_slots[t];
          std::size_t keep = 0;
          for (const TileEntry slot : list) {
            if (!slot_alive_[slot]) continue;  // carved: dropped from the list
            list[keep++] = slot;
            const PackedFootprint f = fp[slot];
            const uint32_t id = slot_voxel_[slot];
            const int x0 = std::max<int>(f.x0, X0), x1 = std::min<int>(f.x1, X1);
            const int y0 = std::max<int>(f.y0, Y0), y1 = std::min<int>(f.y1, Y1);
            for (int y = y0; y <= y1; ++y) {
              const std::size_t row = b.At(x0, y);
              for (int x = 0; x <= x1 - x0; ++x) {
                const std::size_t p = row + static_cast<std::size_t>(x);
                if (f.depth < b.depth[p]) {
                  b.depth[p] = f.depth;
                  b.id[p] = id;
                }
              }
            }
          }
          list.resize(keep);
        }
        for (std::size_t t = 0; t < b.tile_dirty.size(); ++t) {
          if (!b.tile_dirty[t]) continue;
          b.tile_dirty[t] = 0;
          tile_rows(t, [&](std::size_t p0, std::size_t p1) {
            for (std::size_t p = p0; p < p1; ++p)
              if (b.id[p] != b.prev[p]) {
                if (b.id[p] != kNone) ch.push_back(b.id[p]);
                if (b.prev[p] != kNone) ch.push_back(b.prev[p]);
              }
          });
        }
      });
    });
    carved_.clear();
    for (const auto& ch : changed)
      for (const uint32_t i : ch)
        if (surface_flag_[i]) St(i).dirty = 1;
  }

  // Tests the dirty surface voxels (all of them on the first pass); colours the ones kept; returns
  // the inconsistent ones when carving.
  std::vector<uint32_t> Pass(bool carve, std::size_t& tests) {
    std::vector<uint32_t> todo;
    for (const uint32_t i : surface_)
      if (St(i).dirty) todo.push_back(i);
    std::vector<Verdict> verdicts(todo.size());
    Run([&] {
      tbb::parallel_for(tbb::blocked_range<std::size_t>(0, todo.size(), 256), [&](const tbb::blocked_range<std::size_t>& r) {
        for (std::size_t i = r.begin(); i < r.end(); ++i) verdicts[i] = Test(todo[i]);
      });
    });
    for (std::size_t k = 0; k < todo.size(); ++k) {
      const uint32_t i = todo[k];
      const Verdict& v = verdicts[k];
      St(i).dirty = 0;
      tests += v.tested;
      St(i).state = !v.tested ? 0 : v.consistent ? 1 : 2;
      St(i).tested = v.tested;
      St(i).deviation = static_cast<float>(v.measured);
      if (v.consistent || !v.tested) g_.colour[i] = v.colour;
      else St(i).pending_colour = v.colour;
    }
    std::vector<uint32_t> bad;
    if (!carve) {
      for (const uint32_t i : surface_)
        if (St(i).state == 2) g_.colour[i] = St(i).pending_colour;
      return bad;
    }
    // Carve the inconsistent voxels that enough of their tested surface neighbours agree with: an
    // inconsistent voxel among consistent ones (a texture edge seen with parallax, a highlight) stays.
    for (const uint32_t i : surface_) {
      if (St(i).state != 2) continue;
      if (!Carvable(i)) {
        g_.colour[i] = St(i).pending_colour;
        continue;
      }
      int agree = 0, known = 0;
      const Eigen::Vector3i c = g_.Coord(i);
      for (int dz = -1; dz <= 1; ++dz)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx) {
            if (!dx && !dy && !dz) continue;
            const int x = c.x() + dx, y = c.y() + dy, z = c.z() + dz;
            if (!g_.Inside(x, y, z)) continue;
            const std::size_t j = g_.Index(x, y, z);
            if (!surface_flag_[j] || St(j).state == 0) continue;
            ++known;
            agree += St(j).state == 2;
          }
      if (known == 0 || agree >= o_.min_support * known) bad.push_back(i);
      else g_.colour[i] = St(i).pending_colour;
    }
    return bad;
  }

  // Final surface voxels the last test judged, and those of them it found inconsistent.
  std::pair<std::size_t, std::size_t> FinalState() const {
    std::size_t tested = 0, bad = 0;
    for (const uint32_t i : surface_) {
      tested += St(i).state != 0;
      bad += St(i).state == 2;
    }
    return {tested, bad};
  }

  double MeanDeviation() const {
    double s = 0;
    std::size_t n = 0;
    for (const uint32_t i : surface_)
      if (St(i).tested) {
        s += St(i).deviation;
        ++n;
      }
    return n ? s / static_cast<double>(n) : 0.0;
  }

  // Outward normal of the solid at voxel c: minus the gradient of the occupancy over 3x3x3.
  Eigen::Vector3f Normal(const Eigen::Vector3i& c) const {
    Eigen::Vector3f n = Eigen::Vector3f::Zero();
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx)
          if (!g_.At(c.x() + dx, c.y() + dy, c.z() + dz)) n += Eigen::Vector3f(dx, dy, dz);
    const float l = n.norm();
    return l > 0 ? Eigen::Vector3f(n / l) : Eigen::Vector3f::Zero();
  }

  Verdict Test(uint32_t id) const {
    const Eigen::Vector3i c = g_.Coord(id);
    const Eigen::Vector3f centre = g_.Centre(c.x(), c.y(), c.z()).cast<float>();
    const Eigen::Vector3f normal = o_.max_view_angle_deg < 90 ? Normal(c) : Eigen::Vector3f::Zero();
    const float min_cos = static_cast<float>(std::cos(o_.max_view_angle_deg * 3.14159265358979 / 180));
    Moments per[64];
    std::vector<Moments> per_many;
    Moments* pv = per;
    if (views_.size() > 64) {
      per_many.resize(views_.size());
      pv = per_many.data();
    }
    Moments total;
    int seen = 0;
    for (std::size_t vi = 0; vi < views_.size(); ++vi) {
      const auto& v = views_[vi];
      Moments& m = pv[vi];
      m = Moments{};
      const auto& b = buffers_[vi];
      const PackedFootprint f = footprints_[vi][slot_[id]];
      if (!f.ok()) continue;
      for (int y = f.y0; y <= f.y1; ++y) {
        const std::size_t row = b.At(f.x0, y);
        const auto* px = v.image.ptr<cv::Vec3b>(y);
        const auto* mk = v.colour_mask.ptr<uint8_t>(y);
        for (int x = f.x0; x <= f.x1; ++x) {
          if (b.id[row + static_cast<std::size_t>(x - f.x0)] != id || !mk[x]) continue;
          m.n += 1;
          for (int k = 0; k < 3; ++k) {
            const double val = px[x][k];
            m.sum[k] += val;
            m.sq[k] += val * val;
          }
        }
      }
      if (m.n <= 0) continue;
      total.n += m.n;
      for (int k = 0; k < 3; ++k) total.sum[k] += m.sum[k];
      // Views that see the surface here at a grazing angle take no part in the test (their footprint
      // smears the texture along the surface).
      if (normal.squaredNorm() > 0) {
        const Eigen::Vector3f to_cam = (v.centre.cast<float>() - centre).normalized();
        if (normal.dot(to_cam) < min_cos) {
          m.n = -m.n;  // seen, colours it, but is not tested
          continue;
        }
      }
      ++seen;
    }
    Verdict out;
    if (want_samples_) {
      for (std::size_t vi = 0; vi < views_.size(); ++vi) {
        const Moments& m = pv[vi];
        if (m.n == 0) continue;
        VoxelConsistency::ViewSample vs;
        vs.view = static_cast<int>(vi);
        const double n = std::abs(m.n);
        vs.pixels = static_cast<int>(n);
        for (int k = 0; k < 3; ++k) {
          vs.mean[k] = static_cast<float>(m.sum[k] / n);
          vs.sd[k] = static_cast<float>(std::sqrt(std::max(0.0, m.sq[k] / n - (m.sum[k] / n) * (m.sum[k] / n))));
        }
        const Eigen::Vector3f nrm = Normal(c);
        vs.cos_view = nrm.dot((views_[vi].centre.cast<float>() - centre).normalized());
        out.samples.push_back(vs);
      }
    }
    if (total.n > 0) {
      // The voxel's colour: the mean of its pixels (BGR -> 0xRRGGBB).
      auto ch = [&](int k) { return static_cast<uint32_t>(std::lround(std::clamp(total.sum[k] / total.n, 0.0, 255.0))); };
      out.colour = (1u << 24) | (ch(2) << 16) | (ch(1) << 8) | ch(0);
    }
    out.views = seen;
    double tested_px = 0;
    for (std::size_t vi = 0; vi < views_.size(); ++vi) tested_px += std::max(0.0, pv[vi].n);
    out.pixels = static_cast<int>(tested_px);
    if (seen < o_.min_views || tested_px < o_.min_footprint_px) return out;
    // Per-view scale to the common mean brightness (normalise_shading), then eq. (4): per channel
    // sqrt(E[C^2] - E[C]^2) over all the footprint's pixels in all the views that see the voxel.
    double mean_brightness = 0;
    for (std::size_t vi = 0; vi < views_.size(); ++vi)
      if (pv[vi].n > 0) mean_brightness += (pv[vi].sum[0] + pv[vi].sum[1] + pv[vi].sum[2]) / (3 * pv[vi].n);
    mean_brightness /= seen;
    Moments all;
    double texture = 0;
    struct ViewMean {
      double c[3];
    };
    ViewMean means_small[64], raw_small[64];
    std::vector<ViewMean> means_many, raw_many;
    ViewMean* means = means_small;
    ViewMean* raw = raw_small;
    if (views_.size() > 64) {
      means_many.resize(views_.size());
      raw_many.resize(views_.size());
      means = means_many.data();
      raw = raw_many.data();
    }
    int nm = 0;
    for (std::size_t vi = 0; vi < views_.size(); ++vi) {
      const Moments& m = pv[vi];
      if (m.n <= 0) continue;
      double k = 1.0;
      if (o_.normalise_shading) {
        const double b = (m.sum[0] + m.sum[1] + m.sum[2]) / (3 * m.n);
        k = b > 1.0 ? mean_brightness / b : 1.0;
      }
      all.n += m.n;
      double view_dev = 0;
      for (int c2 = 0; c2 < 3; ++c2) {
        all.sum[c2] += k * m.sum[c2];
        all.sq[c2] += k * k * m.sq[c2];
        const double mu = m.sum[c2] / m.n;
        view_dev += k * std::sqrt(std::max(0.0, m.sq[c2] / m.n - mu * mu));
        means[nm].c[c2] = k * mu;
        raw[nm].c[c2] = mu;
      }
      ++nm;
      texture += view_dev;
    }
    texture /= seen;
    double d = 0;
    for (int c2 = 0; c2 < 3; ++c2) {
      const double mu = all.sum[c2] / all.n;
      d += std::sqrt(std::max(0.0, all.sq[c2] / all.n - mu * mu));
    }
    // The spread of the per-view means, all of them and (robust) the closest 75 % to their median.
    auto spread = [&](const ViewMean* mv, int n) {
      double r = 0;
      for (int c2 = 0; c2 < 3; ++c2) {
        double s1 = 0, s2 = 0;
        for (int i = 0; i < n; ++i) {
          s1 += mv[i].c[c2];
          s2 += mv[i].c[c2] * mv[i].c[c2];
        }
        const double mu = s1 / n;
        r += std::sqrt(std::max(0.0, s2 / n - mu * mu));
      }
      return r;
    };
    // Highlights (exclude_highlights): the light stays with the room while the object turns, so a
    // specular highlight lies on a surface point in some views only. It adds the light's colour to
    // the diffuse one: the view's raw mean is brighter than the views' median in every channel by
    // about the same amount. Up to a quarter of the views that look like that (the strongest first)
    // are left out of the spread. A texture difference is not achromatic (orange against cream),
    // and a shading difference scales the colour, so neither looks like a highlight unless the
    // surface is grey.
    int nt = nm;
    // Per channel, the median of n view means (a per-thread buffer: this runs for every voxel).
    auto channel_medians = [](const ViewMean* mv, int n, double med[3]) {
      thread_local std::vector<double> tmp;
      tmp.resize(static_cast<std::size_t>(n));
      for (int c2 = 0; c2 < 3; ++c2) {
        for (int i = 0; i < n; ++i) tmp[static_cast<std::size_t>(i)] = mv[i].c[c2];
        std::nth_element(tmp.begin(), tmp.begin() + n / 2, tmp.end());
        med[c2] = tmp[static_cast<std::size_t>(n / 2)];
      }
    };
    if (o_.exclude_highlights && nm >= 4) {
      double med[3];
      channel_medians(raw, nm, med);
      thread_local std::vector<std::pair<double, int>> lit;
      lit.clear();
      for (int i = 0; i < nm; ++i) {
        double lo = 1e9, hi = -1e9, sum = 0;
        for (int c2 = 0; c2 < 3; ++c2) {
          const double rise = raw[i].c[c2] - med[c2];
          lo = std::min(lo, rise);
          hi = std::max(hi, rise);
          sum += rise;
        }
        constexpr double kMinLevels = 6.0;     // above noise and 8-bit quantisation
        constexpr double kAchromatic = 0.4;    // the smallest channel's rise over the largest's
        if (lo >= kMinLevels && lo >= kAchromatic * hi) lit.emplace_back(sum, i);
      }
      std::sort(lit.begin(), lit.end(), std::greater<>());
      lit.resize(std::min<std::size_t>(lit.size(), static_cast<std::size_t>(nm / 4)));
      if (!lit.empty()) {
        // Keep the others in order: at most a quarter of the views go, so a scan of the list is cheap.
        nt = 0;
        for (int i = 0; i < nm; ++i)
          if (std::none_of(lit.begin(), lit.end(), [i](const auto& l) { return l.second == i; })) means[nt++] = means[i];
      }
    }
    out.between = spread(means, nt);
    if (o_.measure == ConsistencyMeasure::kRobust || want_all_) {
      double med[3];
      channel_medians(means, nt, med);
      std::sort(means, means + nt, [&](const ViewMean& a, const ViewMean& b) {
        auto dist = [&](const ViewMean& m) {
          return std::abs(m.c[0] - med[0]) + std::abs(m.c[1] - med[1]) + std::abs(m.c[2] - med[2]);
        };
        return dist(a) < dist(b);
      });
      out.robust = spread(means, std::max(2, (3 * nt + 3) / 4));
    }
    double threshold = o_.threshold + (o_.adaptive_threshold ? o_.adaptive_gain * texture : 0.0);
    // Darker than the reference in its views: the texture's contrast is smaller by the same factor.
    if (o_.threshold_brightness_ref > 0 && mean_brightness < o_.threshold_brightness_ref)
      threshold *= std::max(o_.threshold_dark_floor, mean_brightness / o_.threshold_brightness_ref);
    out.tested = true;
    out.deviation = d;
    out.texture = texture;
    const double measured = o_.measure == ConsistencyMeasure::kPixels      ? d
                            : o_.measure == ConsistencyMeasure::kViewMeans ? out.between
                                                                           : out.robust;
    out.measured = measured;
    out.consistent = measured < threshold;
    return out;
  }

  // Of the voxels to carve, the ones whose removal, one after the other in this order, keeps the
  // solid's topology (with `topology`) and leaves every silhouette pixel's ray a solid voxel (with
  // `rays`); the others stay (coloured) and are tried again after the next pass.
  std::vector<uint32_t> Admissible(const std::vector<uint32_t>& bad, bool topology, const SilhouetteRays* rays,
                                   std::size_t& kept_topology, std::size_t& kept_silhouettes) {
    std::vector<uint32_t> out;
    out.reserve(bad.size());
    for (const uint32_t i : bad) {
      const Eigen::Vector3i c = g_.Coord(i);
      if (topology && !IsSimpleVoxel(g_, c.x(), c.y(), c.z())) {
        g_.colour[i] = St(i).pending_colour;
        ++kept_topology;
      } else if (rays && !rays->MayRemove(i)) {
        g_.colour[i] = St(i).pending_colour;
        ++kept_silhouettes;
      } else {
        g_.occupied[i] = 0;  // removed now, so the next voxel's test sees it gone
        out.push_back(i);
      }
    }
    for (const uint32_t i : out) g_.occupied[i] = 1;  // Carve() removes them
    return out;
  }

  bool Carvable(uint32_t id) const { return depth_limit_.empty() || depth_limit_[id]; }

  // Removes the voxels, exposes their solid 6-neighbours.
  void Carve(const std::vector<uint32_t>& ids) {
    carved_.insert(carved_.end(), ids.begin(), ids.end());
    for (const uint32_t i : ids) {
      if (slot_[i] != kNone) slot_alive_[slot_[i]] = 0;
      g_.occupied[i] = 0;
      g_.colour[i] = 0;
      surface_flag_[i] = 0;
    }
    std::vector<uint32_t> next;
    next.reserve(surface_.size() + 2 * ids.size());
    for (const uint32_t i : surface_)
      if (g_.occupied[i]) next.push_back(i);
    static const int kN[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
    for (const uint32_t i : ids) {
      const Eigen::Vector3i c = g_.Coord(i);
      for (const auto& k : kN) {
        const int x = c.x() + k[0], y = c.y() + k[1], z = c.z() + k[2];
        if (!g_.Inside(x, y, z)) continue;
        const std::size_t j = g_.Index(x, y, z);
        if (g_.occupied[j] && !surface_flag_[j]) {
          surface_flag_[j] = 1;
          AddSlot(static_cast<uint32_t>(j));
          St(j).dirty = 1;
          next.push_back(static_cast<uint32_t>(j));
        }
      }
    }
    surface_ = std::move(next);
  }

 private:
  void ComputeDepthLimit() {
    // Breadth-first layers from the hull's surface; voxels deeper than the limit are never carved.
    const int layers = static_cast<int>(std::ceil(o_.max_carve_depth_mm * 1e-3 / g_.voxel_m));
    depth_limit_.assign(g_.size(), 0);
    std::vector<uint32_t> frontier = surface_;
    for (const uint32_t i : frontier) depth_limit_[i] = 1;
    static const int kN[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
    for (int l = 1; l < layers && !frontier.empty(); ++l) {
      std::vector<uint32_t> next;
      for (const uint32_t i : frontier) {
        const Eigen::Vector3i c = g_.Coord(i);
        for (const auto& k : kN) {
          const int x = c.x() + k[0], y = c.y() + k[1], z = c.z() + k[2];
          if (!g_.Inside(x, y, z)) continue;
          const std::size_t j = g_.Index(x, y, z);
          if (g_.occupied[j] && !depth_limit_[j]) {
            depth_limit_[j] = 1;
            next.push_back(static_cast<uint32_t>(j));
          }
        }
      }
      frontier = std::move(next);
    }
  }

  VoxelGrid& g_;
  const std::vector<PreparedView>& views_;
  const ReconstructionOptions& o_;
  std::vector<ItemBuffer> buffers_;
  std::vector<float> half_;
  std::vector<uint32_t> surface_;
  std::vector<uint32_t> carved_;      // carved since the item buffers were last rendered
  // Every voxel that has been on the surface has a slot; footprints_[view][slot] is its footprint.
  std::vector<uint32_t> slot_;        // grid index -> slot (kNone: never on the surface)
  std::vector<uint32_t> slot_voxel_;  // slot -> grid index
  std::vector<uint8_t> slot_alive_;   // slot -> still a surface voxel
  std::vector<std::vector<PackedFootprint>> footprints_;
  void AddSlot(uint32_t id) {
    if (slot_[id] != kNone) return;
    slot_[id] = static_cast<uint32_t>(slot_voxel_.size());
    slot_voxel_.push_back(id);
    slot_alive_.push_back(1);
    states_.emplace_back();
  }
  std::vector<uint8_t> surface_flag_;
  std::vector<uint8_t> depth_limit_;  // empty: no limit
  // Per slot (not per grid voxel: at 1 mm the grid has ~100 times more voxels than the surface).
  struct SlotState {
    uint8_t dirty = 0;           // to (re)test: new, or its pixels changed
    uint8_t tested = 0;          // the last test was made (enough views and pixels)
    uint8_t state = 0;           // 0 untested, 1 consistent, 2 inconsistent (last test)
    float deviation = 0;         // the last test's measure
    uint32_t pending_colour = 0;  // colour of an inconsistent voxel, used if it stays
  };
  std::vector<SlotState> states_;
  // The state of a voxel that has a slot (every voxel that has been on the surface).
  SlotState& St(std::size_t id) { return states_[slot_[id]]; }
  const SlotState& St(std::size_t id) const { return states_[slot_[id]]; }
  std::unique_ptr<tbb::task_arena> arena_;

 public:
  bool want_all_ = false;  // compute every measure (MeasureConsistency)
  bool want_samples_ = false;  // ... and keep what each view saw
};

}  // namespace

ColouringStats ColourVoxels(VoxelGrid& grid, const ViewSet& set, const ReconstructionOptions& o) {
  if (!o.silhouette_rule) return ColourVoxels(grid, set, o, nullptr);
  const SilhouetteRays rays(grid, set.impl().views);
  return ColourVoxels(grid, set, o, &rays);
}

ColouringStats ColourVoxels(VoxelGrid& grid, const ViewSet& set, const ReconstructionOptions& o,
                             const SilhouetteRays* rays) {
  o.Check();
  ColouringStats st;
  const std::size_t start = grid.Count();
  if (start == 0) throw ReconstructionError("voxel colouring: the grid has no solid voxel to colour");
  Colouring c(grid, set, o);
  for (int it = 0; it < o.max_iterations; ++it) {
    c.RenderBuffers();
    auto bad = c.Pass(true, st.tested);
    bad = c.Admissible(bad, o.preserve_topology, rays, st.kept_for_topology, st.kept_for_silhouettes);
    st.iterations = it + 1;
    if (bad.empty()) break;
    st.carved += bad.size();
    st.carved_per_pass.push_back(bad.size());
    c.Carve(bad);
    spdlog::debug("colouring pass {}: carved {} voxels ({} in all), {} surface voxels", it + 1, bad.size(), st.carved,
                  c.surface().size());
    if (static_cast<double>(st.carved) > o.max_carved_fraction * static_cast<double>(start) || c.surface().empty())
      throw ReconstructionError(
          "voxel colouring carved " + std::to_string(st.carved) + " of the visual hull's " + std::to_string(start) +
          " voxels (more than max_carved_fraction = " + std::to_string(o.max_carved_fraction) + "): the threshold " +
          std::to_string(o.threshold) + " is too low for these images; raise --threshold, use --adaptive, or check "
          "the calibration");
    if (it + 1 == o.max_iterations) {
      // The last pass carved: colour what is left so every surface voxel has its colour.
      c.RenderBuffers();
      c.Pass(false, st.tested);
      spdlog::warn("voxel colouring stopped after max_iterations = {} passes while still carving", o.max_iterations);
    }
  }
  st.surface_voxels = c.surface().size();
  for (const uint32_t i : c.surface()) st.coloured += grid.colour[i] != 0;
  st.mean_deviation = c.MeanDeviation();
  std::tie(st.tested_final, st.inconsistent_final) = c.FinalState();
  return st;
}

std::vector<VoxelConsistency> MeasureConsistency(VoxelGrid& grid, const ViewSet& set, const ReconstructionOptions& o,
                                                 bool per_view) {
  std::vector<VoxelConsistency> out;
  if (grid.Count() == 0) return out;
  Colouring c(grid, set, o);
  c.want_all_ = true;
  c.want_samples_ = per_view;
  c.RenderBuffers();
  const auto& surface = c.surface();
  out.resize(surface.size());
  c.Run([&] {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, surface.size(), 256), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t i = r.begin(); i < r.end(); ++i) {
        const Verdict v = c.Test(surface[i]);
        out[i] = {surface[i], v.views, v.pixels, v.deviation, v.texture, v.between, v.robust, v.tested, v.consistent,
                  v.samples};
      }
    });
  });
  return out;
}

ColouringStats PaintVoxels(VoxelGrid& grid, const ViewSet& set, const ReconstructionOptions& o) {
  ColouringStats st;
  if (grid.Count() == 0) return st;
  Colouring c(grid, set, o);
  c.RenderBuffers();
  c.Pass(false, st.tested);
  st.iterations = 1;
  st.surface_voxels = c.surface().size();
  for (const uint32_t i : c.surface()) st.coloured += grid.colour[i] != 0;
  st.mean_deviation = c.MeanDeviation();
  return st;
}

}  // namespace ngarig::planner
