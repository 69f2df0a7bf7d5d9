// Ray casting, shading and the adaptive sampler (docs/sim-rig.md, "How a frame is rendered").
#include <algorithm>
#include <limits>
#include <cmath>
#include <numbers>
#include <thread>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include "render_impl.h"
#include "render_trace.h"

namespace ngarig::sim {

// ------------------------------------------------------------------------------------ view

void TriTiles::Build(const std::vector<std::array<Corner, 3>>& corners, const std::vector<int32_t>& prims) {
  tris.clear();
  boxes_.clear();
  valid = false;
  double lo_x = 1e300, lo_y = 1e300, hi_x = -1e300, hi_y = -1e300, area_sum = 0;
  for (std::size_t k = 0; k < corners.size(); ++k) {
    const Corner &a = corners[k][0], &b = corners[k][1], &c = corners[k][2];
    const double area2 = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
    const double size2 = std::max({(b.x - a.x) * (b.x - a.x) + (b.y - a.y) * (b.y - a.y),
                                   (c.x - a.x) * (c.x - a.x) + (c.y - a.y) * (c.y - a.y),
                                   (c.x - b.x) * (c.x - b.x) + (c.y - b.y) * (c.y - b.y)});
    Tri t{};
    t.prim = prims[k];
    t.flat = !(std::abs(area2) > 1e-9 * size2);
    t.vmax = std::max({a.value, b.value, c.value});
    if (!t.flat) {
      const double sg = area2 > 0 ? 1.0 : -1.0;
      const Corner* P[3] = {&a, &b, &c};
      for (int e = 0; e < 3; ++e) {
        const double ex = P[(e + 1) % 3]->x - P[e]->x, ey = P[(e + 1) % 3]->y - P[e]->y;
        const double len = std::sqrt(ex * ex + ey * ey);
        t.nx[e] = -sg * ey / len;
        t.ny[e] = sg * ex / len;
        t.c[e] = -(t.nx[e] * P[e]->x + t.ny[e] * P[e]->y);
      }
      const double inv = 1 / area2;  // the value's plane through the three corners
      t.a = ((b.value - a.value) * (c.y - a.y) - (c.value - a.value) * (b.y - a.y)) * inv;
      t.b = ((c.value - a.value) * (b.x - a.x) - (b.value - a.value) * (c.x - a.x)) * inv;
      t.d = a.value - t.a * a.x - t.b * a.y;
      area_sum += std::abs(area2) / 2;
    }
    const std::array<double, 4> box = {std::min({a.x, b.x, c.x}) - kMargin, std::min({a.y, b.y, c.y}) - kMargin,
                                       std::max({a.x, b.x, c.x}) + kMargin, std::max({a.y, b.y, c.y}) + kMargin};
    lo_x = std::min(lo_x, box[0]), lo_y = std::min(lo_y, box[1]), hi_x = std::max(hi_x, box[2]), hi_y = std::max(hi_y, box[3]);
    boxes_.push_back(box);
    tris.push_back(t);
  }
  if (tris.empty()) return;
  // tiles of about one and a half triangles' area (at most 1024 across)
  const double tile = std::max({std::sqrt(1.5 * area_sum / static_cast<double>(tris.size())),
                                std::max(hi_x - lo_x, hi_y - lo_y) / 1024, 1e-9});
  inv_tile = 1 / tile;
  x0 = lo_x;
  y0 = lo_y;
  cols = static_cast<int>((hi_x - lo_x) * inv_tile) + 1;
  rows = static_cast<int>((hi_y - lo_y) * inv_tile) + 1;
  const std::size_t n_tiles = static_cast<std::size_t>(cols) * rows;
  first.assign(n_tiles + 1, 0);
  auto range = [&](const std::array<double, 4>& b, int& i0, int& i1, int& j0, int& j1) {
    i0 = std::clamp(static_cast<int>((b[0] - x0) * inv_tile), 0, cols - 1);
    i1 = std::clamp(static_cast<int>((b[2] - x0) * inv_tile), 0, cols - 1);
    j0 = std::clamp(static_cast<int>((b[1] - y0) * inv_tile), 0, rows - 1);
    j1 = std::clamp(static_cast<int>((b[3] - y0) * inv_tile), 0, rows - 1);
  };
  int i0, i1, j0, j1;
  for (const auto& b : boxes_) {  // counting sort by tile
    range(b, i0, i1, j0, j1);
    for (int j = j0; j <= j1; ++j)
      for (int i = i0; i <= i1; ++i) ++first[static_cast<std::size_t>(j) * cols + i + 1];
  }
  for (std::size_t k = 0; k < n_tiles; ++k) first[k + 1] += first[k];
  items.resize(static_cast<std::size_t>(first[n_tiles]));
  thread_local std::vector<int32_t> fill;
  fill.assign(first.begin(), first.end() - 1);
  for (std::size_t k = 0; k < boxes_.size(); ++k) {
    range(boxes_[k], i0, i1, j0, j1);
    for (int j = j0; j <= j1; ++j)
      for (int i = i0; i <= i1; ++i) items[static_cast<std::size_t>(fill[static_cast<std::size_t>(j) * cols + i]++)] = static_cast<int32_t>(k);
  }
  valid = true;
}

int TriTiles::Above(double x, double y, double value) const {
  const double fi = (x - x0) * inv_tile, fj = (y - y0) * inv_tile;
  if (!(fi >= 0 && fj >= 0 && fi < cols && fj < rows)) return 0;  // off every triangle's (grown) box
  const std::size_t tile = static_cast<std::size_t>(fj) * cols + static_cast<std::size_t>(fi);
  bool undecided = false;
  for (int32_t k = first[tile]; k < first[tile + 1]; ++k) {
    const Tri& t = tris[static_cast<std::size_t>(items[static_cast<std::size_t>(k)])];
    if (t.vmax < value - kMargin) continue;  // wholly below
    if (t.flat) {
      undecided = true;
      continue;
    }
    const double e = std::min({t.nx[0] * x + t.ny[0] * y + t.c[0], t.nx[1] * x + t.ny[1] * y + t.c[1],
                               t.nx[2] * x + t.ny[2] * y + t.c[2]});
    if (e < -kMargin) continue;  // clearly outside
    if (e > kMargin) {
      const double v = t.a * x + t.b * y + t.d;
      if (v > value + kMargin) return 1;  // inside and above
      if (v < value - kMargin) continue;  // inside and below
    }
    undecided = true;
  }
  return undecided ? -1 : 0;
}

int TriTiles::Top(double x, double y) const {
  if (!valid) return -1;
  const double fi = (x - x0) * inv_tile, fj = (y - y0) * inv_tile;
  if (!(fi >= 0 && fj >= 0 && fi < cols && fj < rows)) return -2;
  const std::size_t tile = static_cast<std::size_t>(fj) * cols + static_cast<std::size_t>(fi);
  int best = -1;
  double best_v = -1e300, other = -1e300;  // the best inside value; the largest (bound) of all others
  for (int32_t k = first[tile]; k < first[tile + 1]; ++k) {
    const Tri& t = tris[static_cast<std::size_t>(items[static_cast<std::size_t>(k)])];
    if (t.flat) {
      other = std::max(other, t.vmax);
      continue;
    }
    const double e = std::min({t.nx[0] * x + t.ny[0] * y + t.c[0], t.nx[1] * x + t.ny[1] * y + t.c[1],
                               t.nx[2] * x + t.ny[2] * y + t.c[2]});
    if (e < -kMargin) continue;
    if (e > kMargin) {
      const double v = t.a * x + t.b * y + t.d;
      if (v > best_v) {
        other = std::max(other, best_v);
        best_v = v;
        best = t.prim;
      } else {
        other = std::max(other, v);
      }
    } else {
      other = std::max(other, t.vmax);
    }
  }
  if (best < 0) return other > -1e300 ? -1 : -2;
  return other < best_v * (1 - 1e-5) ? best : -1;
}

namespace {

// The object's tiles of a view: from the light (when shadows are on) and from the camera (when every
// vertex lies in front of it).
void BuildObjectTiles(const SceneImpl& s, const ViewGeom& v, ObjectTiles& ot) {
  const auto& V = s.mesh.vertices;
  const auto& F = s.mesh.faces;
  thread_local std::vector<std::array<TriTiles::Corner, 3>> corners;
  thread_local std::vector<int32_t> prims;
  thread_local std::vector<TriTiles::Corner> q;
  q.resize(V.size());
  ot.light.valid = false;
  ot.camera.valid = false;
  if (s.rig.light.shadows) {
    ot.l = v.l_t.normalized();
    ot.lu = ot.l.cross(std::abs(ot.l.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY()).normalized();
    ot.lw = ot.l.cross(ot.lu).normalized();  // (lu, lw, l) is right-handed
    for (std::size_t i = 0; i < V.size(); ++i) q[i] = {ot.lu.dot(V[i]), ot.lw.dot(V[i]), ot.l.dot(V[i])};
    corners.clear();
    prims.clear();
    for (std::size_t k = 0; k < F.size(); ++k) {
      const TriTiles::Corner &a = q[F[k][0]], &b = q[F[k][1]], &c = q[F[k][2]];
      // the projected signed area is the face normal's component towards the light
      if (s.mesh_closed && (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x) < 0) continue;
      corners.push_back({a, b, c});
      prims.push_back(static_cast<int32_t>(k));
    }
    ot.light.Build(corners, prims);
  }
  const Eigen::Matrix3d R_ct = v.R_tc.transpose();
  const Eigen::Vector3d t_ct = -R_ct * v.c_t;
  thread_local std::vector<Eigen::Vector3d> pc;
  pc.resize(V.size());
  for (std::size_t i = 0; i < V.size(); ++i) {
    pc[i] = R_ct * V[i] + t_ct;
    if (pc[i].z() < 1e-3) return;  // at or behind the camera: no camera tiles
    q[i] = {pc[i].x() / pc[i].z(), pc[i].y() / pc[i].z(), 1 / pc[i].z()};
  }
  corners.clear();
  prims.clear();
  for (std::size_t k = 0; k < F.size(); ++k) {
    const auto& f = F[k];
    if (s.mesh_closed && (pc[f[1]] - pc[f[0]]).cross(pc[f[2]] - pc[f[0]]).dot(pc[f[0]]) > 0) continue;  // back face
    corners.push_back({q[f[0]], q[f[1]], q[f[2]]});
    prims.push_back(static_cast<int32_t>(k));
  }
  ot.camera.Build(corners, prims);
}

}  // namespace

ViewGeom MakeView(const SceneImpl& s, double turntable_deg, bool with_object) {
  ViewGeom v;
  const Eigen::Isometry3d wc = s.rig.WorldFromCamera();
  v.R_wc = wc.linear();
  v.c_w = wc.translation();
  v.R_tw = Eigen::AngleAxisd(-turntable_deg * std::numbers::pi / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  v.l_w = s.rig.light.DirectionWorld();
  v.l_t = v.R_tw * v.l_w;
  v.with_object = with_object && !s.bvh.Empty();
  v.c_t = v.R_tw * v.c_w;
  v.R_tc = v.R_tw * v.R_wc;
  const Eigen::Matrix3d R_ct = v.R_tc.transpose();
  for (const BoardPrim& b : s.boards) {
    v.board_oc.push_back(b.sphere_c - v.c_t);
    v.board_num.push_back(b.normal.dot(b.t_tb - v.c_t));
    // the sheet's outline (a ring: its outer circle's bounding square), board frame
    double bx0, by0, bx1, by1;
    if (b.ring) {
      bx0 = by0 = -b.ring_radii.y();
      bx1 = by1 = b.ring_radii.y();
    } else {
      bx0 = b.sheet.min().x(), by0 = b.sheet.min().y(), bx1 = b.sheet.max().x(), by1 = b.sheet.max().y();
    }
    std::array<double, 4> box = {1e300, 1e300, -1e300, -1e300};
    bool in_front = true;
    for (const Eigen::Vector2d& q : {Eigen::Vector2d(bx0, by0), Eigen::Vector2d(bx1, by0), Eigen::Vector2d(bx1, by1),
                                     Eigen::Vector2d(bx0, by1)}) {
      const Eigen::Vector3d pc = R_ct * (b.t_tb + b.R_tb * Eigen::Vector3d(q.x(), q.y(), 0) - v.c_t);
      if (!(pc.z() > 1e-6)) {
        in_front = false;
        break;
      }
      const double x = pc.x() / pc.z(), y = pc.y() / pc.z();
      box = {std::min(box[0], x), std::min(box[1], y), std::max(box[2], x), std::max(box[3], y)};
    }
    // the projection of a convex plane polygon in front of the camera is the convex hull of its
    // projected corners; grown far beyond the round-off
    constexpr double kGrowBox = 1e-6;
    if (in_front) v.board_box.push_back({box[0] - kGrowBox, box[1] - kGrowBox, box[2] + kGrowBox, box[3] + kGrowBox});
    else v.board_box.push_back({-1e300, -1e300, 1e300, 1e300});
  }
  {
    const auto& pl = s.rig.plate;
    const double r = std::max(pl.radius_m, pl.base_radius_m);
    const Eigen::Matrix3d R_cw = v.R_wc.transpose();
    std::array<double, 4> box = {1e300, 1e300, -1e300, -1e300};
    bool in_front = true;
    for (int k = 0; k < 8 && in_front; ++k) {
      const Eigen::Vector3d pc = R_cw * (Eigen::Vector3d(k & 1 ? r : -r, k & 2 ? r : -r, k & 4 ? 0.0 : s.floor_z) - v.c_w);
      in_front = pc.z() > 1e-6;
      const double x = pc.x() / pc.z(), y = pc.y() / pc.z();
      box = {std::min(box[0], x), std::min(box[1], y), std::max(box[2], x), std::max(box[3], y)};
    }
    constexpr double kGrowBox = 1e-6;
    if (in_front) v.plate_box = {box[0] - kGrowBox, box[1] - kGrowBox, box[2] + kGrowBox, box[3] + kGrowBox};
  }
  thread_local std::shared_ptr<ViewGeom::Buffers> pool;
  if (!pool || pool.use_count() > 1) pool = std::make_shared<ViewGeom::Buffers>();  // the last one is still in use
  ViewGeom::Buffers& buf = *pool;
  buf.shadow_grid.valid = false;
  buf.tiles.light.valid = buf.tiles.camera.valid = false;
  // the shadow grid: casters standing above the plate, projected along the light
  if (s.rig.light.shadows && v.l_t.z() > 0.05) {
    ShadowGrid& g = buf.shadow_grid;
    g.u = v.l_t.cross(std::abs(v.l_t.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY()).normalized();
    g.w = v.l_t.cross(g.u).normalized();
    auto project = [&](const Eigen::Vector3d& p) { return Eigen::Vector2d(g.u.dot(p), g.w.dot(p)); };
    thread_local std::vector<std::array<Eigen::Vector2d, 2>> tri_boxes;  // the object's triangles: (lo, hi) in (u, w)
    tri_boxes.clear();
    std::vector<std::array<Eigen::Vector2d, 4>> board_outlines;  // the standing boards' sheets, in (u, w)
    g.standing.clear();  // their board indices
    std::vector<std::array<Eigen::Vector2d, 4>> low_outlines;    // the flat grid boards' sheets, in (u, w)
    struct Capsule {
      Eigen::Vector2d a, b;  // segment, (u, w)
      double r;
    };
    // the plate and its base (round about the z axis, z in [floor, 0]: every point of its projection lies
    // within its radius of the projected axis) and the flat rings
    std::vector<Capsule> low_capsules;
    low_capsules.push_back({project(Eigen::Vector3d(0, 0, s.floor_z)), project(Eigen::Vector3d::Zero()),
                            std::max(s.rig.plate.radius_m, s.rig.plate.base_radius_m)});
    if (v.with_object)
      for (const auto& f : s.mesh.faces) {
        const Eigen::Vector2d a = project(s.mesh.vertices[f[0]]), b = project(s.mesh.vertices[f[1]]),
                              c = project(s.mesh.vertices[f[2]]);
        tri_boxes.push_back({a.cwiseMin(b).cwiseMin(c), a.cwiseMax(b).cwiseMax(c)});
      }
    bool ok = true;
    for (const BoardPrim& b : s.boards) {
      // lying on the plate: cannot shadow anything at or above it (kLow)
      const bool flat = b.normal.z() > 1 - 1e-9 && std::abs(b.t_tb.z()) < 1e-9;
      if (b.ring) {
        if (!flat) {
          ok = false;  // a tilted ring: not expected, do without the grid
          break;
        }
        low_capsules.push_back({project(b.t_tb), project(b.t_tb), b.ring_radii.y()});
        continue;
      }
      const auto& sh = b.sheet;
      auto P = [&](double x, double y) { return project(b.R_tb * Eigen::Vector3d(x, y, 0) + b.t_tb); };
      if (!flat) g.standing.push_back(b.index);
      (flat ? low_outlines : board_outlines)
          .push_back({P(sh.min().x(), sh.min().y()), P(sh.max().x(), sh.min().y()), P(sh.max().x(), sh.max().y()),
                      P(sh.min().x(), sh.max().y())});
    }
    if (ok) {
      Eigen::Vector2d lo(1e300, 1e300), hi(-1e300, -1e300);
      for (const auto& bx : tri_boxes) lo = lo.cwiseMin(bx[0]), hi = hi.cwiseMax(bx[1]);
      for (const auto* outlines : {&board_outlines, &low_outlines})
        for (const auto& q : *outlines)
          for (const auto& p : q) lo = lo.cwiseMin(p), hi = hi.cwiseMax(p);
      for (const Capsule& c : low_capsules) {
        const Eigen::Vector2d r(c.r, c.r);
        lo = lo.cwiseMin(c.a - r).cwiseMin(c.b - r);
        hi = hi.cwiseMax(c.a + r).cwiseMax(c.b + r);
      }
      const double cell = std::max(0.002, std::max(hi.x() - lo.x(), hi.y() - lo.y()) / 1024);
      g.inv_cell = 1 / cell;
      g.u0 = lo.x() - 2 * cell;
      g.w0 = lo.y() - 2 * cell;
      g.nu = static_cast<int>((hi.x() - lo.x()) / cell) + 5;
      g.nw = static_cast<int>((hi.y() - lo.y()) / cell) + 5;
      g.occ.assign(static_cast<std::size_t>(g.nu) * g.nw, 0);
      auto cell_range = [&](const Eigen::Vector2d& blo, const Eigen::Vector2d& bhi, int& i0, int& i1, int& j0, int& j1) {
        i0 = std::max(0, static_cast<int>(std::floor((blo.x() - g.u0) * g.inv_cell)) - 1);
        i1 = std::min(g.nu - 1, static_cast<int>(std::floor((bhi.x() - g.u0) * g.inv_cell)) + 1);
        j0 = std::max(0, static_cast<int>(std::floor((blo.y() - g.w0) * g.inv_cell)) - 1);
        j1 = std::min(g.nw - 1, static_cast<int>(std::floor((bhi.y() - g.w0) * g.inv_cell)) + 1);
      };
      int i0, i1, j0, j1;
      for (const auto& bx : tri_boxes) {
        cell_range(bx[0], bx[1], i0, i1, j0, j1);
        for (int j = j0; j <= j1; ++j)
          for (int i = i0; i <= i1; ++i) g.occ[static_cast<std::size_t>(j) * g.nu + i] |= ShadowGrid::kObject;
      }
      // a board's outline is a parallelogram: mark the cells within one cell (plus the half diagonal) of it
      const double reach = cell * (1 + std::sqrt(0.5)) * (1 + 1e-9);
      auto mark_outline = [&](const std::array<Eigen::Vector2d, 4>& q, uint8_t bit) {
        Eigen::Vector2d blo = q[0], bhi = q[0];
        for (const auto& p : q) blo = blo.cwiseMin(p), bhi = bhi.cwiseMax(p);
        double area2 = 0;
        for (int k = 0; k < 4; ++k) area2 += q[k].x() * q[(k + 1) % 4].y() - q[(k + 1) % 4].x() * q[k].y();
        const double sg = area2 >= 0 ? 1.0 : -1.0;
        Eigen::Vector2d n[4];  // inward unit normals
        double c[4];
        for (int k = 0; k < 4; ++k) {
          const Eigen::Vector2d e = q[(k + 1) % 4] - q[k];
          const double len = e.norm();
          n[k] = len > 0 ? Eigen::Vector2d(-sg * e.y() / len, sg * e.x() / len) : Eigen::Vector2d::Zero();
          c[k] = -n[k].dot(q[k]);
        }
        cell_range(blo, bhi, i0, i1, j0, j1);
        for (int j = j0; j <= j1; ++j)
          for (int i = i0; i <= i1; ++i) {
            const Eigen::Vector2d centre(g.u0 + (i + 0.5) * cell, g.w0 + (j + 0.5) * cell);
            bool near = true;
            for (int k = 0; k < 4 && near; ++k) near = n[k].dot(centre) + c[k] >= -reach;
            if (near) g.occ[static_cast<std::size_t>(j) * g.nu + i] |= bit;
          }
      };
      if (g.standing.size() > static_cast<std::size_t>(ShadowGrid::kMaxStanding) || s.boards.size() > 32) g.standing.clear();
      for (std::size_t k = 0; k < board_outlines.size(); ++k)
        mark_outline(board_outlines[k], static_cast<uint8_t>(ShadowGrid::kBoards |
                                                             (g.standing.empty() ? 0 : ShadowGrid::kFirstStanding << k)));
      for (const auto& q : low_outlines) mark_outline(q, ShadowGrid::kLow);
      // capsules: the cells whose centre lies within r + one cell (plus the half diagonal) of the segment
      // (row by row: a capsule is convex, its row is one interval, the union of those of its end discs
      // and of its middle strip; widened by a cell each side against round-off)
      for (const Capsule& c : low_capsules) {
        const Eigen::Vector2d r(c.r, c.r);
        cell_range(c.a.cwiseMin(c.b) - r, c.a.cwiseMax(c.b) + r, i0, i1, j0, j1);
        const Eigen::Vector2d ab = c.b - c.a;
        const double ab_len = ab.norm(), lim = c.r + reach;
        // the values k0 + k1 u within [lo, hi]: intersect [a, b] with them
        auto clip = [](double k0, double k1, double vlo, double vhi, double& a, double& b) {
          if (std::abs(k1) < 1e-12) {
            if (k0 < vlo || k0 > vhi) a = 1e300, b = -1e300;
            return;
          }
          double x = (vlo - k0) / k1, y = (vhi - k0) / k1;
          if (x > y) std::swap(x, y);
          a = std::max(a, x), b = std::min(b, y);
        };
        for (int j = j0; j <= j1; ++j) {
          const double wrow = g.w0 + (j + 0.5) * cell;
          double ulo = 1e300, uhi = -1e300;
          for (const Eigen::Vector2d& e : {c.a, c.b}) {
            const double dy = wrow - e.y();
            if (dy * dy <= lim * lim) {
              const double h = std::sqrt(lim * lim - dy * dy);
              ulo = std::min(ulo, e.x() - h), uhi = std::max(uhi, e.x() + h);
            }
          }
          if (ab_len > 0) {
            const Eigen::Vector2d t = ab / ab_len, n(-t.y(), t.x());
            double a = -1e300, b = 1e300;
            clip(n.y() * (wrow - c.a.y()) - n.x() * c.a.x(), n.x(), -lim, lim, a, b);
            clip(t.y() * (wrow - c.a.y()) - t.x() * c.a.x(), t.x(), 0.0, ab_len, a, b);
            if (a <= b) ulo = std::min(ulo, a), uhi = std::max(uhi, b);
          }
          if (ulo > uhi) continue;
          const int a0 = std::max(i0, static_cast<int>(std::floor((ulo - g.u0) * g.inv_cell - 0.5)) - 1);
          const int a1 = std::min(i1, static_cast<int>(std::floor((uhi - g.u0) * g.inv_cell - 0.5)) + 2);
          for (int i = a0; i <= a1; ++i) g.occ[static_cast<std::size_t>(j) * g.nu + i] |= ShadowGrid::kLow;
        }
      }
      g.valid = true;
    }
  }
  if (v.with_object) BuildObjectTiles(s, v, buf.tiles);
  v.buffers = pool;
  return v;
}

// ------------------------------------------------------------------------------------ tracing

namespace {

inline detail::V3f F(const Eigen::Vector3d& v) {
  return {static_cast<float>(v.x()), static_cast<float>(v.y()), static_cast<float>(v.z())};
}

// Smallest t > tmin of the ray o + t d on the cylinder x^2 + y^2 = r^2 with z in [z0, z1].
inline bool Cylinder(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double r, double z0, double z1, double tmin,
                     double tmax, double& t_out) {
  const double a = d.x() * d.x() + d.y() * d.y();
  if (a < 1e-18) return false;
  const double b = 2 * (o.x() * d.x() + o.y() * d.y());
  const double c = o.x() * o.x() + o.y() * o.y() - r * r;
  const double disc = b * b - 4 * a * c;
  if (disc < 0) return false;
  const double sq = std::sqrt(disc);
  for (double t : {(-b - sq) / (2 * a), (-b + sq) / (2 * a)}) {
    if (t <= tmin || t >= tmax) continue;
    const double z = o.z() + t * d.z();
    if (z >= z0 && z <= z1) {
      t_out = t;
      return true;
    }
  }
  return false;
}

// A disc z = z0, radius r.
inline bool Disc(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double z0, double r, double tmin, double tmax,
                 double& t_out) {
  if (std::abs(d.z()) < 1e-18) return false;
  if ((z0 - o.z()) * d.z() <= 0) return false;  // behind the origin (saves the division)
  const double t = (z0 - o.z()) / d.z();
  if (t <= tmin || t >= tmax) return false;
  const double x = o.x() + t * d.x(), y = o.y() + t * d.y();
  if (x * x + y * y > r * r) return false;
  t_out = t;
  return true;
}

inline bool BoardHit(const BoardPrim& b, const Eigen::Vector3d& o_t, const Eigen::Vector3d& d_t, double tmin,
                     double tmax, double& t_out) {
  // bounding sphere first: |(c - o) x d|^2 <= r^2 |d|^2
  const Eigen::Vector3d oc = b.sphere_c - o_t;
  if (oc.cross(d_t).squaredNorm() > b.sphere_r2 * d_t.squaredNorm()) return false;
  const double dn = b.normal.dot(d_t);
  if (std::abs(dn) < 1e-15) return false;
  const double t = b.normal.dot(b.t_tb - o_t) / dn;
  if (t <= tmin || t >= tmax) return false;
  if (!b.OnSheet(b.ToBoard(o_t + t * d_t))) return false;
  t_out = t;
  return true;
}

}  // namespace

SurfaceHit Trace(const SceneImpl& s, const ViewGeom& v, const Ray& r, double tmin, double tmax, bool from_camera,
                 int hint, bool maybe_object, int sure, const double* cam_xy) {
  SurfaceHit best;
  best.t = tmax;
  const Eigen::Vector3d &o_w = r.o_w, &d_w = r.d_w, &o_t = r.o_t, &d_t = r.d_t;
  if (v.with_object && maybe_object) {
    detail::BvhHit bh;
    const detail::V3f o = F(o_t), d = F(d_t);
    float tcap = static_cast<float>(best.t);
    bool done = false;
    if (sure >= 0 && s.bvh.HitOne(sure, o, d, static_cast<float>(tmin), tcap, bh)) {
      best.kind = HitKind::kObject;
      best.index = bh.prim;
      best.t = bh.t;
      best.u = bh.u;
      best.v = bh.v;
      done = true;
    }
    if (!done && hint >= 0 && s.bvh.HitOne(hint, o, d, static_cast<float>(tmin), tcap, bh)) {
      best.kind = HitKind::kObject;
      best.index = bh.prim;
      best.t = bh.t;
      best.u = bh.u;
      best.v = bh.v;
      tcap = bh.t;  // only a nearer hit can replace it
    }
    if (!done && s.bvh.Intersect(o, d, static_cast<float>(tmin), tcap, bh)) {
      best.kind = HitKind::kObject;
      best.index = bh.prim;
      best.t = bh.t;
      best.u = bh.u;
      best.v = bh.v;
    }
  }
  double t;
  if (from_camera) {
    const double d2 = d_t.squaredNorm();
    for (std::size_t i = 0; i < s.boards.size(); ++i) {
      const BoardPrim& b = s.boards[i];
      if (cam_xy) {
        const auto& bb = v.board_box[i];
        if (cam_xy[0] < bb[0] || cam_xy[0] > bb[2] || cam_xy[1] < bb[1] || cam_xy[1] > bb[3]) continue;
      }
      if (v.board_oc[i].cross(d_t).squaredNorm() > b.sphere_r2 * d2) continue;
      const double dn = b.normal.dot(d_t);
      if (std::abs(dn) < 1e-15) continue;
      t = v.board_num[i] / dn;
      if (t <= tmin || t >= best.t) continue;
      if (!b.OnSheet(b.ToBoard(o_t + t * d_t))) continue;
      best = {HitKind::kBoard, b.index, t, 0, 0};
    }
  } else {
    for (const BoardPrim& b : s.boards)
      if (BoardHit(b, o_t, d_t, tmin, best.t, t)) best = {HitKind::kBoard, b.index, t, 0, 0};
  }
  const auto& pl = s.rig.plate;
  // a camera ray outside the plate's screen box misses the plate and its base
  const bool plate_possible = !(from_camera && cam_xy && (cam_xy[0] < v.plate_box[0] || cam_xy[0] > v.plate_box[2] ||
                                                         cam_xy[1] < v.plate_box[1] || cam_xy[1] > v.plate_box[3]));
  // the plate's top loses against a board lying on it (coplanar): it must be strictly nearer
  if (plate_possible && Disc(o_w, d_w, 0.0, pl.radius_m, tmin, best.t * (1 - 1e-7) - 1e-9, t))
    best = {HitKind::kPlateTop, 0, t, 0, 0};
  // everything below is under the plate's top (z < 0): a ray from above that found something before
  // crossing z = 0 cannot reach it
  // (best.t <= -o_w.z() / d_w.z() as a product: d_w.z() < 0)
  const bool below_possible = !(o_w.z() > 0 && d_w.z() < 0 && best.kind != HitKind::kNone && best.t * -d_w.z() <= o_w.z());
  if (below_possible) {
    if (plate_possible) {
      if (Cylinder(o_w, d_w, pl.radius_m, -pl.thickness_m, 0.0, tmin, best.t, t)) best = {HitKind::kPlateSide, 0, t, 0, 0};
      if (Disc(o_w, d_w, -pl.thickness_m, pl.radius_m, tmin, best.t, t)) best = {HitKind::kPlateSide, 1, t, 0, 0};
      if (Cylinder(o_w, d_w, pl.base_radius_m, s.floor_z, -pl.thickness_m, tmin, best.t, t)) best = {HitKind::kBase, 0, t, 0, 0};
    }
    if (std::abs(d_w.z()) > 1e-15) {
      t = (s.floor_z - o_w.z()) / d_w.z();
      if (t > tmin && t < best.t) best = {HitKind::kFloor, 0, t, 0, 0};
    }
  }
  const double dn = s.backdrop_n.dot(d_w);
  if (dn < -1e-15) {
    t = -(s.backdrop_d + s.backdrop_n.dot(o_w)) / dn;
    if (t > tmin && t < best.t && o_w.z() + t * d_w.z() >= s.floor_z) best = {HitKind::kBackdrop, 0, t, 0, 0};
  }
  if (best.kind == HitKind::kNone) best.t = tmax;
  return best;
}

bool Occluded(const SceneImpl& s, const ViewGeom& v, const Ray& r, double tmax, bool object, bool boards, bool plate,
              uint32_t board_mask) {
  const Eigen::Vector3d &o_w = r.o_w, &d_w = r.d_w, &o_t = r.o_t, &d_t = r.d_t;
  constexpr double tmin = 0;
  if (object && v.with_object) {
    // the light-space tiles decide most rays towards the light exactly; the BVH takes the rest
    const bool towards_light = d_t == v.l_t && tmax >= 1e2;
    const int blocked = towards_light ? v.tiles().Blocked(o_t) : -1;
    if (blocked == 1) return true;
    if (blocked < 0 && s.bvh.Occluded(F(o_t), F(d_t), 0.0f, static_cast<float>(tmax))) return true;
  }
  double t;
  if (boards)
    for (std::size_t i = 0; i < s.boards.size(); ++i)
      if ((i >= 32 || (board_mask >> i & 1u)) && BoardHit(s.boards[i], o_t, d_t, tmin, tmax, t)) return true;
  // the plate and its base lie below z = 0: a point above it with a ray going up cannot be blocked by them
  if (!plate || (o_w.z() >= 0 && d_w.z() >= 0)) return false;
  const auto& pl = s.rig.plate;
  if (Disc(o_w, d_w, 0.0, pl.radius_m, tmin, tmax, t)) return true;
  if (Cylinder(o_w, d_w, pl.radius_m, -pl.thickness_m, 0.0, tmin, tmax, t)) return true;
  if (Cylinder(o_w, d_w, pl.base_radius_m, s.floor_z, -pl.thickness_m, tmin, tmax, t)) return true;
  return false;
}

// ------------------------------------------------------------------------------------ shading

namespace {
// x^e for x in [0, 1]: by squaring when e is a small whole number (the default exponents, 20 and 40),
// else std::pow.
inline float PowF(float x, double e) {
  const int k = static_cast<int>(e);
  if (k != e || k < 1 || k > 256) return std::pow(x, static_cast<float>(e));
  float r = 1, b = x;
  for (int n = k; n > 0; n >>= 1) {
    if (n & 1) r *= b;
    b *= b;
  }
  return r;
}
}  // namespace

Sample Shade(const SceneImpl& s, const ViewGeom& v, const Eigen::Vector3d& d_cam, int hint, bool maybe_object,
             int sure) {
  const Eigen::Vector3d d_w = v.R_wc * d_cam;
  const Eigen::Vector3d d_t = v.R_tc * d_cam;
  const double iz = d_cam.z() == 1.0 ? 1.0 : 1 / d_cam.z();  // z = 1 for the sampler's rays
  const double cam_xy[2] = {d_cam.x() * iz, d_cam.y() * iz};
  const SurfaceHit h = Trace(s, v, Ray{v.c_w, d_w, v.c_t, d_t}, 1e-6, 1e6, true, hint, maybe_object, sure,
                             d_cam.z() > 0 ? cam_xy : nullptr);
  Sample out;
  out.t = static_cast<float>(h.t);
  const auto& L = s.rig.light;
  const Eigen::Vector3d p_w = v.c_w + h.t * d_w;
  Eigen::Vector3d n_w = Eigen::Vector3d::UnitZ();
  Rgb albedo(0, 0, 0);
  uint32_t key = 0;
  double spec = 0, shin = 1;
  switch (h.kind) {
    case HitKind::kNone:
      out.rgb = Rgb(0.01f, 0.01f, 0.01f);
      out.key = kKeyNone;
      return out;
    case HitKind::kObject: {
      Eigen::Vector3d n_t = s.ObjectNormal(h);
      if (n_t.dot(d_t) > 0) n_t = -n_t;  // grazing: smoothed normal behind the ray
      n_w = v.R_tw.transpose() * n_t;
      albedo = s.ObjectAlbedo(h, v.c_t + h.t * d_t);
      spec = s.rig.object.specular;
      shin = s.rig.object.shininess;
      key = kKeyObject;
      out.obj = 1;
      out.prim = h.index;
      break;
    }
    case HitKind::kBoard: {
      const BoardPrim& b = s.boards[h.index];
      const bool front = b.normal.dot(d_t) < 0;
      const Eigen::Vector3d n_t = front ? b.normal : Eigen::Vector3d(-b.normal);
      n_w = v.R_tw.transpose() * n_t;
      if (front) {
        BoardInk ink;
        int region;
        const Eigen::Vector2d q = b.ToBoard(v.c_t + h.t * d_t);
        albedo = s.BoardAlbedo(b, q, ink, region);
        out.board = static_cast<int16_t>(h.index);
        out.bx = q.x();
        out.by = q.y();
        key = kKeyBoard | (static_cast<uint32_t>(h.index) << 8) | (static_cast<uint32_t>(ink) << 5) |
              (ink == BoardInk::kLabel ? kKeyForce : 0u);
      } else {
        albedo = Rgb(0.30f, 0.28f, 0.25f);  // the board's grey cardboard back
        key = kKeyBoard | (static_cast<uint32_t>(h.index) << 8) | (3u << 5);
      }
      break;
    }
    case HitKind::kPlateTop:
      albedo = s.rig.plate.color.cast<float>().array();
      key = kKeyPlate;
      spec = 0.05;
      shin = 20;
      break;
    case HitKind::kPlateSide: {
      albedo = s.rig.plate.color.cast<float>().array() * 0.8f;
      if (h.index == 1) {
        n_w = -Eigen::Vector3d::UnitZ();
      } else {
        n_w = Eigen::Vector3d(p_w.x(), p_w.y(), 0).normalized();
      }
      key = kKeyPlateSide;
      break;
    }
    case HitKind::kBase:
      albedo = Rgb(0.09f, 0.09f, 0.09f);
      n_w = Eigen::Vector3d(p_w.x(), p_w.y(), 0).normalized();
      key = kKeyBase;
      break;
    case HitKind::kFloor:
      albedo = s.rig.background.floor_color.cast<float>().array() * FloorPattern(p_w);
      key = kKeyFloor;
      break;
    case HitKind::kBackdrop:
      albedo = s.rig.background.backdrop_color.cast<float>().array();
      n_w = s.backdrop_n;
      key = kKeyBackdrop;
      break;
  }
  const double ndl = n_w.dot(v.l_w);
  bool lit = ndl > 0;
  if (lit && L.shadows) {
    const Eigen::Vector3d o = p_w + n_w * 2e-5;
    const Eigen::Vector3d o_t = v.R_tw * o;
    // The shadow grid says which casters standing above the plate can shadow it. Below the plate's top
    // the plate, its base and the boards lying on it can too (they are not on the grid).
    // Below it, the plate, its base and the boards lying on it can too, where the grid's kLow bit says so.
    const uint8_t casters = v.shadow_grid().Casters(o_t);
    const bool below_low = o_t.z() < -1e-7 && (casters & ShadowGrid::kLow) != 0;
    if (below_low || (casters & (ShadowGrid::kObject | ShadowGrid::kBoards)) != 0)
      lit = !Occluded(s, v, Ray{o, v.l_w, o_t, v.l_t}, 1e3, (casters & ShadowGrid::kObject) != 0,
                      below_low || (casters & ShadowGrid::kBoards) != 0, (casters & ShadowGrid::kLow) != 0,
                      below_low ? ~0u : v.shadow_grid().BoardMask(casters));
  }
  if (!lit) key |= kKeyShadow;
  float diffuse = static_cast<float>(L.ambient);
  float highlight = 0;
  if (lit) {
    diffuse += static_cast<float>(L.intensity * ndl);
    if (spec > 0) {
      // n . h with h the unit half vector between the light and the viewer (one division, one sqrt each)
      const Eigen::Vector3d hv = v.l_w - d_w * (1 / d_w.norm());
      const double nhv = n_w.dot(hv), hv2 = hv.squaredNorm();
      // below this the highlight is < 1e-4 of the light: skip the pow (and the square root: compared squared)
      const double cutoff = h.kind == HitKind::kObject ? s.spec_cutoff : 0.63;  // plate: 0.63^20 = 1e-4
      if (nhv > 0 && nhv * nhv > cutoff * cutoff * hv2) {
        const double nh = nhv / std::sqrt(hv2);
        if (nh > cutoff) highlight = static_cast<float>(spec * L.intensity) * PowF(static_cast<float>(nh), shin);
      }
    }
  }
  out.light = diffuse;
  out.rgb = albedo * diffuse + highlight;
  out.key = key;
  return out;
}

// ------------------------------------------------------------------------------------ sampler

namespace {

inline uint64_t Mix(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

}  // namespace

void RenderRows(const SceneImpl& s, const ViewGeom& v, const UndistortTable& ut, const ObjectRaster& raster,
                int y0, int y1, cv::Mat& radiance, cv::Mat& coverage) {
  const std::vector<uint8_t>& omask = raster.maybe;
  const int W = ut.width, n = s.rig.quality.samples;
  const bool adaptive = s.rig.quality.adaptive;
  std::vector<Sample> top(W + 1), bottom(W + 1);
  auto corner_row = [&](int j, std::vector<Sample>& row) {
    int hint = -1;
    for (int i = 0; i <= W; ++i) {
      const std::size_t li = static_cast<std::size_t>(j) * (W + 1) + i;
      int sure = raster.empty() ? -1 : raster.sure[li];
      bool maybe = raster.empty() || (omask[li] && sure != -2);
      const Eigen::Vector3d d = ut.Ray(i, j);
      if (maybe && sure == -1) {  // the lattice raster cannot tell: ask the camera tiles
        sure = v.tiles().camera.valid ? v.tiles().camera.Top(d.x(), d.y()) : -1;
        maybe = sure != -2;
      }
      row[i] = Shade(s, v, d, hint >= 0 ? hint : (j > y0 ? top[i].prim : -1), maybe, sure);
      hint = row[i].prim;
    }
  };
  if (adaptive) corner_row(y0, top);
  const float inv_n2 = 1.0f / static_cast<float>(n * n);
  for (int y = y0; y < y1; ++y) {
    if (adaptive) corner_row(y + 1, bottom);
    cv::Vec3f* out = radiance.ptr<cv::Vec3f>(y);
    float* cov = coverage.ptr<float>(y);
    for (int x = 0; x < W; ++x) {
      if (adaptive) {
        const Sample* c[4] = {&top[x], &top[x + 1], &bottom[x], &bottom[x + 1]};
        const uint32_t k = c[0]->key;
        bool uniform = !(k & kKeyForce) && c[1]->key == k && c[2]->key == k && c[3]->key == k;
        if (uniform && (k & kKeyKindMask) == kKeyObject) {
          float tmin = c[0]->t, tmax = c[0]->t;
          for (int q = 1; q < 4; ++q) tmin = std::min(tmin, c[q]->t), tmax = std::max(tmax, c[q]->t);
          uniform = tmax <= tmin * 1.02f;
        }
        if (uniform) {
          const Rgb a = (c[0]->rgb + c[1]->rgb + c[2]->rgb + c[3]->rgb) * 0.25f;
          out[x] = cv::Vec3f(a[2], a[1], a[0]);
          cov[x] = (k & kKeyKindMask) == kKeyObject ? 1.0f : 0.0f;
          continue;
        }
        // The four corners on the front of one board, on the same side of any shadow edge: only the
        // print changes inside the pixel. Supersample the print at board points interpolated from the
        // corners (the board is a plane: within one pixel the image-to-board map is affine to ~1e-5 px)
        // under the corners' common irradiance.
        const int bd = c[0]->board;
        if (bd >= 0 && c[1]->board == bd && c[2]->board == bd && c[3]->board == bd &&
            ((c[0]->key ^ c[1]->key) & kKeyShadow) == 0 && ((c[0]->key ^ c[2]->key) & kKeyShadow) == 0 &&
            ((c[0]->key ^ c[3]->key) & kKeyShadow) == 0) {
          const BoardPrim& b = s.boards[bd];
          const float light = 0.25f * (c[0]->light + c[1]->light + c[2]->light + c[3]->light);
          // exact box-filtered print where the footprint lies on one tag's cells
          const Eigen::Vector2d quad[4] = {{c[0]->bx, c[0]->by}, {c[1]->bx, c[1]->by}, {c[3]->bx, c[3]->by}, {c[2]->bx, c[2]->by}};
          Rgb mean;
          if (s.PrintCoverage(b, quad, mean)) {
            mean *= light;
            out[x] = cv::Vec3f(mean[2], mean[1], mean[0]);
            cov[x] = 0;
            continue;
          }
          Rgb acc(0, 0, 0);
          const uint64_t base = Mix((static_cast<uint64_t>(y) << 32) | static_cast<uint32_t>(x));
          for (int bb = 0; bb < n; ++bb)
            for (int a = 0; a < n; ++a) {
              const uint64_t r = Mix(base + static_cast<uint64_t>(bb * n + a));
              const double fx = (a + static_cast<double>(r & 0xffffffu) / 16777216.0) / n;
              const double fy = (bb + static_cast<double>((r >> 24) & 0xffffffu) / 16777216.0) / n;
              const double qx = (c[0]->bx * (1 - fx) + c[1]->bx * fx) * (1 - fy) + (c[2]->bx * (1 - fx) + c[3]->bx * fx) * fy;
              const double qy = (c[0]->by * (1 - fx) + c[1]->by * fx) * (1 - fy) + (c[2]->by * (1 - fx) + c[3]->by * fx) * fy;
              BoardInk ink;
              int region;
              acc += s.BoardAlbedo(b, {qx, qy}, ink, region);
            }
          acc *= inv_n2 * light;
          out[x] = cv::Vec3f(acc[2], acc[1], acc[0]);
          cov[x] = 0;
          continue;
        }
      }
      // supersample: n x n strata, one jittered ray each (deterministic jitter)
      Rgb acc(0, 0, 0);
      int obj = 0;
      int hint = -1;
      if (adaptive)
        for (const Sample* c : {&top[x], &top[x + 1], &bottom[x], &bottom[x + 1]})
          if (c->prim >= 0) hint = c->prim;
      const uint64_t base = Mix((static_cast<uint64_t>(y) << 32) | static_cast<uint32_t>(x));
      const std::size_t w1 = static_cast<std::size_t>(W + 1);
      const bool maybe = omask.empty() || omask[y * w1 + x] || omask[y * w1 + x + 1] || omask[(y + 1) * w1 + x] ||
                         omask[(y + 1) * w1 + x + 1];
      for (int b = 0; b < n; ++b)
        for (int a = 0; a < n; ++a) {
          const uint64_t r = Mix(base + static_cast<uint64_t>(b * n + a));
          const double jx = static_cast<double>(r & 0xffffffu) / 16777216.0;
          const double jy = static_cast<double>((r >> 24) & 0xffffffu) / 16777216.0;
          const Eigen::Vector3d d = ut.RayAt(x, y, (a + jx) / n, (b + jy) / n);
          // the camera tiles give most rays their object triangle (or a certain miss) exactly
          const int sure = maybe && v.tiles().camera.valid ? v.tiles().camera.Top(d.x(), d.y()) : -1;
          const Sample smp = Shade(s, v, d, hint, maybe && sure != -2, sure);
          acc += smp.rgb;
          obj += smp.obj;
          if (smp.prim >= 0) hint = smp.prim;
        }
      acc *= inv_n2;
      out[x] = cv::Vec3f(acc[2], acc[1], acc[0]);
      cov[x] = static_cast<float>(obj) * inv_n2;
    }
    if (adaptive) std::swap(top, bottom);
  }
}

void RenderImage(const SceneImpl& s, const ViewGeom& v, const UndistortTable& ut, cv::Mat& radiance, cv::Mat& coverage) {
  const int W = ut.width, H = ut.height;
  radiance.create(H, W, CV_32FC3);
  coverage.create(H, W, CV_32FC1);
  int threads = s.rig.quality.threads;
  if (threads == 0) threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  threads = std::min(threads, H);
  thread_local ObjectRaster raster;
  RasteriseObject(s, v, s.rig.camera, raster);
  if (threads <= 1) {
    RenderRows(s, v, ut, raster, 0, H, radiance, coverage);
    return;
  }
  // Bands of rows on TBB's worker pool, at most `threads` at once (issue #17: no threads started per
  // frame). Each pixel depends on the scene alone, so the image does not depend on the partition.
  tbb::task_arena arena(threads);
  arena.execute([&] {
    tbb::parallel_for(tbb::blocked_range<int>(0, H, std::max(1, H / (4 * threads))), [&](const tbb::blocked_range<int>& r) {
      RenderRows(s, v, ut, raster, r.begin(), r.end(), radiance, coverage);
    });
  });
}

// ------------------------------------------------------------------------------------ screen mask

void RasteriseObject(const SceneImpl& s, const ViewGeom& v, const calib::CameraIntrinsics& K, ObjectRaster& out) {
  out.maybe.clear();
  out.sure.clear();
  if (!v.with_object) return;
  const int W = K.width_px, H = K.height_px;
  const Eigen::Matrix3d R_ct = v.R_tc.transpose();  // camera_from_table rotation
  const Eigen::Vector3d t_ct = -R_ct * v.c_t;
  const auto& V = s.mesh.vertices;
  thread_local std::vector<Eigen::Vector3d> pc;  // per thread: fresh pages cost more than filling them
  thread_local std::vector<Eigen::Vector2d> px;
  pc.resize(V.size());
  for (std::size_t i = 0; i < V.size(); ++i) {
    pc[i] = R_ct * V[i] + t_ct;
    if (pc[i].z() < 1e-3) return;  // something at or behind the camera: no raster, trace every ray
  }
  auto project = [&](const Eigen::Vector3d& p) { return *K.Project(p); };
  px.resize(V.size());
  for (std::size_t i = 0; i < V.size(); ++i) px[i] = project(pc[i]);
  const std::size_t n = static_cast<std::size_t>(W + 1) * (H + 1);
  out.maybe.assign(n, 0);
  constexpr float kInf = std::numeric_limits<float>::infinity();
  // scratch kept per thread: fresh pages cost more than the rasterisation (page faults)
  thread_local std::vector<float> z1, z2, zn;
  thread_local std::vector<int32_t> id1;
  thread_local std::vector<uint8_t> near;
  constexpr double kGrow = 1.5, kInside = 0.02, kNear = 0.05;
  // first the triangles' screen boxes (edges sampled for the distortion's curvature): the scratch
  // buffers below are initialised, and the result decided, only inside their union
  struct TriBox {
    Eigen::Vector2d lo, hi;
    double bend;  // how far the distortion bends the triangle's edges away from the straight ones
    int i0, i1, j0, j1;
  };
  thread_local std::vector<TriBox> tri_box;
  tri_box.resize(s.mesh.faces.size());
  int gi0 = W + 1, gi1 = -1, gj0 = H + 1, gj1 = -1;  // the union, lattice points
  for (int ti = 0; ti < static_cast<int>(s.mesh.faces.size()); ++ti) {
    const auto& f = s.mesh.faces[ti];
    TriBox& tb = tri_box[static_cast<std::size_t>(ti)];
    tb.i0 = -1;
    // a closed, outward-oriented mesh: faces turned away from the camera are never the nearest surface
    if (s.mesh_closed && (pc[f[1]] - pc[f[0]]).cross(pc[f[2]] - pc[f[0]]).dot(pc[f[0]]) > 0) continue;
    const Eigen::Vector2d a = px[f[0]], b = px[f[1]], c = px[f[2]];
    Eigen::Vector2d lo = a.cwiseMin(b).cwiseMin(c), hi = a.cwiseMax(b).cwiseMax(c);
    double bend = 0;
    for (int e = 0; e < 3; ++e) {
      const int ia = f[e], ib = f[(e + 1) % 3];
      const int m = static_cast<int>((px[ia] - px[ib]).norm() / 6.0);
      for (int k = 1; k <= m; ++k) {
        const double w = static_cast<double>(k) / (m + 1);
        const Eigen::Vector2d q = project(pc[ia] + (pc[ib] - pc[ia]) * w);
        lo = lo.cwiseMin(q);
        hi = hi.cwiseMax(q);
        bend = std::max(bend, (q - (px[ia] + (px[ib] - px[ia]) * w)).norm());
      }
    }
    // lattice point (i, j) is at image position (i - 0.5, j - 0.5)
    tb.lo = lo;
    tb.hi = hi;
    tb.bend = bend;
    tb.i0 = std::max(0, static_cast<int>(std::floor(lo.x() - kGrow + 0.5)));
    tb.i1 = std::min(W, static_cast<int>(std::ceil(hi.x() + kGrow + 0.5)));
    tb.j0 = std::max(0, static_cast<int>(std::floor(lo.y() - kGrow + 0.5)));
    tb.j1 = std::min(H, static_cast<int>(std::ceil(hi.y() + kGrow + 0.5)));
    if (tb.i0 > tb.i1 || tb.j0 > tb.j1) continue;
    gi0 = std::min(gi0, tb.i0), gi1 = std::max(gi1, tb.i1), gj0 = std::min(gj0, tb.j0), gj1 = std::max(gj1, tb.j1);
  }
  z1.resize(n);
  z2.resize(n);
  zn.resize(n);
  id1.resize(n);
  near.resize(n);
  for (int j = gj0; j <= gj1; ++j) {
    const std::size_t r0 = static_cast<std::size_t>(j) * (W + 1) + gi0, r1 = static_cast<std::size_t>(j) * (W + 1) + gi1 + 1;
    std::fill(z1.begin() + r0, z1.begin() + r1, kInf);
    std::fill(z2.begin() + r0, z2.begin() + r1, kInf);
    std::fill(zn.begin() + r0, zn.begin() + r1, kInf);
    std::fill(id1.begin() + r0, id1.begin() + r1, -1);
    std::fill(near.begin() + r0, near.begin() + r1, 0);
  }
  for (int ti = 0; ti < static_cast<int>(s.mesh.faces.size()); ++ti) {
    const TriBox& tb = tri_box[static_cast<std::size_t>(ti)];
    if (tb.i0 < 0 || tb.i0 > tb.i1 || tb.j0 > tb.j1) continue;
    const auto& f = s.mesh.faces[ti];
    const Eigen::Vector2d a = px[f[0]], b = px[f[1]], c = px[f[2]];
    const Eigen::Vector2d lo = tb.lo, hi = tb.hi;
    const double bend = tb.bend;
    const int i0 = tb.i0, i1 = tb.i1, j0 = tb.j0, j1 = tb.j1;
    for (int j = j0; j <= j1; ++j) {
      uint8_t* row = out.maybe.data() + static_cast<std::size_t>(j) * (W + 1);
      for (int i = i0; i <= i1; ++i) row[i] = 1;
    }
    // depth buffer on the straight-edged triangle (only for triangles the distortion barely bends)
    const double area = (b - a).x() * (c - a).y() - (b - a).y() * (c - a).x();
    if (std::abs(area) < 1e-9 || bend > 0.005) {
      // degenerate on screen or bent: every lattice point near it must trace
      for (int j = j0; j <= j1; ++j)
        for (int i = i0; i <= i1; ++i) {
          const std::size_t li = static_cast<std::size_t>(j) * (W + 1) + i;
          near[li] = 1;
          zn[li] = -kInf;
        }
      continue;
    }
    const double sg = area > 0 ? 1.0 : -1.0;
    const Eigen::Vector2d P[3] = {a, b, c};
    // edge e (P[e] -> P[e+1]): signed distance d_e(q) = A x + B y + C, positive inside
    double A[3], B[3], C[3], len[3];
    for (int e = 0; e < 3; ++e) {
      const Eigen::Vector2d E = P[(e + 1) % 3] - P[e];
      len[e] = E.norm();
      A[e] = -sg * E.y() / len[e];
      B[e] = sg * E.x() / len[e];
      C[e] = -(A[e] * P[e].x() + B[e] * P[e].y());
    }
    const double iz0 = 1 / pc[f[0]].z(), iz1 = 1 / pc[f[1]].z(), iz2 = 1 / pc[f[2]].z();
    const int ri0 = std::max(0, static_cast<int>(std::floor(lo.x() + 0.5 - kNear)));
    const int ri1 = std::min(W, static_cast<int>(std::ceil(hi.x() + 0.5 + kNear)));
    const int rj0 = std::max(0, static_cast<int>(std::floor(lo.y() + 0.5 - kNear)));
    const int rj1 = std::min(H, static_cast<int>(std::ceil(hi.y() + 0.5 + kNear)));
    for (int j = rj0; j <= rj1; ++j) {
      const double qy = j - 0.5;
      for (int i = ri0; i <= ri1; ++i) {
        const double qx = i - 0.5;
        const double d0 = A[0] * qx + B[0] * qy + C[0], d1 = A[1] * qx + B[1] * qy + C[1], d2 = A[2] * qx + B[2] * qy + C[2];
        const double dmin = std::min(d0, std::min(d1, d2));
        if (dmin < -kNear) continue;
        const std::size_t li = static_cast<std::size_t>(j) * (W + 1) + i;
        // barycentrics from the edge distances (weight of vertex k: distance to the opposite edge)
        const double w0 = d1 * len[1], w1 = d2 * len[2], w2 = d0 * len[0];
        const double invz = (w0 * iz0 + w1 * iz1 + w2 * iz2) / (w0 + w1 + w2);
        const float z = static_cast<float>(1.0 / std::max(invz, 1e-9));
        if (dmin < kInside) {  // on the edge band: ambiguous if nearer than what is certain
          near[li] = 1;
          zn[li] = std::min(zn[li], z);
          continue;
        }
        if (z < z1[li]) {
          z2[li] = z1[li];
          z1[li] = z;
          id1[li] = ti;
        } else if (z < z2[li]) {
          z2[li] = z;
        }
      }
    }
  }
  out.sure.assign(n, -2);  // no triangle's box reaches beyond the union
  for (int j = gj0; j <= gj1; ++j)
    for (int i = gi0; i <= gi1; ++i) {
      const std::size_t li = static_cast<std::size_t>(j) * (W + 1) + i;
      if (id1[li] >= 0) {
        const bool clear = z2[li] >= z1[li] * 1.005f && !(near[li] && zn[li] < z1[li] * 1.005f);
        out.sure[li] = clear ? id1[li] : -1;
      } else {
        out.sure[li] = near[li] ? -1 : -2;
      }
    }
}

// ------------------------------------------------------------------------------------ table

UndistortTable::UndistortTable(const calib::CameraIntrinsics& c) : width(c.width_px), height(c.height_px) {
  xy.resize(static_cast<std::size_t>(width + 1) * (height + 1));
  // Newton on Distort(x) = d from the neighbour's solution (analytic Jacobian), checked to 1e-13; any
  // point that does not converge falls back to CameraIntrinsics::Undistort.
  auto jacobian = [&c](const Eigen::Vector2d& p) {
    const double x = p.x(), y = p.y(), r2 = x * x + y * y;
    const double rad = 1 + r2 * (c.k1 + r2 * (c.k2 + r2 * c.k3));
    const double drad = c.k1 + r2 * (2 * c.k2 + 3 * r2 * c.k3);  // d rad / d r2
    Eigen::Matrix2d J;
    J(0, 0) = rad + x * drad * 2 * x + 2 * c.p1 * y + c.p2 * 6 * x;
    J(0, 1) = x * drad * 2 * y + 2 * c.p1 * x + c.p2 * 2 * y;
    J(1, 0) = y * drad * 2 * x + c.p1 * 2 * x + 2 * c.p2 * y;
    J(1, 1) = rad + y * drad * 2 * y + c.p1 * 6 * y + 2 * c.p2 * x;
    return J;
  };
  for (int j = 0; j <= height; ++j) {
    Eigen::Vector2d guess((-0.5 - c.cx_px) / c.fx_px, (j - 0.5 - c.cy_px) / c.fy_px);
    if (j > 0) guess = xy[static_cast<std::size_t>(j - 1) * (width + 1)];
    for (int i = 0; i <= width; ++i) {
      const Eigen::Vector2d d((i - 0.5 - c.cx_px) / c.fx_px, (j - 0.5 - c.cy_px) / c.fy_px);
      Eigen::Vector2d x = guess;
      bool ok = false;
      for (int it = 0; it < 8; ++it) {
        const Eigen::Vector2d r = c.Distort(x) - d;
        if (r.norm() < 1e-14) {
          ok = true;
          break;
        }
        x -= jacobian(x).inverse() * r;
      }
      if (!ok) x = c.Undistort(d);
      xy[static_cast<std::size_t>(j) * (width + 1) + i] = x;
      guess = x;
    }
  }
}

}  // namespace ngarig::sim
