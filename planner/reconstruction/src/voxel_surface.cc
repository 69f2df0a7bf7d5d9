#include "ngarig/planner/voxel_surface.h"

#include <algorithm>
#include <cmath>

#include "ngarig/planner/reconstruction.h"

namespace ngarig::planner {

float SrgbToLinear(float c8) {
  const float c = std::clamp(c8 / 255.0f, 0.0f, 1.0f);
  return c <= 0.04045f ? c / 12.92f : std::pow((c + 0.055f) / 1.055f, 2.4f);
}

float LinearToSrgb8(float l) {
  l = std::clamp(l, 0.0f, 1.0f);
  const float c = l <= 0.0031308f ? 12.92f * l : 1.055f * std::pow(l, 1.0f / 2.4f) - 0.055f;
  return 255.0f * c;
}

namespace {

constexpr int kSurfaceSmoothingIterations = 10;  // Taubin lambda|mu pairs on the marching-cubes mesh

// Colours of the mesh's vertices from the coloured voxels within 1.5 voxels (inverse-distance
// weighted), falling back to a wider search, then to grey.
void ColourVertices(TriangleMesh& mesh, const VoxelGrid& g) {
  mesh.colors.assign(mesh.vertices.size(), Eigen::Vector3f(0.5f, 0.5f, 0.5f));
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    const Eigen::Vector3d q = (mesh.vertices[i] - g.origin) / g.voxel_m;
    for (const int reach : {1, 2, 3}) {
      Eigen::Vector3d acc = Eigen::Vector3d::Zero();
      double wsum = 0;
      const int cx = static_cast<int>(std::lround(q.x())), cy = static_cast<int>(std::lround(q.y())),
                cz = static_cast<int>(std::lround(q.z()));
      for (int z = cz - reach; z <= cz + reach; ++z)
        for (int y = cy - reach; y <= cy + reach; ++y)
          for (int x = cx - reach; x <= cx + reach; ++x) {
            if (!g.Inside(x, y, z)) continue;
            const uint32_t c = g.colour[g.Index(x, y, z)];
            if (!c || !g.occupied[g.Index(x, y, z)]) continue;
            const double d = (Eigen::Vector3d(x, y, z) - q).norm();
            const double w = 1.0 / (0.25 + d * d);
            acc += w * Eigen::Vector3d(SrgbToLinear(static_cast<float>((c >> 16) & 255)),
                                       SrgbToLinear(static_cast<float>((c >> 8) & 255)),
                                       SrgbToLinear(static_cast<float>(c & 255)));
            wsum += w;
          }
      if (wsum > 0) {
        mesh.colors[i] = (acc / wsum).cast<float>();
        break;
      }
    }
  }
}

}  // namespace

TriangleMesh VoxelSurface(const VoxelGrid& g, const ReconstructionOptions& o) {
  if (g.Count() == 0) throw ReconstructionError("no solid voxel left to make a surface from");
  TriangleMesh mesh;
  if (o.surface == SurfaceMethod::kConvexHull) {
    std::vector<Eigen::Vector3d> pts;
    for (const uint32_t i : g.SurfaceVoxels()) {
      const Eigen::Vector3i c = g.Coord(i);
      pts.push_back(g.Centre(c.x(), c.y(), c.z()));
    }
    mesh = ConvexHullMesh(pts);
  } else {
    // Marching cubes on the occupancy itself, so that the mesh has exactly the voxels' topology
    // ((6, 26): solid joined through faces), then Taubin's smoothing of the vertices, which removes the
    // staircase without shrinking and keeps the topology (smoothing the field first would open thin
    // walls and cut thin bars, changing the genus).
    std::vector<float> field(g.size());
    for (std::size_t i = 0; i < g.size(); ++i) field[i] = g.occupied[i] ? 1.0f : 0.0f;
    mesh = MarchingCubes(field, g.dims, g.origin, g.voxel_m, 0.5f);
    if (o.smooth) TaubinSmooth(mesh, kSurfaceSmoothingIterations);
  }
  ColourVertices(mesh, g);
  return mesh;
}

}  // namespace ngarig::planner
