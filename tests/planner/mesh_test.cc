#include "ngarig/planner/mesh.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <numbers>

#include "ngarig/planner/mesh_io.h"
#include "ngarig/test/support.h"

namespace ngarig::planner {
namespace {

// A unit cube [0,1]^3 with 12 outward triangles.
TriangleMesh Cube(double s = 1.0) {
  TriangleMesh m;
  for (int i = 0; i < 8; ++i) m.vertices.emplace_back(s * (i & 1), s * ((i >> 1) & 1), s * ((i >> 2) & 1));
  const int q[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (auto& f : q) {
    m.faces.emplace_back(f[0], f[1], f[2]);
    m.faces.emplace_back(f[0], f[2], f[3]);
  }
  return m;
}

// A torus (genus 1): major radius R, minor r, n x k quads split into triangles.
TriangleMesh Torus(double R, double r, int n, int k) {
  TriangleMesh m;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < k; ++j) {
      const double u = 2 * std::numbers::pi * i / n, v = 2 * std::numbers::pi * j / k;
      m.vertices.emplace_back((R + r * std::cos(v)) * std::cos(u), (R + r * std::cos(v)) * std::sin(u), r * std::sin(v));
    }
  auto id = [&](int i, int j) { return ((i + n) % n) * k + (j + k) % k; };
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < k; ++j) {
      m.faces.emplace_back(id(i, j), id(i + 1, j), id(i + 1, j + 1));
      m.faces.emplace_back(id(i, j), id(i + 1, j + 1), id(i, j + 1));
    }
  return m;
}

TEST(Mesh, CubeIsAClosedGenusZeroSolid) {
  const TriangleMesh m = Cube(2.0);
  const MeshTopology t = AnalyzeTopology(m);
  EXPECT_EQ(t.vertices, 8u);
  EXPECT_EQ(t.edges, 18u);
  EXPECT_EQ(t.faces, 12u);
  EXPECT_EQ(t.euler, 2);
  EXPECT_TRUE(t.closed);
  EXPECT_TRUE(t.manifold);
  EXPECT_TRUE(t.oriented);
  EXPECT_EQ(t.genus, 0);
  EXPECT_EQ(t.components, 1);
  EXPECT_NEAR(SignedVolume(m), 8.0, 1e-12);
  EXPECT_NEAR(SurfaceArea(m), 24.0, 1e-12);
  const auto box = BoundingBox(m);
  EXPECT_TRUE(box.min().isApprox(Eigen::Vector3d::Zero()));
  EXPECT_TRUE(box.max().isApprox(Eigen::Vector3d(2, 2, 2)));
  EXPECT_TRUE(BoundaryEdges(m).empty());
  // Outward normals: the face normals point away from the centre.
  const auto fn = FaceNormals(m);
  for (std::size_t i = 0; i < m.faces.size(); ++i) {
    const Eigen::Vector3d c = (m.vertices[m.faces[i][0]] + m.vertices[m.faces[i][1]] + m.vertices[m.faces[i][2]]) / 3;
    EXPECT_GT(fn[i].dot(c - Eigen::Vector3d(1, 1, 1)), 0) << "face " << i;
  }
}

TEST(Mesh, TorusHasGenusOne) {
  const TriangleMesh m = Torus(2.0, 0.5, 48, 24);
  const MeshTopology t = AnalyzeTopology(m);
  EXPECT_EQ(t.euler, 0);
  EXPECT_TRUE(t.closed);
  EXPECT_TRUE(t.manifold);
  EXPECT_EQ(t.genus, 1);
  // Volume 2 pi^2 R r^2, approached from below by the inscribed polyhedron.
  const double exact = 2 * std::numbers::pi * std::numbers::pi * 2.0 * 0.25;
  EXPECT_NEAR(SignedVolume(m), exact, 0.02 * exact);
  EXPECT_LT(SignedVolume(m), exact);
}

TEST(Mesh, TwoCubesAreTwoComponents) {
  TriangleMesh a = Cube(), b = Cube();
  Transform(b, Eigen::Affine3d(Eigen::Translation3d(3, 0, 0)));
  const int off = static_cast<int>(a.vertices.size());
  for (auto& v : b.vertices) a.vertices.push_back(v);
  for (auto& f : b.faces) a.faces.push_back(f + Eigen::Vector3i::Constant(off));
  std::vector<int> labels;
  EXPECT_EQ(ConnectedComponents(a, &labels), 2);
  EXPECT_EQ(labels.front(), 0);
  EXPECT_EQ(labels.back(), 1);
  const MeshTopology t = AnalyzeTopology(a);
  EXPECT_EQ(t.euler, 4);
  EXPECT_EQ(t.genus, 0);
}

TEST(Mesh, OpenBoxHasBoundaryAndNoGenus) {
  TriangleMesh m = Cube();
  m.faces.resize(10);  // remove the last quad (x = 1 side)
  const MeshTopology t = AnalyzeTopology(m);
  EXPECT_FALSE(t.closed);
  EXPECT_EQ(t.boundary_edges, 4u);
  EXPECT_EQ(t.genus, -1);
  EXPECT_EQ(BoundaryEdges(m).size(), 4u);
}

TEST(Mesh, MisorientedFaceIsDetected) {
  TriangleMesh m = Cube();
  std::swap(m.faces[0][1], m.faces[0][2]);
  const MeshTopology t = AnalyzeTopology(m);
  EXPECT_FALSE(t.oriented);
  EXPECT_EQ(t.misoriented_edges, 3u);
}

TEST(Mesh, BowTieVertexIsNonManifold) {
  TriangleMesh m;
  m.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {-1, 0, 0}, {0, -1, 0}};
  m.faces = {{0, 1, 2}, {0, 3, 4}};
  const MeshTopology t = AnalyzeTopology(m);
  EXPECT_EQ(t.nonmanifold_vertices, 1u);
  EXPECT_FALSE(t.manifold);
}

TEST(Mesh, WeldMergesSplitCornersAndDropsCollapsedFaces) {
  // A cube with every face's corners duplicated (as STL stores it), with tiny noise.
  const TriangleMesh c = Cube();
  TriangleMesh m;
  int k = 0;
  for (const auto& f : c.faces) {
    for (int j = 0; j < 3; ++j) m.vertices.push_back(c.vertices[f[j]] + Eigen::Vector3d::Constant(1e-9 * (k % 3)));
    m.faces.emplace_back(k * 3, k * 3 + 1, k * 3 + 2);
    ++k;
  }
  EXPECT_FALSE(IsClosed(m));
  EXPECT_EQ(WeldVertices(m, 1e-6), 36u - 8u);
  EXPECT_EQ(m.vertices.size(), 8u);
  EXPECT_TRUE(IsClosed(m));
  EXPECT_EQ(AnalyzeTopology(m).genus, 0);

  // Welding with a large eps collapses faces; they are dropped.
  TriangleMesh small = Cube(1e-4);
  WeldVertices(small, 1e-3);
  EXPECT_EQ(small.vertices.size(), 1u);
  EXPECT_TRUE(small.faces.empty());
}

TEST(Mesh, RemoveDegenerateAndUnreferenced) {
  TriangleMesh m = Cube();
  m.vertices.emplace_back(5, 5, 5);                 // unreferenced
  m.faces.emplace_back(0, 0, 1);                    // repeated index
  m.vertices.emplace_back(0.5, 0, 0);
  m.faces.emplace_back(0, 1, 9);                    // zero area (collinear)
  EXPECT_EQ(RemoveDegenerateFaces(m), 2u);
  EXPECT_EQ(RemoveUnreferencedVertices(m), 2u);
  EXPECT_EQ(m.vertices.size(), 8u);
  EXPECT_TRUE(IsClosed(m));
}

TEST(Mesh, TransformMovesAndReflectionKeepsOutwardOrientation) {
  TriangleMesh m = Cube();
  Eigen::Affine3d T = Eigen::Affine3d::Identity();
  T.linear() = Eigen::Vector3d(-1, 1, 1).asDiagonal();
  Transform(m, T);
  EXPECT_NEAR(SignedVolume(m), 1.0, 1e-12);
  EXPECT_NEAR(BoundingBox(m).min().x(), -1.0, 1e-12);
}

TEST(Mesh, ValidateRejectsBadIndices) {
  TriangleMesh m = Cube();
  m.faces.emplace_back(0, 1, 8);
  EXPECT_THROW(m.Validate(), MeshFormatError);
}

// ---- files ------------------------------------------------------------------------------------

void ExpectSameGeometry(const TriangleMesh& a, const TriangleMesh& b, double tol) {
  ASSERT_EQ(a.vertices.size(), b.vertices.size());
  ASSERT_EQ(a.faces.size(), b.faces.size());
  for (std::size_t i = 0; i < a.vertices.size(); ++i) EXPECT_LT((a.vertices[i] - b.vertices[i]).norm(), tol) << i;
  for (std::size_t i = 0; i < a.faces.size(); ++i) EXPECT_EQ(a.faces[i], b.faces[i]) << i;
}

TEST(MeshIo, RoundTripsEveryFormat) {
  test::TempDir dir;
  TriangleMesh m = Torus(0.1, 0.03, 12, 8);
  for (std::size_t i = 0; i < m.vertices.size(); ++i)
    m.colors.emplace_back(float(i % 7) / 6.f, float(i % 5) / 4.f, float(i % 3) / 2.f);
  for (const char* name : {"a.ply", "b.obj", "d.off"}) {
    for (bool binary : {true, false}) {
      SaveMesh(m, dir / name, {.binary = binary});
      const TriangleMesh r = LoadMesh(dir / name);
      ExpectSameGeometry(m, r, 1e-12);
      ASSERT_TRUE(r.HasColors()) << name;
      for (std::size_t i = 0; i < m.colors.size(); ++i)
        EXPECT_LT((r.colors[i] - m.colors[i]).norm(), 0.5f / 255 * 2) << name << " " << i;
    }
  }
  for (bool binary : {true, false}) {
    SaveMesh(m, dir / "c.stl", {.binary = binary});
    const TriangleMesh r = LoadMesh(dir / "c.stl");  // welded: same connectivity up to renumbering
    const MeshTopology t = AnalyzeTopology(r);
    EXPECT_EQ(t.vertices, m.vertices.size());
    EXPECT_EQ(t.genus, 1);
    EXPECT_NEAR(SignedVolume(r), SignedVolume(m), 1e-7);
  }
}

TEST(MeshIo, ObjWithSlashesPolygonsNegativeIndicesAndUvs) {
  const std::string obj =
      "# a unit square pyramid, base as one quad\n"
      "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 0.5 1\n"
      "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvt 0.5 0.5\n"
      "vn 0 0 1\n"
      "f 1/1/1 4/4/1 3/3/1 2/2/1\n"    // base, seen from below: counter-clockwise from outside
      "f 1/1 2/2 5/5\n"
      "f 2//1 3//1 5//1\n"
      "f -4 -2 -1\n"                   // relative: with 5 vertices, -4 = v2, -2 = v4, -1 = v5
      "f 4 1 5\n";
  const TriangleMesh m = ParseObj(obj, "pyramid.obj");
  EXPECT_EQ(m.vertices.size(), 5u);
  EXPECT_EQ(m.faces.size(), 6u);  // quad -> 2 triangles
  ASSERT_TRUE(m.HasUvs());
  EXPECT_EQ(m.faces[2], Eigen::Vector3i(0, 1, 4));
  EXPECT_EQ(m.face_uvs[2], Eigen::Vector3i(0, 1, 4));
  EXPECT_EQ(m.faces[4], Eigen::Vector3i(1, 3, 4));
}

TEST(MeshIo, NonConvexPolygonIsEarClipped) {
  // An L-shaped hexagon in the plane z = 0: a fan from vertex 0 would cover the notch.
  std::vector<Eigen::Vector3d> v = {{0, 0, 0}, {2, 0, 0}, {2, 1, 0}, {1, 1, 0}, {1, 2, 0}, {0, 2, 0}};
  const auto tris = TriangulatePolygon(v, {0, 1, 2, 3, 4, 5});
  ASSERT_EQ(tris.size(), 4u);
  double area = 0;
  for (const auto& t : tris) {
    const double a = (v[t[1]] - v[t[0]]).cross(v[t[2]] - v[t[0]]).z() / 2;
    EXPECT_GT(a, 0);  // orientation kept
    area += a;
  }
  EXPECT_NEAR(area, 3.0, 1e-12);
}

TEST(MeshIo, ErrorsNameTheLine) {
  try {
    ParseObj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n", "bad.obj");
    FAIL() << "no error";
  } catch (const MeshFormatError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.obj:4:"), std::string::npos) << e.what();
  }
  try {
    ParseObj("v 0 0 zz\n", "bad.obj");
    FAIL() << "no error";
  } catch (const MeshFormatError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.obj:1:"), std::string::npos) << e.what();
  }
  try {
    ParsePly("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
             "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1\n3 0 1 2\n",
             "bad.ply");
    FAIL() << "no error";
  } catch (const MeshFormatError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.ply:12:"), std::string::npos) << e.what();
  }
  try {
    ParseOff("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n", "bad.off");
    FAIL() << "no error";
  } catch (const MeshFormatError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.off:6:"), std::string::npos) << e.what();
  }
  try {
    ParseStl("solid x\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n  endloop\n endfacet\n",
             "bad.stl");
    FAIL() << "no error";
  } catch (const MeshFormatError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.stl:3:"), std::string::npos) << e.what();
  }
  EXPECT_THROW(LoadMesh("/nonexistent/x.ply"), MeshFormatError);
  EXPECT_THROW(LoadMesh("mesh.xyz"), MeshFormatError);
}

// The shared 6320-triangle teapot OBJ (../shared/data/meshes): loads, and is NOT watertight, as its
// PROVENANCE says (patch seams not welded, no bottom) -- which is why the simulator tessellates
// Newell's patches itself.
TEST(MeshIo, SharedTeapotObjLoadsAndIsOpen) {
  const auto path = test::SharedDataDir() / "meshes" / "teapot.obj";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "shared data not present: " << path;
  TriangleMesh m = LoadMesh(path);
  EXPECT_EQ(m.vertices.size(), 3644u);
  EXPECT_EQ(m.faces.size(), 6320u);
  EXPECT_FALSE(AnalyzeTopology(m).closed);
  WeldVertices(m, 1e-6);
  RemoveDegenerateFaces(m);
  const MeshTopology t = AnalyzeTopology(m);
  EXPECT_FALSE(t.closed);
  EXPECT_GT(t.boundary_edges, 0u);
}

TEST(MeshIo, BinaryPlyTruncatedNamesTheOffset) {
  test::TempDir dir;
  SaveMesh(Cube(), dir / "c.ply");
  std::ifstream in(dir / "c.ply", std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), {});
  bytes.resize(bytes.size() - 7);
  try {
    ParsePly(bytes, "cut.ply");
    FAIL() << "no error";
  } catch (const MeshFormatError& e) {
    EXPECT_NE(std::string(e.what()).find("byte offset"), std::string::npos) << e.what();
  }
}

// Issue #22: header counts went to reserve() (10^9, 2^63: bad_alloc, exit 1) and one huge polygon
// ran past a minute. Each is a MeshFormatError now, at once.
TEST(MeshIo, CountsAndPolygonsBeyondTheFileOrTheLimitAreRefused) {
  auto error = [](auto parse) {
    try {
      parse();
    } catch (const MeshFormatError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  const std::string header = "ply\nformat binary_little_endian 1.0\nelement vertex COUNT\nproperty float x\n"
                             "property float y\nproperty float z\nelement face 0\n"
                             "property list uchar int vertex_indices\nend_header\n";
  for (const std::string count : {"1000000000", "9223372036854775807"}) {
    std::string h = header;
    h.replace(h.find("COUNT"), 5, count);
    const std::string e = error([&] { ParsePly(h + std::string(24, '\0'), "huge.ply"); });
    EXPECT_NE(e.find("huge.ply"), std::string::npos) << e;
    EXPECT_NE(e.find("more than the file"), std::string::npos) << e;
  }
  EXPECT_NE(error([] { ParseOff("OFF\n1000000000 1 0\n0 0 0\n", "huge.off"); }).find("more than the file"),
            std::string::npos);
  // A polygon over the limit, in each text format and in PLY.
  const int n = kMaxPolygonVertices + 1;
  std::string obj, off = "OFF\n" + std::to_string(n) + " 1 0\n", face = std::to_string(n);
  std::string obj_face = "f";
  for (int i = 0; i < n; ++i) {
    const double a = 6.283185307179586 * i / n;
    // append(), not "x" + std::string: GCC 12 warns falsely (-Wrestrict) on the latter
    std::string v = std::to_string(std::cos(a));
    v.append(" ").append(std::to_string(std::sin(a))).append(" 0");
    obj.append("v ").append(v).append("\n");
    off.append(v).append("\n");
    face.append(" ").append(std::to_string(i));
    obj_face.append(" ").append(std::to_string(i + 1));
  }
  EXPECT_NE(error([&] { ParseObj(obj + obj_face + "\n", "gon.obj"); }).find("triangulate the mesh first"),
            std::string::npos);
  EXPECT_NE(error([&] { ParseOff(off + face + "\n", "gon.off"); }).find("triangulate the mesh first"),
            std::string::npos);
  // A float vertex index that is NaN or fractional.
  const std::string float_index = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                                  "property float z\nelement face 1\nproperty list uchar float vertex_indices\n"
                                  "end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 IDX\n";
  for (const std::string idx : {"nan", "1.5", "-inf"}) {
    std::string t = float_index;
    t.replace(t.find("IDX"), 3, idx);
    const std::string e = error([&] { ParsePly(t, "f.ply"); });
    EXPECT_TRUE(e.find("not an integer") != std::string::npos || e.find("f.ply:13") != std::string::npos) << idx << ": " << e;
  }
  std::string t = float_index;
  t.replace(t.find("IDX"), 3, "2");
  EXPECT_EQ(ParsePly(t, "f.ply").faces.size(), 1u);
  // At the limit it still loads.
  std::string ok = "OFF\n" + std::to_string(kMaxPolygonVertices) + " 1 0\n", ok_face = std::to_string(kMaxPolygonVertices);
  for (int i = 0; i < kMaxPolygonVertices; ++i) {
    const double a = 6.283185307179586 * i / kMaxPolygonVertices;
    ok.append(std::to_string(std::cos(a))).append(" ").append(std::to_string(std::sin(a))).append(" 0\n");
    ok_face.append(" ").append(std::to_string(i));
  }
  EXPECT_EQ(ParseOff(ok + ok_face + "\n", "ok.off").faces.size(), static_cast<std::size_t>(kMaxPolygonVertices - 2));
}

TEST(MeshIo, PlyBigEndianAndFloatColoursAndOtherElements) {
  std::string ply =
      "ply\nformat binary_big_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
      "property float red\nproperty float green\nproperty float blue\n"
      "element face 1\nproperty list uchar uint vertex_indices\nelement edge 1\nproperty int a\nproperty int b\n"
      "end_header\n";
  auto be32 = [&](uint32_t x) {
    for (int s = 24; s >= 0; s -= 8) ply.push_back(static_cast<char>((x >> s) & 0xff));
  };
  auto bef = [&](float f) { be32(std::bit_cast<uint32_t>(f)); };
  const float v[3][6] = {{0, 0, 0, 1, 0, 0}, {1, 0, 0, 0, 1, 0}, {0, 1, 0, 0, 0, 1}};
  for (auto& r : v)
    for (float x : r) bef(x);
  ply.push_back(3);
  be32(0);
  be32(1);
  be32(2);
  be32(0);
  be32(1);
  const TriangleMesh m = ParsePly(ply, "be.ply");
  ASSERT_EQ(m.faces.size(), 1u);
  EXPECT_EQ(m.vertices[1], Eigen::Vector3d(1, 0, 0));
  ASSERT_TRUE(m.HasColors());
  EXPECT_EQ(m.colors[2], Eigen::Vector3f(0, 0, 1));
}

}  // namespace
}  // namespace ngarig::planner
