#include "ngarig/planner/mesh.h"
#include "ngarig/util/union_find.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <string>
#include <unordered_map>
#include <vector>

namespace ngarig::planner {
namespace {

uint64_t EdgeKey(int a, int b) {
  const auto lo = static_cast<uint32_t>(std::min(a, b)), hi = static_cast<uint32_t>(std::max(a, b));
  return (uint64_t{lo} << 32) | hi;
}

using util::UnionFind;

// One entry per face corner edge, sorted by undirected edge.
struct HalfEdge {
  uint64_t key;
  int face;
  int from, to;
};
std::vector<HalfEdge> SortedHalfEdges(const TriangleMesh& m) {
  std::vector<HalfEdge> h;
  h.reserve(m.faces.size() * 3);
  for (int f = 0; f < static_cast<int>(m.faces.size()); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = m.faces[f][k], b = m.faces[f][(k + 1) % 3];
      h.push_back({EdgeKey(a, b), f, a, b});
    }
  std::sort(h.begin(), h.end(), [](const HalfEdge& x, const HalfEdge& y) {
    return x.key != y.key ? x.key < y.key : x.face < y.face;
  });
  return h;
}

}  // namespace

void TriangleMesh::Validate() const {
  const int n = static_cast<int>(vertices.size());
  for (std::size_t f = 0; f < faces.size(); ++f)
    for (int k = 0; k < 3; ++k)
      if (faces[f][k] < 0 || faces[f][k] >= n)
        throw MeshFormatError("mesh: face " + std::to_string(f) + " uses vertex " + std::to_string(faces[f][k]) +
                              " but the mesh has " + std::to_string(n) + " vertices");
  if (!colors.empty() && colors.size() != vertices.size())
    throw MeshFormatError("mesh: " + std::to_string(colors.size()) + " colours for " + std::to_string(n) +
                          " vertices (give one per vertex or none)");
  if (!face_uvs.empty()) {
    if (face_uvs.size() != faces.size())
      throw MeshFormatError("mesh: " + std::to_string(face_uvs.size()) + " texture-coordinate faces for " +
                            std::to_string(faces.size()) + " faces");
    const int nuv = static_cast<int>(uvs.size());
    for (std::size_t f = 0; f < face_uvs.size(); ++f)
      for (int k = 0; k < 3; ++k)
        if (face_uvs[f][k] < 0 || face_uvs[f][k] >= nuv)
          throw MeshFormatError("mesh: face " + std::to_string(f) + " uses texture coordinate " +
                                std::to_string(face_uvs[f][k]) + " of " + std::to_string(nuv));
  }
}

Eigen::AlignedBox3d BoundingBox(const TriangleMesh& m) {
  Eigen::AlignedBox3d box;
  for (const auto& v : m.vertices) box.extend(v);
  return box;
}

double SurfaceArea(const TriangleMesh& m) {
  double a = 0;
  for (const auto& f : m.faces)
    a += 0.5 * (m.vertices[f[1]] - m.vertices[f[0]]).cross(m.vertices[f[2]] - m.vertices[f[0]]).norm();
  return a;
}

double SignedVolume(const TriangleMesh& m) {
  double v = 0;
  for (const auto& f : m.faces) v += m.vertices[f[0]].dot(m.vertices[f[1]].cross(m.vertices[f[2]]));
  return v / 6.0;
}

std::vector<Eigen::Vector3d> FaceNormals(const TriangleMesh& m) {
  std::vector<Eigen::Vector3d> n(m.faces.size(), Eigen::Vector3d::Zero());
  for (std::size_t i = 0; i < m.faces.size(); ++i) {
    const auto& f = m.faces[i];
    const Eigen::Vector3d c = (m.vertices[f[1]] - m.vertices[f[0]]).cross(m.vertices[f[2]] - m.vertices[f[0]]);
    const double len = c.norm();
    if (len > 0) n[i] = c / len;
  }
  return n;
}

std::vector<Eigen::Vector3d> VertexNormals(const TriangleMesh& m) {
  std::vector<Eigen::Vector3d> n(m.vertices.size(), Eigen::Vector3d::Zero());
  const auto fn = FaceNormals(m);
  for (std::size_t i = 0; i < m.faces.size(); ++i) {
    const auto& f = m.faces[i];
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d a = m.vertices[f[(k + 1) % 3]] - m.vertices[f[k]];
      const Eigen::Vector3d b = m.vertices[f[(k + 2) % 3]] - m.vertices[f[k]];
      const double la = a.norm(), lb = b.norm();
      if (la <= 0 || lb <= 0) continue;
      const double angle = std::acos(std::clamp(a.dot(b) / (la * lb), -1.0, 1.0));
      n[f[k]] += angle * fn[i];
    }
  }
  for (auto& v : n) {
    const double len = v.norm();
    if (len > 0) v /= len;
  }
  return n;
}

void Transform(TriangleMesh& m, const Eigen::Affine3d& T) {
  for (auto& v : m.vertices) v = T * v;
  if (T.linear().determinant() < 0) {
    for (auto& f : m.faces) std::swap(f[1], f[2]);
    for (auto& f : m.face_uvs) std::swap(f[1], f[2]);
  }
}

std::size_t WeldVertices(TriangleMesh& m, double eps) {
  const std::size_t n = m.vertices.size();
  std::vector<int> remap(n);
  std::vector<int> kept;  // old index of each new vertex
  kept.reserve(n);
  if (eps <= 0) {
    struct Hash {
      std::size_t operator()(const Eigen::Vector3d& v) const {
        std::size_t h = 0;
        for (int k = 0; k < 3; ++k) h = h * 1000003u ^ std::hash<double>()(v[k] + 0.0);  // +0.0: -0 == 0
        return h;
      }
    };
    std::unordered_map<Eigen::Vector3d, int, Hash> seen;
    for (std::size_t i = 0; i < n; ++i) {
      Eigen::Vector3d key = m.vertices[i] + Eigen::Vector3d::Zero();
      auto [it, inserted] = seen.emplace(key, static_cast<int>(kept.size()));
      if (inserted) kept.push_back(static_cast<int>(i));
      remap[i] = it->second;
    }
  } else {
    struct CellHash {
      std::size_t operator()(const Eigen::Vector3i& c) const {
        return (static_cast<std::size_t>(c[0]) * 73856093u) ^ (static_cast<std::size_t>(c[1]) * 19349663u) ^
               (static_cast<std::size_t>(c[2]) * 83492791u);
      }
      bool operator()(const Eigen::Vector3i& a, const Eigen::Vector3i& b) const { return a == b; }
    };
    std::unordered_map<Eigen::Vector3i, std::vector<int>, CellHash, CellHash> grid;  // cell -> new indices
    const double eps2 = eps * eps;
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3d& p = m.vertices[i];
      const Eigen::Vector3i c((p / eps).array().floor().cast<int>());
      int found = -1;
      for (int dz = -1; dz <= 1 && found < 0; ++dz)
        for (int dy = -1; dy <= 1 && found < 0; ++dy)
          for (int dx = -1; dx <= 1 && found < 0; ++dx) {
            auto it = grid.find(c + Eigen::Vector3i(dx, dy, dz));
            if (it == grid.end()) continue;
            for (int j : it->second)
              if ((m.vertices[kept[j]] - p).squaredNorm() <= eps2) {
                found = j;
                break;
              }
          }
      if (found < 0) {
        found = static_cast<int>(kept.size());
        kept.push_back(static_cast<int>(i));
        grid[c].push_back(found);
      }
      remap[i] = found;
    }
  }
  std::vector<Eigen::Vector3d> v(kept.size());
  for (std::size_t j = 0; j < kept.size(); ++j) v[j] = m.vertices[kept[j]];
  if (m.HasColors()) {
    std::vector<Eigen::Vector3f> c(kept.size());
    for (std::size_t j = 0; j < kept.size(); ++j) c[j] = m.colors[kept[j]];
    m.colors = std::move(c);
  }
  m.vertices = std::move(v);
  for (auto& f : m.faces)
    for (int k = 0; k < 3; ++k) f[k] = remap[f[k]];
  RemoveDegenerateFaces(m, -1.0);  // index-degenerate only
  return n - kept.size();
}

std::size_t RemoveDegenerateFaces(TriangleMesh& m, double area_eps) {
  std::size_t out = 0;
  const bool uv = m.HasUvs();
  for (std::size_t i = 0; i < m.faces.size(); ++i) {
    const auto& f = m.faces[i];
    bool bad = f[0] == f[1] || f[1] == f[2] || f[0] == f[2];
    if (!bad && area_eps >= 0) {
      const double a =
          0.5 * (m.vertices[f[1]] - m.vertices[f[0]]).cross(m.vertices[f[2]] - m.vertices[f[0]]).norm();
      bad = a <= area_eps;
    }
    if (bad) continue;
    m.faces[out] = f;
    if (uv) m.face_uvs[out] = m.face_uvs[i];
    ++out;
  }
  const std::size_t removed = m.faces.size() - out;
  m.faces.resize(out);
  if (uv) m.face_uvs.resize(out);
  return removed;
}

std::size_t RemoveUnreferencedVertices(TriangleMesh& m) {
  std::vector<int> remap(m.vertices.size(), -1);
  for (const auto& f : m.faces)
    for (int k = 0; k < 3; ++k) remap[f[k]] = 0;
  int next = 0;
  for (auto& r : remap)
    if (r == 0) r = next++;
  const std::size_t removed = m.vertices.size() - static_cast<std::size_t>(next);
  if (removed == 0) return 0;
  std::vector<Eigen::Vector3d> v(next);
  std::vector<Eigen::Vector3f> c(m.HasColors() ? next : 0);
  for (std::size_t i = 0; i < remap.size(); ++i)
    if (remap[i] >= 0) {
      v[remap[i]] = m.vertices[i];
      if (!c.empty()) c[remap[i]] = m.colors[i];
    }
  m.vertices = std::move(v);
  m.colors = std::move(c);
  for (auto& f : m.faces)
    for (int k = 0; k < 3; ++k) f[k] = remap[f[k]];
  return removed;
}

std::vector<std::pair<int, int>> BoundaryEdges(const TriangleMesh& m) {
  const auto h = SortedHalfEdges(m);
  std::vector<std::pair<int, int>> out;
  for (std::size_t i = 0; i < h.size();) {
    std::size_t j = i;
    while (j < h.size() && h[j].key == h[i].key) ++j;
    if (j - i == 1) out.emplace_back(h[i].from, h[i].to);
    i = j;
  }
  return out;
}

namespace {

// Face components through shared edges, from the sorted half-edges.
int ComponentsOf(const TriangleMesh& m, const std::vector<HalfEdge>& h, std::vector<int>* labels) {
  UnionFind uf(m.faces.size());
  for (std::size_t i = 0; i + 1 < h.size(); ++i)
    if (h[i].key == h[i + 1].key) uf.Unite(h[i].face, h[i + 1].face);
  std::vector<int> label(m.faces.size(), -1);
  std::vector<int> root_label(m.faces.size(), -1);
  int count = 0;
  for (std::size_t f = 0; f < m.faces.size(); ++f) {
    const int r = uf.Find(static_cast<int>(f));
    if (root_label[r] < 0) root_label[r] = count++;
    label[f] = root_label[r];
  }
  if (labels) *labels = std::move(label);
  return count;
}

// Vertices whose faces do not form one fan (connected through the edges incident to the vertex).
// The faces around each vertex are gathered in one array (offsets per vertex); a ring's faces are
// joined through the neighbour vertices they share (a ring has a handful of faces: a linear search).
std::size_t NonManifoldVertices(const TriangleMesh& m) {
  const std::size_t nv = m.vertices.size();
  std::vector<uint32_t> start(nv + 1, 0);
  for (const auto& f : m.faces)
    for (int k = 0; k < 3; ++k) ++start[static_cast<std::size_t>(f[k]) + 1];
  for (std::size_t v = 0; v < nv; ++v) start[v + 1] += start[v];
  std::vector<std::pair<int, int>> ring(start[nv]);  // (other a, other b) per face around the vertex
  std::vector<uint32_t> fill(start.begin(), start.end() - 1);
  for (const auto& f : m.faces)
    for (int k = 0; k < 3; ++k) ring[fill[static_cast<std::size_t>(f[k])]++] = {f[(k + 1) % 3], f[(k + 2) % 3]};
  std::size_t bad = 0;
  std::vector<std::pair<int, int>> first;  // neighbour vertex -> first face index in the ring using it
  UnionFind uf;
  for (std::size_t v = 0; v < nv; ++v) {
    const int n = static_cast<int>(start[v + 1] - start[v]);
    if (n <= 1) continue;
    const std::pair<int, int>* r = ring.data() + start[v];
    uf.Reset(static_cast<std::size_t>(n));
    first.clear();
    for (int i = 0; i < n; ++i)
      for (const int nb : {r[i].first, r[i].second}) {
        auto it = std::find_if(first.begin(), first.end(), [nb](const std::pair<int, int>& e) { return e.first == nb; });
        if (it == first.end()) first.emplace_back(nb, i);
        else uf.Unite(it->second, i);
      }
    int roots = 0;
    for (int i = 0; i < n; ++i) roots += uf.Find(i) == i;
    if (roots > 1) ++bad;
  }
  return bad;
}

}  // namespace

int ConnectedComponents(const TriangleMesh& m, std::vector<int>* labels) {
  return ComponentsOf(m, SortedHalfEdges(m), labels);
}

MeshTopology AnalyzeTopology(const TriangleMesh& m) {
  MeshTopology t;
  t.faces = m.faces.size();
  std::vector<char> used(m.vertices.size(), 0);
  for (const auto& f : m.faces)
    for (int k = 0; k < 3; ++k) used[f[k]] = 1;
  t.vertices = static_cast<std::size_t>(std::count(used.begin(), used.end(), 1));

  const auto h = SortedHalfEdges(m);
  for (std::size_t i = 0; i < h.size();) {
    std::size_t j = i;
    while (j < h.size() && h[j].key == h[i].key) ++j;
    ++t.edges;
    const std::size_t k = j - i;
    if (k == 1) ++t.boundary_edges;
    if (k >= 3) ++t.nonmanifold_edges;
    if (k == 2 && h[i].from == h[i + 1].from) ++t.misoriented_edges;
    i = j;
  }
  t.nonmanifold_vertices = NonManifoldVertices(m);
  t.components = ComponentsOf(m, h, nullptr);
  t.euler = static_cast<long>(t.vertices) - static_cast<long>(t.edges) + static_cast<long>(t.faces);
  t.manifold = t.nonmanifold_edges == 0 && t.nonmanifold_vertices == 0;
  t.closed = t.boundary_edges == 0 && t.nonmanifold_edges == 0 && t.faces > 0;
  t.oriented = t.misoriented_edges == 0;
  if (t.closed && t.manifold && t.oriented) t.genus = static_cast<int>((2L * t.components - t.euler) / 2);
  return t;
}

long EulerCharacteristic(const TriangleMesh& m) { return AnalyzeTopology(m).euler; }
bool IsClosed(const TriangleMesh& m) { return AnalyzeTopology(m).closed; }
bool IsManifold(const TriangleMesh& m) { return AnalyzeTopology(m).manifold; }

void TaubinSmooth(TriangleMesh& m, int iterations, double lambda, double mu) {
  if (iterations < 0) throw std::invalid_argument("TaubinSmooth: iterations must be >= 0");
  if (!(lambda > 0 && -mu > lambda))
    throw std::invalid_argument("TaubinSmooth: need 0 < lambda < -mu (got lambda " + std::to_string(lambda) +
                                ", mu " + std::to_string(mu) + ")");
  if (iterations == 0 || m.faces.empty()) return;
  const int nv = static_cast<int>(m.vertices.size());
  // Undirected edges, each once; an edge used by one face only marks its ends as boundary.
  std::unordered_map<uint64_t, int> uses;
  uses.reserve(3 * m.faces.size());
  for (const auto& f : m.faces)
    for (int k = 0; k < 3; ++k) {
      const auto a = static_cast<uint32_t>(std::min(f[k], f[(k + 1) % 3]));
      const auto b = static_cast<uint32_t>(std::max(f[k], f[(k + 1) % 3]));
      ++uses[(uint64_t{a} << 32) | b];
    }
  std::vector<int> start(nv + 1, 0);
  std::vector<char> fixed(nv, 0);
  for (const auto& [key, n] : uses) {
    const int a = static_cast<int>(key >> 32), b = static_cast<int>(key & 0xffffffffu);
    ++start[a + 1];
    ++start[b + 1];
    if (n == 1) fixed[a] = fixed[b] = 1;
  }
  for (int v = 0; v < nv; ++v) start[v + 1] += start[v];
  std::vector<int> nbr(start[nv]);
  {
    std::vector<int> fill(start.begin(), start.end() - 1);
    for (const auto& [key, n] : uses) {
      const int a = static_cast<int>(key >> 32), b = static_cast<int>(key & 0xffffffffu);
      nbr[fill[a]++] = b;
      nbr[fill[b]++] = a;
    }
  }
  std::vector<Eigen::Vector3d> next(m.vertices.size());
  auto step = [&](double factor) {
    for (int v = 0; v < nv; ++v) {
      const int n = start[v + 1] - start[v];
      if (n == 0 || fixed[v]) {
        next[v] = m.vertices[v];
        continue;
      }
      Eigen::Vector3d mean = Eigen::Vector3d::Zero();
      for (int i = start[v]; i < start[v + 1]; ++i) mean += m.vertices[nbr[i]];
      mean /= n;
      next[v] = m.vertices[v] + factor * (mean - m.vertices[v]);
    }
    m.vertices.swap(next);
  };
  for (int it = 0; it < iterations; ++it) {
    step(lambda);
    step(mu);
  }
}

}  // namespace ngarig::planner
