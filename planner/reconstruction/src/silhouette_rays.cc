#include "silhouette_rays.h"

#include <algorithm>
#include <atomic>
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

SilhouetteRays::SilhouetteRays(const VoxelGrid& grid, const std::vector<PreparedView>& views, int threads)
    : grid_(grid), views_(views), count_(views.size()), table_from_camera_R_(views.size()), K_inv_(views.size()) {
  const double s = grid.voxel_m;
  const Eigen::Vector3d lo = grid.origin - Eigen::Vector3d::Constant(0.5 * s);
  const Eigen::Vector3d hi = lo + s * grid.dims.cast<double>();
  std::atomic<std::size_t> uncovered{0};
  for (std::size_t v = 0; v < views.size(); ++v) {
    const PreparedView& pv = views[v];
    table_from_camera_R_[v] = pv.camera_from_table_R.transpose();
    Eigen::Matrix3d K;
    K << pv.camera.fx_px, 0, pv.camera.cx_px, 0, pv.camera.fy_px, pv.camera.cy_px, 0, 0, 1;
    K_inv_[v] = K.inverse();
  }
  ParallelFor(threads, static_cast<int>(views.size()), [&](int vi) {
    const auto v = static_cast<std::size_t>(vi);
    const PreparedView& pv = views[v];
    auto& cnt = count_[v];
    cnt.assign(static_cast<std::size_t>(pv.w) * static_cast<std::size_t>(pv.h), 0);
    if (!pv.used) return;
    std::size_t local_uncovered = 0;
    const Eigen::Vector3d o = pv.centre;
    for (int y = 0; y < pv.h; ++y) {
      const uint8_t* m = pv.mask.ptr<uint8_t>(y);
      for (int x = 0; x < pv.w; ++x) {
        if (!m[x]) continue;
        const Eigen::Vector3d d = table_from_camera_R_[v] * (K_inv_[v] * Eigen::Vector3d(x, y, 1.0));
        double t0, t1;
        int n = 0;
        if (Slabs(o, d, lo, hi, t0, t1)) {
          // Amanatides & Woo's traversal from the entry point.
          const Eigen::Vector3d p = (o + (t0 + 1e-9 * (t1 - t0)) * d - lo) / s;
          Eigen::Vector3i c(std::clamp(static_cast<int>(std::floor(p.x())), 0, grid.dims.x() - 1),
                            std::clamp(static_cast<int>(std::floor(p.y())), 0, grid.dims.y() - 1),
                            std::clamp(static_cast<int>(std::floor(p.z())), 0, grid.dims.z() - 1));
          int step[3];
          double t_max[3], t_delta[3];
          for (int a = 0; a < 3; ++a) {
            if (d[a] > 0) {
              step[a] = 1;
              t_delta[a] = s / d[a];
              t_max[a] = t0 + ((c[a] + 1) - p[a]) * t_delta[a];
            } else if (d[a] < 0) {
              step[a] = -1;
              t_delta[a] = -s / d[a];
              t_max[a] = t0 + (p[a] - c[a]) * t_delta[a];
            } else {
              step[a] = 0;
              t_delta[a] = t_max[a] = std::numeric_limits<double>::infinity();
            }
          }
          while (true) {
            if (grid.occupied[grid.Index(c.x(), c.y(), c.z())] && n < 65535) ++n;
            const int a = t_max[0] < t_max[1] ? (t_max[0] < t_max[2] ? 0 : 2) : (t_max[1] < t_max[2] ? 1 : 2);
            if (t_max[a] > t1) break;
            c[a] += step[a];
            if (c[a] < 0 || c[a] >= grid.dims[a]) break;
            t_max[a] += t_delta[a];
          }
        }
        cnt[static_cast<std::size_t>(y) * static_cast<std::size_t>(pv.w) + static_cast<std::size_t>(x)] =
            static_cast<uint16_t>(n);
        local_uncovered += n == 0;
      }
    }
    uncovered += local_uncovered;
  });
  uncovered_ = uncovered;
}

template <typename F>
void SilhouetteRays::ForEachRay(int x, int y, int z, F&& f) const {
  const double s = grid_.voxel_m;
  // The cube, a hair larger than the traversal's cells: every ray the traversal counted is found here.
  const Eigen::Vector3d c = grid_.Centre(x, y, z);
  const Eigen::Vector3d lo = c - Eigen::Vector3d::Constant(0.5 * s * (1 + 1e-6));
  const Eigen::Vector3d hi = c + Eigen::Vector3d::Constant(0.5 * s * (1 + 1e-6));
  for (std::size_t v = 0; v < views_.size(); ++v) {
    const PreparedView& pv = views_[v];
    if (!pv.used) continue;
    float umin, umax, vmin, vmax;
    if (!ProjectBox(pv, lo, hi, umin, umax, vmin, vmax)) continue;
    const int x0 = std::max(0, static_cast<int>(std::floor(umin)) - 1);
    const int x1 = std::min(pv.w - 1, static_cast<int>(std::ceil(umax)) + 1);
    const int y0 = std::max(0, static_cast<int>(std::floor(vmin)) - 1);
    const int y1 = std::min(pv.h - 1, static_cast<int>(std::ceil(vmax)) + 1);
    for (int py = y0; py <= y1; ++py) {
      const uint8_t* m = pv.mask.ptr<uint8_t>(py);
      for (int px = x0; px <= x1; ++px) {
        if (!m[px]) continue;
        const Eigen::Vector3d d = table_from_camera_R_[v] * (K_inv_[v] * Eigen::Vector3d(px, py, 1.0));
        double t0, t1;
        if (!Slabs(pv.centre, d, lo, hi, t0, t1)) continue;
        f(v, static_cast<std::size_t>(py) * static_cast<std::size_t>(pv.w) + static_cast<std::size_t>(px));
      }
    }
  }
}

bool SilhouetteRays::TryRemove(uint32_t id) {
  const Eigen::Vector3i c = grid_.Coord(id);
  bool ok = true;
  ForEachRay(c.x(), c.y(), c.z(), [&](std::size_t v, std::size_t p) { ok = ok && count_[v][p] >= 2; });
  if (!ok) return false;
  ForEachRay(c.x(), c.y(), c.z(), [&](std::size_t v, std::size_t p) { --count_[v][p]; });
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
    for (const uint32_t id : surface) {
      const Eigen::Vector3i c = grid.Coord(id);
      const Eigen::Vector3d ctr = grid.Centre(c.x(), c.y(), c.z());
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

std::vector<cv::Mat> SilhouetteRays::Covered(int min_voxels) const {
  std::vector<cv::Mat> out(views_.size());
  for (std::size_t v = 0; v < views_.size(); ++v) {
    const PreparedView& pv = views_[v];
    out[v] = cv::Mat(pv.h, pv.w, CV_8UC1, cv::Scalar(0));
    for (int y = 0; y < pv.h; ++y) {
      auto* o = out[v].ptr<uint8_t>(y);
      const uint16_t* n = count_[v].data() + static_cast<std::size_t>(y) * static_cast<std::size_t>(pv.w);
      for (int x = 0; x < pv.w; ++x) o[x] = n[x] >= min_voxels ? 255 : 0;
    }
  }
  return out;
}

}  // namespace ngarig::planner
