#pragma once
// From voxels to a triangle mesh.
//  - MarchingCubes (ngarig/planner/marching_cubes.h, in ngarig_mesh): an isosurface of a scalar field.
//  - VoxelSurface: the reconstruction's mesh: marching cubes on the (slightly smoothed) occupancy,
//    vertex colours from the voxel colours; or the paper's convex hull of the surface voxels.
//  - ConvexHullMesh: the convex hull of points (CGAL convex_hull_3), the paper's Delaunay result.
#include <Eigen/Core>
#include <vector>

#include "ngarig/planner/marching_cubes.h"
#include "ngarig/planner/mesh.h"
#include "ngarig/planner/reconstruction_options.h"
#include "ngarig/planner/voxel_grid.h"

namespace ngarig::planner {

// The mesh of the solid voxels (options.surface, options.smooth). Throws ReconstructionError when
// the grid has no solid voxel.
TriangleMesh VoxelSurface(const VoxelGrid& grid, const ReconstructionOptions& options);

// The convex hull of the points as a closed mesh (outward faces). Throws InputError for fewer than
// four points or points that do not span a volume.
TriangleMesh ConvexHullMesh(const std::vector<Eigen::Vector3d>& points);

// sRGB 8-bit -> linear [0, 1] (the mesh's colour convention) and back.
float SrgbToLinear(float c8);
float LinearToSrgb8(float linear);

}  // namespace ngarig::planner
