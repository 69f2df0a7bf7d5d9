#include "ngarig/planner/nga_shapes.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <numbers>
#include <random>
#include <stdexcept>

namespace ngarig::planner::shapes {
namespace {

constexpr double kPi = std::numbers::pi;

// Outward orientation (positive volume) and shared vertices.
TriangleMesh Finish(TriangleMesh m) {
  WeldVertices(m, 0.0);
  RemoveDegenerateFaces(m, 0.0);
  RemoveUnreferencedVertices(m);
  if (SignedVolume(m) < 0)
    for (auto& f : m.faces) std::swap(f[1], f[2]);
  return m;
}

// A grid of nu x nv quads over corner(i, j), two triangles each, counter-clockwise in (u, v).
template <class F>
void Grid(TriangleMesh& m, int nu, int nv, F corner, bool flip) {
  const int base = static_cast<int>(m.vertices.size());
  for (int j = 0; j <= nv; ++j)
    for (int i = 0; i <= nu; ++i) m.vertices.push_back(corner(i, j));
  auto id = [&](int i, int j) { return base + j * (nu + 1) + i; };
  for (int j = 0; j < nv; ++j)
    for (int i = 0; i < nu; ++i) {
      Eigen::Vector3i t1(id(i, j), id(i + 1, j), id(i + 1, j + 1)), t2(id(i, j), id(i + 1, j + 1), id(i, j + 1));
      if (flip) {
        std::swap(t1[1], t1[2]);
        std::swap(t2[1], t2[2]);
      }
      m.faces.push_back(t1);
      m.faces.push_back(t2);
    }
}

}  // namespace

TriangleMesh UvSphere(double r, int segments, int rings) {
  if (!(r > 0) || segments < 3 || rings < 2) throw std::invalid_argument("shapes::UvSphere: r > 0, segments >= 3, rings >= 2");
  TriangleMesh m;
  m.vertices.emplace_back(0, 0, 2 * r);  // north pole
  for (int k = 1; k < rings; ++k) {
    const double theta = kPi * k / rings;
    for (int i = 0; i < segments; ++i) {
      const double phi = 2 * kPi * i / segments;
      m.vertices.emplace_back(r * std::sin(theta) * std::cos(phi), r * std::sin(theta) * std::sin(phi),
                              r + r * std::cos(theta));
    }
  }
  m.vertices.emplace_back(0, 0, 0);  // south pole
  const int south = static_cast<int>(m.vertices.size()) - 1;
  auto id = [&](int ring, int i) { return 1 + (ring - 1) * segments + (i % segments); };
  for (int i = 0; i < segments; ++i) m.faces.emplace_back(0, id(1, i), id(1, i + 1));
  for (int k = 1; k + 1 < rings; ++k)
    for (int i = 0; i < segments; ++i) {
      m.faces.emplace_back(id(k, i), id(k + 1, i), id(k + 1, i + 1));
      m.faces.emplace_back(id(k, i), id(k + 1, i + 1), id(k, i + 1));
    }
  for (int i = 0; i < segments; ++i) m.faces.emplace_back(south, id(rings - 1, i + 1), id(rings - 1, i));
  return Finish(std::move(m));
}

TriangleMesh SplitAtRandomPoints(const TriangleMesh& in, double fraction, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  TriangleMesh m = in;
  m.faces.clear();
  m.face_uvs.clear();  // the test shapes have no texture; a split face would need its own
  m.uvs.clear();
  for (const auto& f : in.faces) {
    if (u(rng) >= fraction) {
      m.faces.push_back(f);
      continue;
    }
    // A random point well inside (barycentric weights of at least 0.05 each).
    double a = 0.05 + 0.85 * u(rng), b = 0.05 + 0.85 * u(rng);
    if (a + b > 0.95) {
      a = 0.95 - a + 0.05;
      b = 0.95 - b + 0.05;
    }
    const double c = 1 - a - b;
    const int p = static_cast<int>(m.vertices.size());
    m.vertices.push_back(a * in.vertices[f[0]] + b * in.vertices[f[1]] + c * in.vertices[f[2]]);
    if (!m.colors.empty()) m.colors.push_back(m.colors[f[0]]);
    m.faces.emplace_back(f[0], f[1], p);
    m.faces.emplace_back(f[1], f[2], p);
    m.faces.emplace_back(f[2], f[0], p);
  }
  return m;
}

TriangleMesh Box(double sx, double sy, double sz, double cell) {
  if (!(sx > 0 && sy > 0 && sz > 0 && cell > 0)) throw std::invalid_argument("shapes::Box: sizes must be > 0");
  const int nx = std::max(1, static_cast<int>(std::ceil(sx / cell)));
  const int ny = std::max(1, static_cast<int>(std::ceil(sy / cell)));
  const int nz = std::max(1, static_cast<int>(std::ceil(sz / cell)));
  auto X = [&](int i) { return -0.5 * sx + sx * i / nx; };
  auto Y = [&](int j) { return -0.5 * sy + sy * j / ny; };
  auto Z = [&](int k) { return sz * k / nz; };
  TriangleMesh m;
  // Each face: (u, v) chosen so that u x v points outwards, then `flip` fixes the rest in Finish.
  Grid(m, nx, ny, [&](int i, int j) { return Eigen::Vector3d(X(i), Y(j), sz); }, false);   // top, +z
  Grid(m, nx, ny, [&](int i, int j) { return Eigen::Vector3d(X(i), Y(j), 0); }, true);     // bottom, -z
  Grid(m, ny, nz, [&](int j, int k) { return Eigen::Vector3d(0.5 * sx, Y(j), Z(k)); }, false);   // +x
  Grid(m, ny, nz, [&](int j, int k) { return Eigen::Vector3d(-0.5 * sx, Y(j), Z(k)); }, true);   // -x
  Grid(m, nx, nz, [&](int i, int k) { return Eigen::Vector3d(X(i), -0.5 * sy, Z(k)); }, false);  // -y
  Grid(m, nx, nz, [&](int i, int k) { return Eigen::Vector3d(X(i), 0.5 * sy, Z(k)); }, true);    // +y
  return Finish(std::move(m));
}

TriangleMesh Cylinder(double r, double h, int segments) {
  if (!(r > 0 && h > 0) || segments < 3) throw std::invalid_argument("shapes::Cylinder: bad size");
  const double step = 2 * kPi * r / segments;
  const int rings = std::max(1, static_cast<int>(std::ceil(h / step)));
  const int radial = std::max(1, static_cast<int>(std::ceil(r / step)));
  // Shared formulas so that coincident vertices are bit-identical (welded in Finish).
  auto Z = [&](int j) { return j == rings ? h : h * j / rings; };
  auto Rad = [&](int q) { return q == radial ? r : r * q / radial; };
  auto ring_pt = [&](int k, double rad, double z) {
    const double th = 2 * kPi * (k % segments) / segments;
    return Eigen::Vector3d(rad * std::cos(th), rad * std::sin(th), z);
  };
  TriangleMesh m;
  Grid(m, segments, rings, [&](int k, int j) { return ring_pt(k, r, Z(j)); }, false);
  for (int cap = 0; cap < 2; ++cap) {
    const double z = cap == 0 ? 0.0 : Z(rings);
    const int centre = static_cast<int>(m.vertices.size());
    m.vertices.emplace_back(0, 0, z);
    const int first_ring = static_cast<int>(m.vertices.size());
    // Rings of radius Rad(1) .. Rad(radial) = r (the side's end ring).
    Grid(m, segments, radial - 1, [&](int k, int q) { return ring_pt(k, Rad(q + 1), z); }, cap == 1);
    for (int k = 0; k < segments; ++k) {
      Eigen::Vector3i t(centre, first_ring + k, first_ring + k + 1);
      if (cap == 0) std::swap(t[1], t[2]);
      m.faces.push_back(t);
    }
  }
  return Finish(std::move(m));
}

TriangleMesh Sphere(double r, int subdivisions) {
  if (!(r > 0) || subdivisions < 0 || subdivisions > 8) throw std::invalid_argument("shapes::Sphere: bad size");
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  TriangleMesh m;
  for (const auto& v : {Eigen::Vector3d(-1, t, 0), Eigen::Vector3d(1, t, 0), Eigen::Vector3d(-1, -t, 0),
                        Eigen::Vector3d(1, -t, 0), Eigen::Vector3d(0, -1, t), Eigen::Vector3d(0, 1, t),
                        Eigen::Vector3d(0, -1, -t), Eigen::Vector3d(0, 1, -t), Eigen::Vector3d(t, 0, -1),
                        Eigen::Vector3d(t, 0, 1), Eigen::Vector3d(-t, 0, -1), Eigen::Vector3d(-t, 0, 1)})
    m.vertices.push_back(v.normalized());
  m.faces = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
             {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
             {3, 8, 9},  {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  for (int s = 0; s < subdivisions; ++s) {
    std::map<std::pair<int, int>, int> mid;
    auto midpoint = [&](int a, int b) {
      const auto key = std::minmax(a, b);
      auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      const int id = static_cast<int>(m.vertices.size());
      m.vertices.push_back((m.vertices[a] + m.vertices[b]).normalized());
      mid.emplace(key, id);
      return id;
    };
    std::vector<Eigen::Vector3i> out;
    for (const auto& f : m.faces) {
      const int a = midpoint(f[0], f[1]), b = midpoint(f[1], f[2]), c = midpoint(f[2], f[0]);
      out.emplace_back(f[0], a, c);
      out.emplace_back(f[1], b, a);
      out.emplace_back(f[2], c, b);
      out.emplace_back(a, b, c);
    }
    m.faces = std::move(out);
  }
  for (auto& v : m.vertices) v = r * v + Eigen::Vector3d(0, 0, r);
  return Finish(std::move(m));
}

TriangleMesh TorusSegment(const Eigen::Vector3d& c, double R, double rt, double a0, double a1, int along,
                          int around) {
  if (!(R > rt && rt > 0) || along < 1 || around < 3) throw std::invalid_argument("shapes::TorusSegment: bad size");
  auto pt = [&](int i, int k) {
    const double th = a0 + (a1 - a0) * i / along;
    const double ph = 2 * kPi * (k % around) / around;
    const Eigen::Vector3d radial(std::cos(th), 0, std::sin(th));
    return Eigen::Vector3d(c + R * radial + rt * (std::cos(ph) * radial + std::sin(ph) * Eigen::Vector3d::UnitY()));
  };
  TriangleMesh m;
  Grid(m, along, around, pt, true);  // u along the tube, v around it: flipped to face outwards
  for (int end = 0; end < 2; ++end) {
    const int i = end == 0 ? 0 : along;
    const double th = a0 + (a1 - a0) * i / along;
    const int centre = static_cast<int>(m.vertices.size());
    m.vertices.push_back(c + R * Eigen::Vector3d(std::cos(th), 0, std::sin(th)));
    // The fan (centre, p_k, p_k+1) faces along the tube's tangent: outwards at the far end.
    for (int k = 0; k < around; ++k) {
      Eigen::Vector3i t(centre, static_cast<int>(m.vertices.size()), static_cast<int>(m.vertices.size()) + 1);
      m.vertices.push_back(pt(i, k));
      if (k == around - 1) t[2] = centre + 1;
      if (end == 0) std::swap(t[1], t[2]);
      m.faces.push_back(t);
    }
  }
  return Finish(std::move(m));
}

TriangleMesh Append(const TriangleMesh& a, const TriangleMesh& b) {
  TriangleMesh m;
  m.vertices = a.vertices;
  m.faces = a.faces;
  const int off = static_cast<int>(a.vertices.size());
  m.vertices.insert(m.vertices.end(), b.vertices.begin(), b.vertices.end());
  for (const auto& f : b.faces) m.faces.emplace_back(f[0] + off, f[1] + off, f[2] + off);
  return m;
}

TriangleMesh Mug(double r, double h, int segments) {
  const double R = 0.3 * h, rt = 0.07 * h;
  const double a = 70.0 * kPi / 180.0;  // the ends enter the body
  return Append(Cylinder(r, h, segments),
                TorusSegment(Eigen::Vector3d(-r, 0, 0.5 * h), R, rt, a, 2 * kPi - a, 48, 16));
}

}  // namespace ngarig::planner::shapes
