#pragma once
// Marching cubes: an isosurface of a scalar field on a grid, shared by the reconstruction (its voxel
// surface), the simulator (objects given as signed distance fields) and the tests. The case table is
// built at start-up from one rule applied face by face (on a face with two diagonal inside corners,
// the inside corners are kept apart), so two cubes sharing a face always cut it the same way: the
// surface of a field padded with "outside" is closed, edge- and vertex-manifold and consistently
// oriented.
#include <Eigen/Core>
#include <vector>

#include "ngarig/planner/mesh.h"

namespace ngarig::planner {

// field: dims.x() * dims.y() * dims.z() samples, x fastest; sample (i, j, k) sits at
// origin + spacing * (i, j, k). A sample is inside when field >= iso; everything beyond the grid is
// outside. Faces are counter-clockwise seen from outside (normals point from inside to outside).
// Throws std::invalid_argument when the field's size does not match dims.
TriangleMesh MarchingCubes(const std::vector<float>& field, const Eigen::Vector3i& dims, const Eigen::Vector3d& origin,
                           double spacing, float iso);

}  // namespace ngarig::planner
