#include "silhouette_rays.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/core.hpp>

#include "parallel.h"

namespace ngarig::planner {
namespace {

// Entry and exit of the ray o + t d (t >= 0) through the box [lo, hi]; false when it misses.
bool Slabs(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi,
           double& t0, double& t1) {
  t0 = 0;
  t1 = std::numeric_limits<double>::infinity();
  for (int a = 0; a < 3; ++a) {
    if (std::abs(d[a]) < 1e-15) {
      if (o[a] < lo[a] || o[a] > hi[a]) return false;
      continue;
    }
    double ta = (lo[a] - o[a]) / d[a], tb = (hi[a] - o[a]) / d[a];
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
    if (t0 > t1) return false;
  }
  return true;
}

// The image rectangle (pixel units, unclipped) the box [lo, hi] projects to in view pv; false when a
// corner lies behind the camera.
bool ProjectBox(const PreparedView& pv, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, float& umin, float& umax,
                float& vmin, float& vmax) {
  umin = vmin = 1e30f;
  umax = vmax = -1e30f;
  for (int k = 0; k < 8; ++k) {
    float hu, hv, hw;
    pv.Project(static_cast<float>((k & 1) ? hi.x() : lo.x()), static_cast<float>((k & 2) ? hi.y() : lo.y()),
               static_cast<float>((k & 4) ? hi.z() : lo.z()), hu, hv, hw);
    if (hw <= 1e-6f) return false;
    umin = std::min(umin, hu / hw), umax = std::max(umax, hu / hw);
    vmin = std::min(vmin, hv / hw), vmax = std::max(vmax, hv / hw);
  }
  return true;
}

}  // namespace

SilhouetteRays::SilhouetteRays(const VoxelGrid& grid, const std::vector<PreparedView>& views)
    : grid_(grid), views_(views), ray_from_pixel_(views.size()) {
  for (std::size_t v = 0; v < views.size(); ++v) {
    const PreparedView& pv = views[v];
    Eigen::Matrix3d K;
    K << pv.camera.fx_px, 0, pv.camera.cx_px, 0, pv.camera.fy_px, pv.camera.cy_px, 0, 0, 1;
    ray_from_pixel_[v] = pv.camera_from_table_R.transpose() * K.inverse();
  }
}

namespace {

// Amanatides & Woo's traversal on the grid's linear index, from a cell along a direction, up to the
// grid's face or a ray parameter limit.
struct Walk {
  std::ptrdiff_t idx;
  std::ptrdiff_t step[3];
  int remaining[3];
  double u_max[3], u_delta[3];
  double u_limit;
  bool done = false;

  // p: a point in the cell, in cell units from the grid's corner; e: the direction (metres per unit u).
  Walk(const Eigen::Vector3i& cell, const Eigen::Vector3d& p, const Eigen::Vector3d& e, double s, const int dims[3],
       const std::ptrdiff_t stride[3], double limit)
      : idx(cell.x() + cell.y() * stride[1] + cell.z() * stride[2]), u_limit(limit) {
    for (int a = 0; a < 3; ++a) {
      const int c = cell[a];
      if (e[a] > 0) {
        step[a] = stride[a];
        remaining[a] = dims[a] - 1 - c;
        u_delta[a] = s / e[a];
        u_max[a] = std::max(0.0, ((c + 1) - p[a]) * u_delta[a]);
      } else if (e[a] < 0) {
        step[a] = -stride[a];
        remaining[a] = c;
        u_delta[a] = -s / e[a];
        u_max[a] = std::max(0.0, (p[a] - c) * u_delta[a]);
      } else {
        step[a] = 0;
        remaining[a] = 0;
        u_delta[a] = u_max[a] = std::numeric_limits<double>::infinity();
      }
    }
  }
  // Into the next cell; false (and done) when the walk has left the grid or passed its limit.
  bool Next() {
    const int a = u_max[0] < u_max[1] ? (u_max[0] < u_max[2] ? 0 : 2) : (u_max[1] < u_max[2] ? 1 : 2);
    if (u_max[a] > u_limit || remaining[a] == 0) return !(done = true);
    --remaining[a];
    idx += step[a];
    u_max[a] += u_delta[a];
    return true;
  }
};

}  // namespace

bool SilhouetteRays::AnotherSolidOnRay(const Eigen::Vector3i& cell, const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                                       double t_mid) const {
  const double s = grid_.voxel_m;
  const int dims[3] = {grid_.dims.x(), grid_.dims.y(), grid_.dims.z()};
  const std::ptrdiff_t stride[3] = {1, dims[0], static_cast<std::ptrdiff_t>(dims[0]) * dims[1]};
  const uint8_t* occ = grid_.occupied.data();
  // The point of the ray inside the cell, in cell units from the grid's corner.
  const Eigen::Vector3d p = (o + t_mid * d - (grid_.origin - Eigen::Vector3d::Constant(0.5 * s))) / s;
  // Away from the camera and towards it (up to the camera centre), a step each in turn: next to a
  // solid interior one of the two meets a solid cell within a step or two.
  Walk away(cell, p, d, s, dims, stride, std::numeric_limits<double>::infinity());
  Walk towards(cell, p, -d, s, dims, stride, t_mid);
  while (!away.done || !towards.done) {
    if (!away.done && away.Next() && occ[away.idx]) return true;
    if (!towards.done && towards.Next() && occ[towards.idx]) return true;
  }
  return false;
}

bool SilhouetteRays::NeighboursCatchEveryRay(const Eigen::Vector3i& cell, const Eigen::Vector3d& o,
                                             const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) const {
  // A ray from o through the cube leaves it into a neighbour whose offset on each axis is 0 or the
  // sign of the ray's direction there (both signs where the directions from o to the cube's corners
  // differ in sign). If every such neighbour is solid, on the far side or on the near side (towards
  // the camera), every ray of the view through the cube crosses another solid voxel.
  int range[3][2];  // per axis, the offsets away from the camera: [first, last]
  for (int a = 0; a < 3; ++a) {
    const double e0 = lo[a] - o[a], e1 = hi[a] - o[a];
    if (e0 > 0) range[a][0] = 0, range[a][1] = 1;
    else if (e1 < 0) range[a][0] = -1, range[a][1] = 0;
    else range[a][0] = -1, range[a][1] = 1;
  }
  for (const int side : {1, -1}) {
    bool all = true;
    for (int dz = range[2][0]; dz <= range[2][1] && all; ++dz)
      for (int dy = range[1][0]; dy <= range[1][1] && all; ++dy)
        for (int dx = range[0][0]; dx <= range[0][1] && all; ++dx)
          if (dx || dy || dz) all = grid_.At(cell.x() + side * dx, cell.y() + side * dy, cell.z() + side * dz);
    if (all) return true;
  }
  return false;
}

bool SilhouetteRays::MayRemove(uint32_t id) const {
  const Eigen::Vector3i cell = grid_.Coord(id);
  const double s = grid_.voxel_m;
  // The cube, a hair larger than the traversal's cells: every ray that crosses the cell is tested.
  const Eigen::Vector3d c = grid_.Centre(cell.x(), cell.y(), cell.z());
  const Eigen::Vector3d lo = c - Eigen::Vector3d::Constant(0.5 * s * (1 + 1e-6));
  const Eigen::Vector3d hi = c + Eigen::Vector3d::Constant(0.5 * s * (1 + 1e-6));
  // A ray through a pixel centre meets the cube only if the centre lies inside the cube's projection:
  // the integer pixels of its bounding rectangle, widened by far more than the float projection's error.
  constexpr float kMargin_px = 0.01f;
  for (std::size_t v = 0; v < views_.size(); ++v) {
    const PreparedView& pv = views_[v];
    if (!pv.used) continue;
    if (NeighboursCatchEveryRay(cell, pv.centre, lo, hi)) continue;
    float umin, umax, vmin, vmax;
    if (!ProjectBox(pv, lo, hi, umin, umax, vmin, vmax)) continue;
    const int x0 = std::max(0, static_cast<int>(std::ceil(umin - kMargin_px)));
    const int x1 = std::min(pv.w - 1, static_cast<int>(std::floor(umax + kMargin_px)));
    const int y0 = std::max(0, static_cast<int>(std::ceil(vmin - kMargin_px)));
    const int y1 = std::min(pv.h - 1, static_cast<int>(std::floor(vmax + kMargin_px)));
    const Eigen::Matrix3d& M = ray_from_pixel_[v];
    for (int py = y0; py <= y1; ++py) {
      // The mask's own edge pixels are only partly object (half coverage makes them object), and
      // keeping their rays covered kept one-voxel spikes standing above a mug's rim (observed p90
      // 8.35 mm against its hull's 7.10): the rule keeps the pixels one in from the edge (the colour
      // test's) covered. Measured on the suite: docs/reconstruction.md.
      const uint8_t* m = pv.colour_mask.ptr<uint8_t>(py);
      Eigen::Vector3d d = M * Eigen::Vector3d(x0, py, 1.0);
      for (int px = x0; px <= x1; ++px, d += M.col(0)) {
        if (!m[px]) continue;
        double t0, t1;
        if (!Slabs(pv.centre, d, lo, hi, t0, t1)) continue;
        if (!AnotherSolidOnRay(cell, pv.centre, d, 0.5 * (t0 + t1))) return false;
      }
    }
  }
  return true;
}

std::vector<cv::Mat> Reprojection(const VoxelGrid& grid, const std::vector<PreparedView>& views, int threads) {
  std::vector<cv::Mat> out(views.size());
  const std::vector<uint32_t> surface = grid.SurfaceVoxels();
  const double s = grid.voxel_m;
  ParallelFor(threads, static_cast<int>(views.size()), [&](int vi) {
    const PreparedView& pv = views[static_cast<std::size_t>(vi)];
    cv::Mat& m = out[static_cast<std::size_t>(vi)];
    m = cv::Mat(pv.h, pv.w, CV_8UC1, cv::Scalar(0));
    const Eigen::Matrix3d R = pv.camera_from_table_R.transpose();
    Eigen::Matrix3d K;
    K << pv.camera.fx_px, 0, pv.camera.cx_px, 0, pv.camera.fy_px, pv.camera.cy_px, 0, 0, 1;
    const Eigen::Matrix3d Kinv = K.inverse();
    // A voxel whose pixels are all set already changes nothing. Its pixels lie within a box around
    // its centre's projection: the voxel is within its circumscribed sphere (radius rho), whose
    // image is within f rho sqrt(1 + tan^2) / (depth - rho) <= rho (f + |u - c|) / (depth - rho) of
    // the centre's along each axis (tan = (u - c) / f, the centre's direction off the axis).
    const double rho = 0.5 * std::sqrt(3.0) * s;
    auto covered_already = [&](const Eigen::Vector3d& ctr) {
      float hu, hv, hw;
      pv.Project(static_cast<float>(ctr.x()), static_cast<float>(ctr.y()), static_cast<float>(ctr.z()), hu, hv, hw);
      if (hw <= 2 * rho) return false;
      const double u = hu / hw, v = hv / hw;
      const double ru = rho * (pv.camera.fx_px + std::abs(u - pv.camera.cx_px)) / (hw - rho) + 1;
      const double rv = rho * (pv.camera.fy_px + std::abs(v - pv.camera.cy_px)) / (hw - rho) + 1;
      if (ru > 8 || rv > 8) return false;
      const int x0 = std::max(0, static_cast<int>(std::floor(u - ru))), x1 = std::min(pv.w - 1, static_cast<int>(std::ceil(u + ru)));
      const int y0 = std::max(0, static_cast<int>(std::floor(v - rv))), y1 = std::min(pv.h - 1, static_cast<int>(std::ceil(v + rv)));
      if (x0 > x1 || y0 > y1) return false;
      for (int py = y0; py <= y1; ++py) {
        const uint8_t* row = m.ptr<uint8_t>(py);
        for (int px = x0; px <= x1; ++px)
          if (!row[px]) return false;
      }
      return true;
    };
    for (const uint32_t id : surface) {
      const Eigen::Vector3i c = grid.Coord(id);
      const Eigen::Vector3d ctr = grid.Centre(c.x(), c.y(), c.z());
      if (covered_already(ctr)) continue;
      const Eigen::Vector3d lo = ctr - Eigen::Vector3d::Constant(0.5 * s), hi = ctr + Eigen::Vector3d::Constant(0.5 * s);
      float umin, umax, vmin, vmax;
      if (!ProjectBox(pv, lo, hi, umin, umax, vmin, vmax)) continue;
      const int x0 = std::max(0, static_cast<int>(std::ceil(umin))), x1 = std::min(pv.w - 1, static_cast<int>(std::floor(umax)));
      const int y0 = std::max(0, static_cast<int>(std::ceil(vmin))), y1 = std::min(pv.h - 1, static_cast<int>(std::floor(vmax)));
      for (int py = y0; py <= y1; ++py) {
        auto* row = m.ptr<uint8_t>(py);
        for (int px = x0; px <= x1; ++px) {
          if (row[px]) continue;
          double t0, t1;
          if (Slabs(pv.centre, R * (Kinv * Eigen::Vector3d(px, py, 1.0)), lo, hi, t0, t1)) row[px] = 255;
        }
      }
    }
  });
  return out;
}

}  // namespace ngarig::planner
