// Marching cubes with a case table generated from one rule (see voxel_surface.h): for each face of
// the cube, seen from outside, every run of inside corners is cut off by one segment running from
// the edge where the run starts to the edge where it ends (counter-clockwise order), so the inside
// corners lie on the segment's right. The segments of the six faces chain into closed loops, each
// loop a polygon whose normal points from inside to outside. Two cubes that share a face cut it
// identically, hence a closed, manifold, consistently oriented surface.
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <unordered_map>

#include "ngarig/planner/marching_cubes.h"

#include <stdexcept>
#include <string>

namespace ngarig::planner {
namespace {

// Corner k of a cube sits at offset (k & 1, (k >> 1) & 1, (k >> 2) & 1).
// Edges: along x (0,1) (2,3) (4,5) (6,7); along y (0,2) (1,3) (4,6) (5,7); along z (0,4) (1,5) (2,6) (3,7).
constexpr std::array<std::array<int, 2>, 12> kEdges = {{{0, 1}, {2, 3}, {4, 5}, {6, 7}, {0, 2}, {1, 3},
                                                        {4, 6}, {5, 7}, {0, 4}, {1, 5}, {2, 6}, {3, 7}}};

int EdgeOf(int a, int b) {
  if (a > b) std::swap(a, b);
  for (int e = 0; e < 12; ++e)
    if (kEdges[static_cast<std::size_t>(e)][0] == a && kEdges[static_cast<std::size_t>(e)][1] == b) return e;
  return -1;
}

// Edge e's faces: the two faces containing both its corners.
bool SameFace(int e1, int e2) {
  const auto& a = kEdges[static_cast<std::size_t>(e1)];
  const auto& b = kEdges[static_cast<std::size_t>(e2)];
  for (int axis = 0; axis < 3; ++axis)
    for (int side = 0; side < 2; ++side) {
      auto on = [&](int c) { return ((c >> axis) & 1) == side; };
      if (on(a[0]) && on(a[1]) && on(b[0]) && on(b[1])) return true;
    }
  return false;
}

struct Case {
  // Triangles as triples of cube edges; -1 stands for the polygon's centroid vertex, then the
  // polygon's edges follow in `centroid_polys`.
  std::vector<std::array<int, 3>> tris;
  std::vector<std::vector<int>> centroid_polys;  // polygons fanned around their centroid
};

std::array<Case, 256> BuildTable() {
  std::array<Case, 256> table;
  for (int cfg = 0; cfg < 256; ++cfg) {
    auto inside = [&](int c) { return ((cfg >> c) & 1) != 0; };
    std::array<int, 12> next;
    next.fill(-1);
    for (int axis = 0; axis < 3; ++axis) {
      const int b1 = (axis + 1) % 3, b2 = (axis + 2) % 3;
      for (int side = 0; side < 2; ++side) {
        // Corners counter-clockwise seen from outside (outward normal = (2 side - 1) e_axis).
        std::array<std::array<int, 2>, 4> ij = {{{0, 0}, {1, 0}, {1, 1}, {0, 1}}};
        if (side == 0) ij = {{{0, 0}, {0, 1}, {1, 1}, {1, 0}}};
        std::array<int, 4> c;
        for (int k = 0; k < 4; ++k)
          c[static_cast<std::size_t>(k)] = (side << axis) | (ij[static_cast<std::size_t>(k)][0] << b1) |
                                           (ij[static_cast<std::size_t>(k)][1] << b2);
        // Runs of inside corners: enters at edge (c[k-1], c[k]), leaves at edge (c[m], c[m+1]).
        for (int k = 0; k < 4; ++k) {
          const int prev = c[static_cast<std::size_t>((k + 3) % 4)], cur = c[static_cast<std::size_t>(k)];
          if (!inside(cur) || inside(prev)) continue;  // k starts a run
          int m = k;
          while (inside(c[static_cast<std::size_t>((m + 1) % 4)])) m = (m + 1) % 4;
          const int enter = EdgeOf(prev, cur);
          const int leave = EdgeOf(c[static_cast<std::size_t>(m)], c[static_cast<std::size_t>((m + 1) % 4)]);
          next[static_cast<std::size_t>(enter)] = leave;
        }
      }
    }
    std::array<bool, 12> done{};
    for (int e = 0; e < 12; ++e) {
      if (next[static_cast<std::size_t>(e)] < 0 || done[static_cast<std::size_t>(e)]) continue;
      std::vector<int> loop;
      for (int x = e; !done[static_cast<std::size_t>(x)]; x = next[static_cast<std::size_t>(x)]) {
        done[static_cast<std::size_t>(x)] = true;
        loop.push_back(x);
      }
      const int m = static_cast<int>(loop.size());
      // A fan from a vertex whose diagonals never join two edges of one face (a neighbour could
      // join them too); else a fan around the centroid.
      int start = -1;
      for (int s = 0; s < m && start < 0; ++s) {
        bool ok = true;
        for (int j = 2; j <= m - 2 && ok; ++j)
          ok = !SameFace(loop[static_cast<std::size_t>(s)], loop[static_cast<std::size_t>((s + j) % m)]);
        if (ok) start = s;
      }
      if (start < 0) {
        table[static_cast<std::size_t>(cfg)].centroid_polys.push_back(loop);
        continue;
      }
      for (int j = 1; j + 1 < m; ++j)
        table[static_cast<std::size_t>(cfg)].tris.push_back({loop[static_cast<std::size_t>(start)],
                                                             loop[static_cast<std::size_t>((start + j) % m)],
                                                             loop[static_cast<std::size_t>((start + j + 1) % m)]});
    }
  }
  return table;
}

const std::array<Case, 256>& Table() {
  static const std::array<Case, 256> table = BuildTable();
  return table;
}

}  // namespace

TriangleMesh MarchingCubes(const std::vector<float>& field, const Eigen::Vector3i& dims, const Eigen::Vector3d& origin,
                           double spacing, float iso) {
  const auto& table = Table();
  const long nx = dims.x(), ny = dims.y(), nz = dims.z();
  if (static_cast<long>(field.size()) != nx * ny * nz)
    throw std::invalid_argument("marching cubes: the field has " + std::to_string(field.size()) + " samples for a " +
                     std::to_string(nx) + "x" + std::to_string(ny) + "x" + std::to_string(nz) + " grid");
  auto value = [&](long x, long y, long z) -> float {
    if (x < 0 || y < 0 || z < 0 || x >= nx || y >= ny || z >= nz) return -std::numeric_limits<float>::infinity();
    return field[static_cast<std::size_t>(x + nx * (y + ny * z))];
  };
  TriangleMesh mesh;
  std::unordered_map<uint64_t, int> edge_vertex;
  // Grid edge key: its lower grid point (shifted by one for the outside layer) and axis.
  auto key = [&](long x, long y, long z, int axis) -> uint64_t {
    return ((static_cast<uint64_t>(z + 1) * static_cast<uint64_t>(ny + 2) + static_cast<uint64_t>(y + 1)) *
                static_cast<uint64_t>(nx + 2) +
            static_cast<uint64_t>(x + 1)) *
               3u +
           static_cast<uint64_t>(axis);
  };
  for (long z = -1; z < nz; ++z)
    for (long y = -1; y < ny; ++y)
      for (long x = -1; x < nx; ++x) {
        float v[8];
        int cfg = 0;
        for (int k = 0; k < 8; ++k) {
          v[k] = value(x + (k & 1), y + ((k >> 1) & 1), z + ((k >> 2) & 1));
          if (v[k] >= iso) cfg |= 1 << k;
        }
        if (cfg == 0 || cfg == 255) continue;
        const Case& c = table[static_cast<std::size_t>(cfg)];
        int vid[12];
        for (int e = 0; e < 12; ++e) vid[e] = -1;
        auto vertex = [&](int e) -> int {
          if (vid[e] >= 0) return vid[e];
          const int a = kEdges[static_cast<std::size_t>(e)][0], b = kEdges[static_cast<std::size_t>(e)][1];
          const int axis = e / 4;
          const long ax = x + (a & 1), ay = y + ((a >> 1) & 1), az = z + ((a >> 2) & 1);
          const uint64_t k = key(ax, ay, az, axis);
          auto it = edge_vertex.find(k);
          if (it == edge_vertex.end()) {
            const float va = v[a], vb = v[b];
            double t = 0.5;
            if (std::isfinite(va) && std::isfinite(vb) && va != vb) t = (iso - va) / (vb - va);
            else if (!std::isfinite(va)) t = 0.98;  // a lies beyond the grid: the crossing hugs b
            else if (!std::isfinite(vb)) t = 0.02;
            t = std::clamp(t, 0.02, 0.98);
            Eigen::Vector3d p(static_cast<double>(ax), static_cast<double>(ay), static_cast<double>(az));
            p[axis] += t;
            mesh.vertices.push_back(origin + spacing * p);
            it = edge_vertex.emplace(k, static_cast<int>(mesh.vertices.size()) - 1).first;
          }
          vid[e] = it->second;
          return vid[e];
        };
        for (const auto& t : c.tris) mesh.faces.emplace_back(vertex(t[0]), vertex(t[1]), vertex(t[2]));
        for (const auto& poly : c.centroid_polys) {
          Eigen::Vector3d centre = Eigen::Vector3d::Zero();
          for (const int e : poly) centre += mesh.vertices[static_cast<std::size_t>(vertex(e))];
          mesh.vertices.push_back(centre / static_cast<double>(poly.size()));
          const int ci = static_cast<int>(mesh.vertices.size()) - 1;
          for (std::size_t j = 0; j < poly.size(); ++j)
            mesh.faces.emplace_back(ci, vertex(poly[j]), vertex(poly[(j + 1) % poly.size()]));
        }
      }
  return mesh;
}

}  // namespace ngarig::planner
