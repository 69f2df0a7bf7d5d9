#pragma once
// A dense voxel grid in the views' frame (table or world), metres: occupancy and per-voxel colour.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <vector>

namespace ngarig::planner {

struct VoxelGrid {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();  // centre of voxel (0, 0, 0), metres
  double voxel_m = 0.002;                            // edge, metres
  Eigen::Vector3i dims = Eigen::Vector3i::Zero();    // voxels along x, y, z
  std::vector<uint8_t> occupied;                     // 1 = solid; x fastest, then y, then z
  // Colour of surface voxels as 0xRRGGBB with bit 24 set (0 = none), sRGB 8-bit.
  std::vector<uint32_t> colour;

  VoxelGrid() = default;
  VoxelGrid(const Eigen::Vector3d& origin_m, double voxel, const Eigen::Vector3i& n);

  std::size_t size() const { return occupied.size(); }
  std::size_t Index(int x, int y, int z) const {
    return static_cast<std::size_t>(x) + static_cast<std::size_t>(dims.x()) *
                                             (static_cast<std::size_t>(y) + static_cast<std::size_t>(dims.y()) * z);
  }
  Eigen::Vector3i Coord(std::size_t i) const {
    const auto nx = static_cast<std::size_t>(dims.x()), ny = static_cast<std::size_t>(dims.y());
    return {static_cast<int>(i % nx), static_cast<int>((i / nx) % ny), static_cast<int>(i / (nx * ny))};
  }
  bool Inside(int x, int y, int z) const {
    return x >= 0 && y >= 0 && z >= 0 && x < dims.x() && y < dims.y() && z < dims.z();
  }
  bool At(int x, int y, int z) const { return Inside(x, y, z) && occupied[Index(x, y, z)]; }
  Eigen::Vector3d Centre(int x, int y, int z) const { return origin + voxel_m * Eigen::Vector3d(x, y, z); }
  std::size_t Count() const;  // solid voxels
  double Volume() const { return static_cast<double>(Count()) * voxel_m * voxel_m * voxel_m; }
  // The box covered by the solid voxels (their outer faces); empty when none.
  Eigen::AlignedBox3d SolidBounds() const;
  // Solid voxels with at least one empty (or out-of-grid) 6-neighbour.
  std::vector<uint32_t> SurfaceVoxels() const;
};

// 6-connected components of the solid voxels (face neighbours, as the marching-cubes surface joins
// them); drops those smaller than `min_fraction` of the largest. Returns the number of voxels removed; `components` gets the number found (before dropping).
std::size_t RemoveSmallComponents(VoxelGrid& grid, double min_fraction, int* components = nullptr);
// Whether removing the solid voxel (x, y, z) keeps the topology of the solid (a simple point, Bertrand
// & Malandain 1994) in the (6, 26) topology of the marching-cubes surface (object 6-connected,
// background 26-connected): its solid 18-neighbours form one 6-connected set touching a face, and its
// empty 26-neighbours one 26-connected set. Removing simple
// voxels one at a time never splits a component, opens a tunnel or a cavity, nor closes one.
// Voxels beyond the grid count as empty. False for an empty voxel.
bool IsSimpleVoxel(const VoxelGrid& grid, int x, int y, int z);

// Fills empty regions not 26-connected to the grid's border (internal cavities). Returns voxels filled.
std::size_t FillCavities(VoxelGrid& grid);

// Squared Euclidean distance (in voxels squared) from every voxel to the nearest voxel where
// `target` is nonzero (exact, separable; voxels beyond the grid count as not target). threads: 0 = all
// cores, 1 = this thread (the lines of each pass are independent: the same result either way).
std::vector<float> SquaredDistanceTransform(const std::vector<uint8_t>& target, const Eigen::Vector3i& dims,
                                            int threads = 0);
// Morphological closing of the solid voxels with a ball of `radius` voxels, kept inside `limit` (same
// grid, nonzero = allowed): fills pits and tunnels narrower than the ball. Returns voxels added.
// keep_topology: only voxels that are simple once added (IsSimpleVoxel) go in, so the closing fills
// pits but never bridges a groove into a tunnel nor closes one.
std::size_t CloseWithin(VoxelGrid& grid, const std::vector<uint8_t>& limit, double radius, bool keep_topology = false,
                        int threads = 0);

// Shrinks the grid to the solid voxels' bounding box plus `pad` empty voxels on every side.
void CropToSolid(VoxelGrid& grid, int pad);

// Point cloud of the surface voxels' centres with their colours (binary little-endian PLY).
void SaveVoxelsPly(const VoxelGrid& grid, const std::filesystem::path& path);

}  // namespace ngarig::planner
