#pragma once
// Silhouette consistency as a hard rule (issue #16): carving may remove a voxel only while every
// silhouette pixel one in from the mask's edge (the views' masks at the time of the call, eroded by
// one pixel: Reconstruct makes them the hull's reprojection) whose ray (through the pixel centre, undistorted image) crosses it keeps another solid
// voxel on its ray. The result then still covers every silhouette pixel the hull covered, so it
// reprojects onto every silhouette as the hull does. Each test walks the rays from the voxel itself
// (a 3D DDA each way, which next to a solid interior stops within a step or two); the grid's occupancy
// is the only state. Not a public header.
#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "ngarig/planner/reconstruction.h"
#include "ngarig/planner/voxel_grid.h"
#include "view_set_impl.h"

namespace ngarig::planner {

class SilhouetteRays {
 public:
  // Tests against `grid` as it stands at each call (the caller carves it between calls).
  SilhouetteRays(const VoxelGrid& grid, const std::vector<PreparedView>& views);

  // Whether every silhouette pixel whose ray crosses the solid voxel `id` crosses another solid voxel.
  // Carve in the order of the calls, each voxel cleared before the next call.
  bool MayRemove(uint32_t id) const;

 private:
  // From the cell holding the point o + t_mid d, along the ray both ways: a solid cell other than it.
  bool AnotherSolidOnRay(const Eigen::Vector3i& cell, const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                         double t_mid) const;
  // Whether the cell's solid neighbours alone give every ray from o through the cube [lo, hi] another
  // solid voxel (a sufficient test that spares the per-pixel walks).
  bool NeighboursCatchEveryRay(const Eigen::Vector3i& cell, const Eigen::Vector3d& o, const Eigen::Vector3d& lo,
                               const Eigen::Vector3d& hi) const;

  const VoxelGrid& grid_;
  const std::vector<PreparedView>& views_;
  std::vector<Eigen::Matrix3d> ray_from_pixel_;  // per view: table-frame ray direction = M * (x_px, y_px, 1)
};

// The grid's reprojection into each view (undistorted geometry, CV_8UC1): 255 where the pixel centre's
// ray crosses a solid voxel's cube (found from the surface voxels, which every such ray meets first).
std::vector<cv::Mat> Reprojection(const VoxelGrid& grid, const std::vector<PreparedView>& views, int threads);

// ColourVoxels with the rule applied through `rays` (nullptr: without it); ColourVoxels itself builds
// them from the grid when options.silhouette_rule is set.
ColouringStats ColourVoxels(VoxelGrid& grid, const ViewSet& views, const ReconstructionOptions& options,
                            const SilhouetteRays* rays);

}  // namespace ngarig::planner
