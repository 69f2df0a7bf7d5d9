#include "ngarig/planner/voxel_grid.h"
#include "ngarig/util/atomic_write.h"

#include <algorithm>
#include <bit>
#include <cstring>
#include <fstream>

#include "ngarig/planner/reconstruction_options.h"
#include "ngarig/util/parallel.h"
#include "ngarig/util/union_find.h"

namespace ngarig::planner {

VoxelGrid::VoxelGrid(const Eigen::Vector3d& origin_m, double voxel, const Eigen::Vector3i& n)
    : origin(origin_m), voxel_m(voxel), dims(n) {
  const std::size_t total = static_cast<std::size_t>(n.x()) * static_cast<std::size_t>(n.y()) * static_cast<std::size_t>(n.z());
  occupied.assign(total, 0);
  colour.assign(total, 0);
}

std::size_t VoxelGrid::Count() const {
  return static_cast<std::size_t>(std::count(occupied.begin(), occupied.end(), uint8_t{1}));
}

namespace {

// The box of a grid's solid voxels (indices): per row along x, its first and last solid voxel.
Eigen::AlignedBox3i SolidIndexBox(const VoxelGrid& g) {
  Eigen::AlignedBox3i b;
  const std::size_t nx = static_cast<std::size_t>(g.dims.x());
  for (int z = 0; z < g.dims.z(); ++z)
    for (int y = 0; y < g.dims.y(); ++y) {
      const uint8_t* row = g.occupied.data() + g.Index(0, y, z);
      const uint8_t* first = std::find_if(row, row + nx, [](uint8_t v) { return v != 0; });
      if (first == row + nx) continue;
      std::size_t last = nx - 1;
      while (!row[last]) --last;
      b.extend(Eigen::Vector3i(static_cast<int>(first - row), y, z));
      b.extend(Eigen::Vector3i(static_cast<int>(last), y, z));
    }
  return b;
}

}  // namespace

Eigen::AlignedBox3d VoxelGrid::SolidBounds() const {
  const Eigen::AlignedBox3i b = SolidIndexBox(*this);
  Eigen::AlignedBox3d out;
  if (b.isEmpty()) return out;
  out.extend(origin + voxel_m * (b.min().cast<double>() - Eigen::Vector3d::Constant(0.5)));
  out.extend(origin + voxel_m * (b.max().cast<double>() + Eigen::Vector3d::Constant(0.5)));
  return out;
}

std::vector<uint32_t> VoxelGrid::SurfaceVoxels() const {
  std::vector<uint32_t> out;
  for (int z = 0; z < dims.z(); ++z)
    for (int y = 0; y < dims.y(); ++y)
      for (int x = 0; x < dims.x(); ++x) {
        const std::size_t i = Index(x, y, z);
        if (!occupied[i]) continue;
        if (!At(x - 1, y, z) || !At(x + 1, y, z) || !At(x, y - 1, z) || !At(x, y + 1, z) || !At(x, y, z - 1) ||
            !At(x, y, z + 1))
          out.push_back(static_cast<uint32_t>(i));
      }
  return out;
}

bool IsSimpleVoxel(const VoxelGrid& g, int x, int y, int z) {
  if (!g.At(x, y, z)) return false;
  // The 3x3x3 neighbourhood, index (dx+1) + 3 (dy+1) + 9 (dz+1); 13 is the voxel itself.
  bool solid[27];
  for (int k = 0; k < 27; ++k) solid[k] = k != 13 && g.At(x + k % 3 - 1, y + (k / 3) % 3 - 1, z + k / 9 - 1);
  auto offsets = [](int k) { return Eigen::Vector3i(k % 3 - 1, (k / 3) % 3 - 1, k / 9 - 1); };
  auto flood = [&](int seed, bool want_solid, int adjacency, bool in18, int* mark, int label) {
    int stack[27], top = 0;
    stack[top++] = seed;
    mark[seed] = label;
    while (top) {
      const int a = stack[--top];
      const Eigen::Vector3i pa = offsets(a);
      for (int b = 0; b < 27; ++b) {
        if (b == 13 || mark[b] || solid[b] != want_solid) continue;
        const Eigen::Vector3i pb = offsets(b);
        if (in18 && pb.cwiseAbs().sum() == 3) continue;  // corners are not in the 18-neighbourhood
        const Eigen::Vector3i d = (pa - pb).cwiseAbs();
        if (d.maxCoeff() > 1) continue;
        if (adjacency == 6 && d.sum() != 1) continue;
        mark[b] = label;
        stack[top++] = b;
      }
    }
  };
  // (6, 26) topology, the one the marching cubes surface has (its table keeps diagonal inside corners
  // apart: solid voxels are joined through faces only). The solid 18-neighbours: exactly one
  // 6-connected set that touches one of the 6 faces.
  int mark[27] = {0};
  int objects = 0;
  for (const int face : {4, 10, 12, 14, 16, 22})
    if (solid[face] && !mark[face]) flood(face, true, 6, true, mark, ++objects);
  if (objects != 1) return false;
  // The empty 26-neighbours: exactly one 26-connected set.
  int bg[27] = {0};
  int empties = 0;
  for (int k = 0; k < 27; ++k)
    if (k != 13 && !solid[k] && !bg[k]) flood(k, false, 26, false, bg, ++empties);
  return empties == 1;
}

namespace {

// Flood fills over a grid (x fastest, then y, then z) without a division or a bounds check per
// neighbour for the voxels off the box's faces: their neighbours are at fixed index offsets.
struct GridSteps {
  int X, Y, Z;
  explicit GridSteps(const Eigen::Vector3i& d) : X(d.x()), Y(d.y()), Z(d.z()) {}
  // Calls f(neighbour index) for the neighbours of i (6: faces, 26: faces, edges and corners).
  template <int kConnectivity, typename F>
  void ForNeighbours(std::size_t i, F&& f) const {
    const std::size_t sx = 1, sy = static_cast<std::size_t>(X), sz = static_cast<std::size_t>(X) * static_cast<std::size_t>(Y);
    const int x = static_cast<int>(i % sy);
    const std::size_t r = i / sy;
    const int y = static_cast<int>(r % static_cast<std::size_t>(Y)), z = static_cast<int>(r / static_cast<std::size_t>(Y));
    const bool interior = x > 0 && y > 0 && z > 0 && x + 1 < X && y + 1 < Y && z + 1 < Z;
    if constexpr (kConnectivity == 6) {
      if (interior) {
        f(i + sx), f(i - sx), f(i + sy), f(i - sy), f(i + sz), f(i - sz);
        return;
      }
      if (x + 1 < X) f(i + sx);
      if (x > 0) f(i - sx);
      if (y + 1 < Y) f(i + sy);
      if (y > 0) f(i - sy);
      if (z + 1 < Z) f(i + sz);
      if (z > 0) f(i - sz);
    } else {
      for (int dz = -1; dz <= 1; ++dz)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx) {
            if (!(dx || dy || dz)) continue;
            if (!interior && (x + dx < 0 || y + dy < 0 || z + dz < 0 || x + dx >= X || y + dy >= Y || z + dz >= Z))
              continue;
            // i + dx + X (dy + Y dz), in unsigned arithmetic (wraps back into range)
            f(i + static_cast<std::size_t>(static_cast<std::ptrdiff_t>(dx)) +
              sy * static_cast<std::size_t>(static_cast<std::ptrdiff_t>(dy)) +
              sz * static_cast<std::size_t>(static_cast<std::ptrdiff_t>(dz)));
          }
    }
  }
};

}  // namespace

std::size_t RemoveSmallComponents(VoxelGrid& g, double min_fraction, int* components) {
  const std::size_t n = g.size();
  const GridSteps steps(g.dims);
  std::vector<int32_t> label(n, -1);
  std::vector<std::size_t> sizes;
  std::vector<uint32_t> stack;
  const uint8_t* solid = g.occupied.data();
  for (std::size_t s = 0; s < n; ++s) {
    if (!solid[s] || label[s] >= 0) continue;
    const int id = static_cast<int>(sizes.size());
    std::size_t count = 0;
    stack.assign(1, static_cast<uint32_t>(s));
    label[s] = id;
    while (!stack.empty()) {
      const uint32_t i = stack.back();
      stack.pop_back();
      ++count;
      // Face neighbours (6-connectivity, as the marching cubes surface joins voxels).
      steps.ForNeighbours<6>(i, [&](std::size_t j) {
        if (solid[j] && label[j] < 0) {
          label[j] = id;
          stack.push_back(static_cast<uint32_t>(j));
        }
      });
    }
    sizes.push_back(count);
  }
  if (components) *components = static_cast<int>(sizes.size());
  if (sizes.empty()) return 0;
  const std::size_t largest = *std::max_element(sizes.begin(), sizes.end());
  std::size_t removed = 0;
  for (std::size_t i = 0; i < n; ++i)
    if (label[i] >= 0 && static_cast<double>(sizes[static_cast<std::size_t>(label[i])]) < min_fraction * static_cast<double>(largest)) {
      g.occupied[i] = 0;
      g.colour[i] = 0;
      ++removed;
    }
  return removed;
}

std::size_t FillCavities(VoxelGrid& g) {
  // The empty space is 26-connected (the dual of the solid's 6-connectivity). It is labelled by runs
  // along x (a row's empty voxels between solid ones): two runs of neighbouring rows (y and z each
  // within one) touch where they overlap or meet diagonally (within one voxel in x); a run on the
  // grid's border is outside. Union-find over the runs: at 1 mm the grid has ~10^7 empty voxels and
  // ~10^5 runs (a voxel-by-voxel flood fill was the slowest step of the surface's clean-up).
  const Eigen::Vector3i d = g.dims;
  const int nx = d.x(), ny = d.y(), nz = d.z();
  if (g.size() == 0) return 0;
  struct Run {
    int x0, x1;  // inclusive
  };
  std::vector<Run> runs;
  const std::size_t rows = static_cast<std::size_t>(ny) * static_cast<std::size_t>(nz);
  std::vector<uint32_t> row_start(rows + 1, 0);
  const uint8_t* solid = g.occupied.data();
  for (std::size_t r = 0; r < rows; ++r) {
    row_start[r] = static_cast<uint32_t>(runs.size());
    const uint8_t* row = solid + r * static_cast<std::size_t>(nx);
    for (int x = 0; x < nx;) {
      if (row[x]) {
        ++x;
        continue;
      }
      const int x0 = x;
      while (x < nx && !row[x]) ++x;
      runs.push_back({x0, x - 1});
    }
  }
  row_start[rows] = static_cast<uint32_t>(runs.size());
  // Node 0 is the outside (it stays a root), run i is node i + 1.
  util::UnionFind sets(runs.size() + 1);
  auto node = [](uint32_t run) { return static_cast<int>(run) + 1; };
  static const int kRowSteps[4][2] = {{1, 0}, {0, 1}, {1, 1}, {-1, 1}};  // (dy, dz): each pair of rows once
  for (int z = 0; z < nz; ++z)
    for (int y = 0; y < ny; ++y) {
      const std::size_t r = static_cast<std::size_t>(z) * static_cast<std::size_t>(ny) + static_cast<std::size_t>(y);
      const bool border_row = y == 0 || z == 0 || y == ny - 1 || z == nz - 1;
      for (uint32_t i = row_start[r]; i < row_start[r + 1]; ++i)
        if (border_row || runs[i].x0 == 0 || runs[i].x1 == nx - 1) sets.Unite(node(i), 0);
      for (const auto& step : kRowSteps) {
        const int y2 = y + step[0], z2 = z + step[1];
        if (y2 < 0 || y2 >= ny || z2 >= nz) continue;
        const std::size_t r2 = static_cast<std::size_t>(z2) * static_cast<std::size_t>(ny) + static_cast<std::size_t>(y2);
        uint32_t i = row_start[r], j = row_start[r2];
        while (i < row_start[r + 1] && j < row_start[r2 + 1]) {
          const Run& a = runs[i];
          const Run& b = runs[j];
          if (a.x0 <= b.x1 + 1 && b.x0 <= a.x1 + 1) sets.Unite(node(i), node(j));
          // The run that ends first meets no later run of the other row (runs are at least one
          // solid voxel apart).
          if (a.x1 + 1 <= b.x1) ++i;
          else ++j;
        }
      }
    }
  std::size_t filled = 0;
  for (std::size_t r = 0; r < rows; ++r)
    for (uint32_t i = row_start[r]; i < row_start[r + 1]; ++i) {
      if (sets.Find(node(i)) == 0) continue;
      uint8_t* row = g.occupied.data() + r * static_cast<std::size_t>(nx);
      std::fill(row + runs[i].x0, row + runs[i].x1 + 1, uint8_t{1});
      filled += static_cast<std::size_t>(runs[i].x1 - runs[i].x0 + 1);
    }
  return filled;
}

namespace {

// One dimension of Felzenszwalb & Huttenlocher's squared distance transform (the lower envelope of
// parabolas rooted at every sample): f in, d out, n samples. "Infinity" is a large finite value.
void Edt1d(const double* f, double* d, int n, std::vector<int>& v, std::vector<double>& z) {
  constexpr double kInf = 1e30;
  v.assign(static_cast<std::size_t>(n), 0);
  z.assign(static_cast<std::size_t>(n) + 1, 0.0);
  int k = 0;
  z[0] = -kInf;
  z[1] = kInf;
  auto meet = [&](int q, int p) { return ((f[q] + double(q) * q) - (f[p] + double(p) * p)) / (2.0 * (q - p)); };
  for (int q = 1; q < n; ++q) {
    double sq = meet(q, v[static_cast<std::size_t>(k)]);
    while (k > 0 && sq <= z[static_cast<std::size_t>(k)]) {
      --k;
      sq = meet(q, v[static_cast<std::size_t>(k)]);
    }
    if (k == 0 && sq <= z[0]) {
      v[0] = q;
      continue;
    }
    ++k;
    v[static_cast<std::size_t>(k)] = q;
    z[static_cast<std::size_t>(k)] = sq;
    z[static_cast<std::size_t>(k) + 1] = kInf;
  }
  k = 0;
  for (int q = 0; q < n; ++q) {
    while (z[static_cast<std::size_t>(k) + 1] < q) ++k;
    const int p = v[static_cast<std::size_t>(k)];
    d[q] = double(q - p) * (q - p) + f[p];
  }
}

}  // namespace

std::vector<float> SquaredDistanceTransform(const std::vector<uint8_t>& target, const Eigen::Vector3i& n, int threads) {
  constexpr double kInf = 1e30;
  std::vector<double> d(target.size());
  for (std::size_t i = 0; i < target.size(); ++i) d[i] = target[i] ? 0.0 : kInf;
  const std::size_t nx = static_cast<std::size_t>(n.x()), ny = static_cast<std::size_t>(n.y());
  const std::size_t stride[3] = {1, nx, nx * ny};
  for (int axis = 0; axis < 3; ++axis) {
    const int len = n[axis];
    const int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
    util::ParallelFor(threads, n[a2], [&](int j) {
      std::vector<double> f(static_cast<std::size_t>(len)), out(static_cast<std::size_t>(len)), z;
      std::vector<int> v;
      for (int i = 0; i < n[a1]; ++i) {
        const std::size_t base = static_cast<std::size_t>(i) * stride[a1] + static_cast<std::size_t>(j) * stride[a2];
        for (int k = 0; k < len; ++k) f[static_cast<std::size_t>(k)] = d[base + static_cast<std::size_t>(k) * stride[axis]];
        Edt1d(f.data(), out.data(), len, v, z);
        for (int k = 0; k < len; ++k) d[base + static_cast<std::size_t>(k) * stride[axis]] = out[static_cast<std::size_t>(k)];
      }
    });
  }
  std::vector<float> r(d.size());
  for (std::size_t i = 0; i < d.size(); ++i) r[i] = static_cast<float>(std::min(d[i], 1e30));
  return r;
}

std::size_t CloseWithin(VoxelGrid& g, const std::vector<uint8_t>& limit, double radius, bool keep_topology,
                        int threads) {
  if (radius <= 0) return 0;
  const float r2 = static_cast<float>(radius * radius);
  const auto to_solid = SquaredDistanceTransform(g.occupied, g.dims, threads);
  std::vector<uint8_t> outside_dilated(g.size());
  for (std::size_t i = 0; i < g.size(); ++i) outside_dilated[i] = to_solid[i] > r2 ? 1 : 0;
  // Voxels beyond the grid are outside the dilation too: the grid's padding must exceed the radius.
  const auto to_outside = SquaredDistanceTransform(outside_dilated, g.dims, threads);
  std::size_t added = 0;
  std::vector<uint32_t> fill;
  for (std::size_t i = 0; i < g.size(); ++i)
    if (!g.occupied[i] && limit[i] && to_outside[i] > r2) fill.push_back(static_cast<uint32_t>(i));
  if (!keep_topology) {
    for (const uint32_t i : fill) g.occupied[i] = 1;
    return fill.size();
  }
  // Nearest the solid first; a voxel goes in only if it is simple once in, and the ones refused are
  // tried again after each sweep (their neighbours may have come in meanwhile).
  std::stable_sort(fill.begin(), fill.end(), [&](uint32_t a, uint32_t b) { return to_solid[a] < to_solid[b]; });
  for (bool changed = true; changed && !fill.empty();) {
    changed = false;
    std::size_t keep = 0;
    for (const uint32_t i : fill) {
      const Eigen::Vector3i c = g.Coord(i);
      g.occupied[i] = 1;
      if (IsSimpleVoxel(g, c.x(), c.y(), c.z())) {
        ++added;
        changed = true;
      } else {
        g.occupied[i] = 0;
        fill[keep++] = i;
      }
    }
    fill.resize(keep);
  }
  return added;
}

void CropToSolid(VoxelGrid& g, int pad) {
  const Eigen::AlignedBox3i b = SolidIndexBox(g);
  if (b.isEmpty()) return;
  const Eigen::Vector3i lo = b.min() - Eigen::Vector3i::Constant(pad);
  const Eigen::Vector3i n = b.sizes() + Eigen::Vector3i::Constant(1 + 2 * pad);
  if (lo == Eigen::Vector3i::Zero() && n == g.dims) return;
  VoxelGrid out(g.origin + g.voxel_m * lo.cast<double>(), g.voxel_m, n);
  for (int z = 0; z < n.z(); ++z)
    for (int y = 0; y < n.y(); ++y)
      for (int x = 0; x < n.x(); ++x) {
        const int sx = x + lo.x(), sy = y + lo.y(), sz = z + lo.z();
        if (!g.Inside(sx, sy, sz)) continue;
        const std::size_t i = g.Index(sx, sy, sz), j = out.Index(x, y, z);
        out.occupied[j] = g.occupied[i];
        out.colour[j] = g.colour[i];
      }
  g = std::move(out);
}

void SaveVoxelsPly(const VoxelGrid& g, const std::filesystem::path& path) {
  const auto surface = g.SurfaceVoxels();
  std::ostringstream o(std::ios::binary);
  o << "ply\nformat binary_little_endian 1.0\ncomment ngarig surface voxels, table frame, metres; voxel edge "
    << g.voxel_m << " m\nelement vertex " << surface.size()
    << "\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\n"
       "property uchar blue\nend_header\n";
  for (const uint32_t i : surface) {
    const Eigen::Vector3i c = g.Coord(i);
    const Eigen::Vector3f p = g.Centre(c.x(), c.y(), c.z()).cast<float>();
    for (int k = 0; k < 3; ++k) {
      const uint32_t u = std::bit_cast<uint32_t>(p[k]);
      const char le[4] = {static_cast<char>(u & 255), static_cast<char>((u >> 8) & 255),
                          static_cast<char>((u >> 16) & 255), static_cast<char>(u >> 24)};
      o.write(le, 4);
    }
    const uint32_t col = g.colour[i] ? g.colour[i] : 0x1B4B4B4u;
    const char rgb[3] = {static_cast<char>((col >> 16) & 255), static_cast<char>((col >> 8) & 255),
                         static_cast<char>(col & 255)};
    o.write(rgb, 3);
  }
  util::WriteFileAtomic(path, o.view());
}

}  // namespace ngarig::planner
