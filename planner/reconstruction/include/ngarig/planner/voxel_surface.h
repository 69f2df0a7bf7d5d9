#pragma once
// From voxels to a triangle mesh.
//  - MarchingCubes: an isosurface of a scalar field on a grid. The case table is built at start-up
//    from one rule applied face by face (on a face with two diagonal inside corners, the inside
//    corners are kept apart), so two cubes sharing a face always cut it the same way: the surface of
//    a field padded with "outside" is closed, edge- and vertex-manifold and consistently oriented.
//  - VoxelSurface: the reconstruction's mesh: marching cubes on the (slightly smoothed) occupancy,
//    vertex colours from the voxel colours; or the paper's convex hull of the surface voxels.
//  - ConvexHullMesh: the convex hull of points (CGAL convex_hull_3), the paper's Delaunay result.
#include <Eigen/Core>
#include <vector>

#include "ngarig/planner/mesh.h"
#include "ngarig/planner/reconstruction_options.h"
#include "ngarig/planner/voxel_grid.h"

namespace ngarig::planner {

// field: dims.x() * dims.y() * dims.z() samples, x fastest; sample (i, j, k) sits at
// origin + spacing * (i, j, k). A sample is inside when field >= iso; everything beyond the grid is
// outside. Faces are counter-clockwise seen from outside (normals point from inside to outside).
TriangleMesh MarchingCubes(const std::vector<float>& field, const Eigen::Vector3i& dims, const Eigen::Vector3d& origin,
                           double spacing, float iso);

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
