// PrepareMesh: input checks, cleaning, orientation, long-edge splitting, normals and adjacency.
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <sstream>
#include <unordered_map>

#include "nga_internal.h"
#include "ngarig/planner/nga.h"

namespace ngarig::planner {
namespace {

uint64_t EdgeKey(int a, int b) {
  const auto lo = static_cast<uint32_t>(std::min(a, b)), hi = static_cast<uint32_t>(std::max(a, b));
  return (uint64_t{lo} << 32) | hi;
}

struct EdgeAnalysis {
  std::size_t boundary = 0, nonmanifold = 0, misoriented = 0;
  std::vector<int> adj_start, adj;
  int components = 0;
};

bool HasDirectedEdge(const Eigen::Vector3i& f, int a, int b) {
  return (f[0] == a && f[1] == b) || (f[1] == a && f[2] == b) || (f[2] == a && f[0] == b);
}

// Edge statistics and edge adjacency through the faces around each vertex (no sorting of edges).
EdgeAnalysis AnalyzeEdges(const TriangleMesh& m) {
  EdgeAnalysis e;
  const int nf = static_cast<int>(m.faces.size());
  const int nv = static_cast<int>(m.vertices.size());
  std::vector<int> vstart(nv + 1, 0), vfaces(3 * static_cast<std::size_t>(nf));
  for (const auto& f : m.faces)
    for (int k = 0; k < 3; ++k) ++vstart[f[k] + 1];
  for (int v = 0; v < nv; ++v) vstart[v + 1] += vstart[v];
  {
    std::vector<int> fill(vstart.begin(), vstart.end() - 1);
    for (int f = 0; f < nf; ++f)
      for (int k = 0; k < 3; ++k) vfaces[fill[m.faces[f][k]]++] = f;
  }
  e.adj_start.assign(nf + 1, 0);
  e.adj.reserve(3 * static_cast<std::size_t>(nf));
  std::vector<int> parent(nf);
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  int around[64];
  for (int f = 0; f < nf; ++f) {
    const std::size_t first = e.adj.size();
    for (int k = 0; k < 3; ++k) {
      const int a = m.faces[f][k], b = m.faces[f][(k + 1) % 3];
      int n = 0;  // faces other than f with the edge (a, b)
      int smallest = f;
      bool same_direction = false;
      for (int i = vstart[a]; i < vstart[a + 1]; ++i) {
        const int g = vfaces[i];
        if (g == f) continue;
        const auto& fg = m.faces[g];
        if (fg[0] != b && fg[1] != b && fg[2] != b) continue;
        if (n > 0 && around[n - 1] == g) continue;  // a face listed twice at a (degenerate)
        if (n < 64) around[n++] = g;
        smallest = std::min(smallest, g);
        same_direction = same_direction || HasDirectedEdge(fg, a, b);
      }
      if (smallest == f) {  // count each undirected edge once
        if (n == 0) ++e.boundary;
        if (n >= 2) ++e.nonmanifold;
        if (n == 1 && same_direction) ++e.misoriented;
      }
      for (int i = 0; i < n; ++i) {
        e.adj.push_back(around[i]);
        const int ra = find(f), rb = find(around[i]);
        if (ra != rb) parent[std::max(ra, rb)] = std::min(ra, rb);
      }
    }
    std::sort(e.adj.begin() + static_cast<std::ptrdiff_t>(first), e.adj.end());
    e.adj.erase(std::unique(e.adj.begin() + static_cast<std::ptrdiff_t>(first), e.adj.end()), e.adj.end());
    e.adj_start[f + 1] = static_cast<int>(e.adj.size());
  }
  for (int f = 0; f < nf; ++f) e.components += find(f) == f;
  return e;
}

// Conforming splitting: in each pass every face marks its longest edge when it is longer than
// max_edge; every face then splits along all of its marked edges (1, 2 or 3) with the red-green
// templates, so neighbours share the new midpoints.
std::size_t SplitLongEdges(TriangleMesh& m, double max_edge) {
  if (max_edge <= 0) return 0;
  const double l2 = max_edge * max_edge;
  std::size_t splits = 0;
  for (int pass = 0; pass < 40; ++pass) {
    std::unordered_map<uint64_t, int> mid;
    for (const auto& f : m.faces) {
      int best = -1;
      double best_len = l2;
      for (int k = 0; k < 3; ++k) {
        const double len = (m.vertices[f[(k + 1) % 3]] - m.vertices[f[k]]).squaredNorm();
        if (len > best_len) {
          best_len = len;
          best = k;
        }
      }
      if (best >= 0) mid.emplace(EdgeKey(f[best], f[(best + 1) % 3]), -1);
    }
    if (mid.empty()) break;
    // Midpoints in a deterministic order (sorted keys).
    std::vector<uint64_t> keys;
    keys.reserve(mid.size());
    for (const auto& kv : mid) keys.push_back(kv.first);
    std::sort(keys.begin(), keys.end());
    for (uint64_t key : keys) {
      const int a = static_cast<int>(key >> 32), b = static_cast<int>(key & 0xffffffffu);
      mid[key] = static_cast<int>(m.vertices.size());
      m.vertices.push_back(0.5 * (m.vertices[a] + m.vertices[b]));
    }
    splits += keys.size();
    std::vector<Eigen::Vector3i> out;
    out.reserve(m.faces.size() * 2);
    for (const auto& f : m.faces) {
      int mk[3];
      int marked = 0;
      for (int k = 0; k < 3; ++k) {
        auto it = mid.find(EdgeKey(f[k], f[(k + 1) % 3]));
        mk[k] = it == mid.end() ? -1 : it->second;
        marked += mk[k] >= 0;
      }
      if (marked == 0) {
        out.push_back(f);
      } else if (marked == 1) {
        const int k = mk[0] >= 0 ? 0 : (mk[1] >= 0 ? 1 : 2);
        const int v0 = f[k], v1 = f[(k + 1) % 3], v2 = f[(k + 2) % 3], mm = mk[k];
        out.emplace_back(v0, mm, v2);
        out.emplace_back(mm, v1, v2);
      } else if (marked == 2) {
        const int u = mk[0] < 0 ? 0 : (mk[1] < 0 ? 1 : 2);  // the unmarked edge (va, vb)
        const int va = f[u], vb = f[(u + 1) % 3], c = f[(u + 2) % 3];
        const int m1 = mk[(u + 1) % 3], m2 = mk[(u + 2) % 3];  // on (vb, c) and (c, va)
        out.emplace_back(va, vb, m1);
        out.emplace_back(va, m1, m2);
        out.emplace_back(m1, c, m2);
      } else {
        out.emplace_back(f[0], mk[0], mk[2]);
        out.emplace_back(mk[0], f[1], mk[1]);
        out.emplace_back(mk[2], mk[1], f[2]);
        out.emplace_back(mk[0], mk[1], mk[2]);
      }
    }
    m.faces = std::move(out);
  }
  return splits;
}

std::string Fmt(double v, int precision = 3) {
  std::ostringstream s;
  s.precision(precision);
  s << v;
  return s.str();
}

}  // namespace

PreparedMesh PrepareMesh(const TriangleMesh& input, const NgaOptions& o) {
  o.Check();
  PreparedMesh p;
  p.stats.input_vertices = input.vertices.size();
  p.stats.input_faces = input.faces.size();
  if (input.faces.empty())
    throw NgaInputError("mesh has no triangles (" + std::to_string(input.vertices.size()) +
                        " vertices): nothing to grasp; give a closed triangle mesh of the object");
  if (input.faces.size() > (std::size_t{1} << 24))
    throw NgaInputError("the mesh has " + std::to_string(input.faces.size()) +
                        " triangles, more than the planner takes (16.7 million): decimate it first");
  try {
    input.Validate();
  } catch (const std::exception& e) {
    throw NgaInputError(std::string(e.what()) + "; the mesh file is corrupt");
  }
  Eigen::AlignedBox3d box;
  for (const auto& f : input.faces)
    for (int k = 0; k < 3; ++k) {
      const auto& v = input.vertices[f[k]];
      if (!v.allFinite())
        throw NgaInputError("mesh vertex " + std::to_string(f[k]) + " has a non-finite coordinate (NaN or inf); "
                            "the mesh is corrupt: re-export or re-run the reconstruction");
      box.extend(v);
    }
  const double extent = box.sizes().maxCoeff();
  if (extent > o.max_object_extent_m)
    throw NgaInputError("the mesh is " + Fmt(extent) + " m across (max_object_extent_m = " +
                        Fmt(o.max_object_extent_m) + " m): is the file in millimetres? (ngarig plan: --mesh-unit mm)");
  if (extent < o.min_object_extent_m)
    throw NgaInputError("the mesh is only " + Fmt(extent) + " m across (min_object_extent_m = " +
                        Fmt(o.min_object_extent_m) + " m): is its unit right? (mesh files are read in metres)");

  TriangleMesh& m = p.mesh;
  m.vertices = input.vertices;
  m.faces = input.faces;
  p.stats.vertices_welded = WeldVertices(m, 0.0);
  p.stats.degenerate_removed = RemoveDegenerateFaces(m, 1e-14 * extent * extent);
  RemoveUnreferencedVertices(m);
  if (m.faces.empty())
    throw NgaInputError("every triangle of the mesh is degenerate (zero area): nothing to grasp");
  TaubinSmooth(m, o.surface_smoothing);

  EdgeAnalysis e = AnalyzeEdges(m);
  p.stats.boundary_edges = e.boundary;
  p.stats.nonmanifold_edges = e.nonmanifold;
  p.stats.misoriented_edges = e.misoriented;
  p.stats.components = e.components;
  p.stats.closed = e.boundary == 0 && e.nonmanifold == 0;
  p.stats.manifold = e.nonmanifold == 0;
  p.stats.oriented = e.misoriented == 0;
  double volume = SignedVolume(m);
  if (p.stats.closed && p.stats.oriented && volume < 0) {
    for (auto& f : m.faces) std::swap(f[1], f[2]);
    volume = -volume;
    p.stats.flipped = true;
    p.warnings.push_back("the mesh was inside out (negative volume): its faces were flipped so normals point out");
  }
  if (!p.stats.closed)
    p.warnings.push_back("the mesh is not closed (" + std::to_string(e.boundary) + " boundary edges, " +
                         std::to_string(e.nonmanifold) + " non-manifold edges): planned anyway, but confining the "
                         "axes to the inside assumes a closed envelope and may be wrong near the holes");
  if (!p.stats.oriented)
    p.warnings.push_back(std::to_string(e.misoriented) + " edges join inconsistently oriented faces: normals there "
                         "point inwards and those faces give wrong couples; fix the mesh's orientation");
  if (volume <= 0)
    p.warnings.push_back("the mesh encloses no positive volume: is it a closed, outward-oriented solid?");
  p.stats.volume_m3 = volume;

  if (o.max_edge_m > 0) {
    // Splitting to max_edge_m makes about area / (sqrt(3)/4 max_edge^2) faces: a tiny max_edge_m
    // (1e-9 passed the range check) never ended (issue #22). Bounded before anything is split.
    constexpr double kMaxFacesAfterSplit = 5e6;
    double area = 0;
    for (const auto& f : m.faces)
      area += 0.5 * (m.vertices[f[1]] - m.vertices[f[0]]).cross(m.vertices[f[2]] - m.vertices[f[0]]).norm();
    const double faces = std::max<double>(static_cast<double>(m.faces.size()), area / (0.433 * o.max_edge_m * o.max_edge_m));
    if (faces > kMaxFacesAfterSplit)
      throw NgaInputError("max_edge_m = " + std::to_string(o.max_edge_m) + " m would split this mesh (" +
                          std::to_string(area) + " m2) into about " + std::to_string(static_cast<long long>(faces)) +
                          " faces, more than " + std::to_string(static_cast<long long>(kMaxFacesAfterSplit)) +
                          ": raise max_edge_m (or 0 to keep the mesh's own edges)");
  }
  p.stats.edge_splits = SplitLongEdges(m, o.max_edge_m);
  if (p.stats.edge_splits > 0) {
    EdgeAnalysis e2 = AnalyzeEdges(m);
    p.adj_start = std::move(e2.adj_start);
    p.adj = std::move(e2.adj);
  } else {
    p.adj_start = std::move(e.adj_start);
    p.adj = std::move(e.adj);
  }

  const std::size_t nf = m.faces.size();
  p.normals.resize(nf);
  p.areas.resize(nf);
  p.centroids.resize(nf);
  double area = 0;
  for (std::size_t i = 0; i < nf; ++i) {
    const auto& f = m.faces[i];
    const Eigen::Vector3d& a = m.vertices[f[0]];
    const Eigen::Vector3d& b = m.vertices[f[1]];
    const Eigen::Vector3d& c = m.vertices[f[2]];
    const Eigen::Vector3d cr = (b - a).cross(c - a);
    const double len = cr.norm();
    p.normals[i] = len > 0 ? Eigen::Vector3d(cr / len) : Eigen::Vector3d::Zero();
    p.areas[i] = 0.5 * len;
    p.centroids[i] = (a + b + c) / 3.0;
    area += p.areas[i];
  }
  p.stats.faces = nf;
  p.stats.area_m2 = area;
  // Centre of mass: the volume centroid (signed tetrahedra from the origin) of a closed mesh; the
  // area centroid when the mesh encloses no volume or is open.
  Eigen::Vector3d moment = Eigen::Vector3d::Zero(), area_moment = Eigen::Vector3d::Zero();
  double six_volume = 0;
  for (std::size_t i = 0; i < nf; ++i) {
    const auto& f = m.faces[i];
    const double v6 = m.vertices[f[0]].dot(m.vertices[f[1]].cross(m.vertices[f[2]]));
    six_volume += v6;
    moment += v6 * (m.vertices[f[0]] + m.vertices[f[1]] + m.vertices[f[2]]) / 4.0;
    area_moment += p.areas[i] * p.centroids[i];
  }
  if (p.stats.closed && six_volume > 0)
    p.stats.centre_of_mass = moment / six_volume;
  else if (area > 0)
    p.stats.centre_of_mass = area_moment / area;
  for (const auto& f : m.faces)
    for (int k = 0; k < 3; ++k)
      p.stats.max_radius_m = std::max(p.stats.max_radius_m, (m.vertices[f[k]] - p.stats.centre_of_mass).norm());
  p.stats.box_min = box.min();
  p.stats.box_max = box.max();
  for (const auto& w : p.warnings) spdlog::warn("planner: {}", w);
  return p;
}

}  // namespace ngarig::planner
