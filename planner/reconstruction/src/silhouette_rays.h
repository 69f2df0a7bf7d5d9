#pragma once
// Silhouette consistency as a hard rule (issue #16): per view, for every silhouette pixel of the
// undistorted image (the views' masks at construction), how many solid voxels its ray (through the pixel centre) crosses. Carving
// may remove a voxel only while every silhouette pixel (the views' masks at the time of the call:
// Reconstruct makes them the hull's reprojection) whose ray crosses it keeps another solid voxel on its
// ray: the result then still covers every silhouette pixel the hull covered, so it reprojects onto
// every silhouette as the hull does. Not a public header.
#include <cstdint>
#include <vector>

#include "ngarig/planner/reconstruction.h"
#include "ngarig/planner/voxel_grid.h"
#include "view_set_impl.h"

namespace ngarig::planner {

class SilhouetteRays {
 public:
  // Counts for the solid voxels of `grid` (a 3D DDA per silhouette pixel and view).
  SilhouetteRays(const VoxelGrid& grid, const std::vector<PreparedView>& views, int threads);

  // The pixels whose ray crosses voxel `id` all keep another solid voxel: removes it from the counts
  // and returns true; else changes nothing and returns false. Call in the order voxels are carved.
  bool TryRemove(uint32_t id);
  // Per view, CV_8UC1 (undistorted geometry): 255 where the pixel's ray crosses a solid voxel (the
  // grid's reprojection, as the counts stand); with min_voxels, where it crosses at least that many.
  std::vector<cv::Mat> Covered(int min_voxels = 1) const;
  // Silhouette pixels (all views) whose ray crosses no solid voxel of the grid given at construction.
  std::size_t uncovered_at_start() const { return uncovered_; }

 private:
  // Calls f(view, pixel index) for every silhouette pixel whose ray crosses voxel (x, y, z)'s cube.
  template <typename F>
  void ForEachRay(int x, int y, int z, F&& f) const;

  const VoxelGrid& grid_;
  const std::vector<PreparedView>& views_;
  std::vector<std::vector<uint16_t>> count_;  // per view, w * h (0 outside the silhouette)
  std::vector<Eigen::Matrix3d> table_from_camera_R_;
  std::vector<Eigen::Matrix3d> K_inv_;
  std::size_t uncovered_ = 0;
};

// The grid's reprojection into each view (undistorted geometry, CV_8UC1): 255 where the pixel centre's
// ray crosses a solid voxel's cube (found from the surface voxels, which every such ray meets first).
std::vector<cv::Mat> Reprojection(const VoxelGrid& grid, const std::vector<PreparedView>& views, int threads);

// ColourVoxels with the rule applied through `rays` (nullptr: without it); ColourVoxels itself builds
// them from the grid when options.silhouette_rule is set.
ColouringStats ColourVoxels(VoxelGrid& grid, const ViewSet& views, const ReconstructionOptions& options,
                            SilhouetteRays* rays);

}  // namespace ngarig::planner
