// The Natural Grasping Axis planner (planner/nga, docs/nga.md) on analytic objects: each step on its
// own, then the targets of issue #8 with a 110 mm gripper (box, cylinder, sphere, plate, mug).
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <numbers>
#include <random>
#include <algorithm>
#include <iterator>
#include <set>
#include <sstream>

#include "ngarig/planner/mesh.h"
#include "ngarig/planner/nga.h"
#include "ngarig/planner/nga_json.h"
#include "ngarig/planner/nga_render.h"
#include "ngarig/planner/nga_shapes.h"
#include "ngarig/test/support.h"
#include "ngarig/util/units.h"

namespace ngarig::planner {
namespace {

constexpr double kDeg = util::kRadPerDeg;  // ngarig/util/units.h

NgaOptions Gripper110() {
  NgaOptions o;
  o.max_opening_m = 0.11;
  return o;
}

// Angle between two lines (directions up to sign), degrees.
double LineAngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::clamp(std::abs(a.normalized().dot(b.normalized())), 0.0, 1.0)) / kDeg;
}
// Distance from point p to the line g + t u.
double LineDistance(const Eigen::Vector3d& p, const Eigen::Vector3d& g, const Eigen::Vector3d& u) {
  return (p - g).cross(u.normalized()).norm();
}

std::string Describe(const NgaResult& r) {
  std::ostringstream s;
  s << r.surfaces.size() << " surfaces, " << r.couples.size() << " couples, " << r.axes.size() << " axes\n";
  for (const auto& a : r.axes)
    s << "  #" << a.rank << " dir " << a.direction.transpose() << " point " << a.point.transpose() << " gap "
      << a.eigen_gap << (a.ill_defined ? " ill-defined" : "") << " score " << a.score_m2
      << (a.checks.passed ? " ok" : " fails") << "\n";
  return s.str();
}

// ---- the test objects ---------------------------------------------------------------------

TEST(NgaShapes, AreClosedOutwardManifoldsOfTheRightVolume) {
  struct Case {
    const char* name;
    TriangleMesh mesh;
    double volume;
  };
  const double pi = std::numbers::pi;
  const Case cases[] = {
      {"box", shapes::Box(0.12, 0.06, 0.04), 0.12 * 0.06 * 0.04},
      {"cylinder", shapes::Cylinder(0.035, 0.15), pi * 0.035 * 0.035 * 0.15},
      {"sphere", shapes::Sphere(0.04, 4), 4.0 / 3.0 * pi * 0.04 * 0.04 * 0.04},
      {"torus segment", shapes::TorusSegment({0, 0, 0.05}, 0.03, 0.007, 0.0, pi, 48, 16),
       pi * 0.007 * 0.007 * pi * 0.03},  // 16 sides around: 2.6 % less than the round tube
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.name);
    const MeshTopology t = AnalyzeTopology(c.mesh);
    EXPECT_TRUE(t.closed);
    EXPECT_TRUE(t.manifold);
    EXPECT_TRUE(t.oriented);
    EXPECT_EQ(t.components, 1);
    EXPECT_NEAR(SignedVolume(c.mesh), c.volume, 0.03 * c.volume);
  }
  const TriangleMesh mug = shapes::Mug();
  const MeshTopology t = AnalyzeTopology(mug);
  EXPECT_TRUE(t.closed && t.oriented);
  EXPECT_EQ(t.components, 2);  // the handle sinks into the body: two overlapping closed parts
  EXPECT_NEAR(BoundingBox(mug).min().z(), 0.0, 1e-12);
}

// ---- preparation --------------------------------------------------------------------------

template <class F>
std::string ErrorOf(F f) {
  try {
    f();
  } catch (const NgaInputError& e) {
    return e.what();
  }
  return "";
}

// Taubin smoothing (planner/mesh.h) on a sphere with radial noise: the noise drops, the radius and
// the volume stay (no Laplacian shrinkage), the topology is untouched.
TEST(MeshSmoothing, TaubinRemovesNoiseWithoutShrinking) {
  const double r = 0.05;
  TriangleMesh m = shapes::Sphere(r, 4);
  auto rng = test::Rng(7);
  std::normal_distribution<double> noise(0.0, 0.0008);  // 0.8 mm, a voxel staircase's order
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();  // (the shape rests on the table: z = r)
  for (const auto& v : m.vertices) centre += v / static_cast<double>(m.vertices.size());
  for (auto& v : m.vertices) v = centre + (v - centre) * (1.0 + noise(rng) / r);
  auto radial_rms = [&](const TriangleMesh& x) {
    double s = 0;
    for (const auto& v : x.vertices) s += ((v - centre).norm() - r) * ((v - centre).norm() - r);
    return std::sqrt(s / static_cast<double>(x.vertices.size()));
  };
  const double before = radial_rms(m);
  const double volume = SignedVolume(m);
  const auto topo = AnalyzeTopology(m);
  TaubinSmooth(m, 20);
  EXPECT_LT(radial_rms(m), 0.35 * before) << "before " << before << " after " << radial_rms(m);
  EXPECT_NEAR(SignedVolume(m) / volume, 1.0, 0.02);
  const auto after = AnalyzeTopology(m);
  EXPECT_EQ(after.faces, topo.faces);
  EXPECT_EQ(after.genus, topo.genus);
  EXPECT_TRUE(after.closed);
  TriangleMesh same = shapes::Sphere(r, 4);
  TaubinSmooth(same, 0);  // zero iterations change nothing
  EXPECT_EQ(SignedVolume(same), SignedVolume(shapes::Sphere(r, 4)));
  EXPECT_THROW(TaubinSmooth(m, -1), std::invalid_argument);
  EXPECT_THROW(TaubinSmooth(m, 1, 0.5, -0.4), std::invalid_argument);  // |mu| must exceed lambda
}

// The planner's surface_smoothing applies it before the mega-surfaces: a noisy cylinder's panel
// still starts with its axis, and the regions are larger than without it.
TEST(NgaPrepare, SurfaceSmoothingMergesANoisySurfaceIntoFewerRegions) {
  TriangleMesh m = shapes::Cylinder(0.035, 0.15);
  auto rng = test::Rng(11);
  std::normal_distribution<double> noise(0.0, 0.0005);
  for (auto& v : m.vertices) v += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
  NgaOptions raw;
  raw.max_opening_m = 0.11;
  NgaOptions smooth = raw;
  smooth.surface_smoothing = 10;
  const NgaResult a = NgaPlanner(raw).Plan(m);
  const NgaResult b = NgaPlanner(smooth).Plan(m);
  EXPECT_LT(b.surfaces.size(), a.surfaces.size());
  ASSERT_FALSE(b.axes.empty());
  EXPECT_GT(std::abs(b.axes[0].direction.z()), std::cos(3.0 * std::numbers::pi / 180.0));
  NgaOptions bad = raw;
  bad.surface_smoothing = 201;
  EXPECT_THROW(bad.Check(), NgaInputError);
}

TEST(NgaPrepare, RejectsAnEmptyMesh) {
  TriangleMesh m;
  m.vertices = {{0, 0, 0}, {1, 0, 0}};
  EXPECT_NE(ErrorOf([&] { PrepareMesh(m, {}); }).find("no triangles"), std::string::npos);
}

TEST(NgaPrepare, RejectsANonFiniteCoordinate) {
  TriangleMesh m = shapes::Box(0.05, 0.05, 0.05);
  m.vertices[3].y() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(ErrorOf([&] { PrepareMesh(m, {}); }).find("non-finite"), std::string::npos);
}

TEST(NgaPrepare, RejectsABadIndex) {
  TriangleMesh m = shapes::Box(0.05, 0.05, 0.05);
  m.faces[0][1] = static_cast<int>(m.vertices.size()) + 5;
  EXPECT_NE(ErrorOf([&] { PrepareMesh(m, {}); }).find("corrupt"), std::string::npos);
}

TEST(NgaPrepare, RejectsAMeshInMillimetresWithTheHint) {
  TriangleMesh m = shapes::Box(0.1, 0.05, 0.04);
  for (auto& v : m.vertices) v *= 1000.0;  // a 100 mm object written in millimetres reads 100 m wide
  const std::string e = ErrorOf([&] { PrepareMesh(m, {}); });
  EXPECT_NE(e.find("100 m across"), std::string::npos) << e;
  EXPECT_NE(e.find("--mesh-unit mm"), std::string::npos) << e;
  for (auto& v : m.vertices) v *= 1e-6;  // now 0.1 mm wide
  EXPECT_NE(ErrorOf([&] { PrepareMesh(m, {}); }).find("unit"), std::string::npos);
}

TEST(NgaPrepare, WarnsAboutAnOpenMeshButPlansIt) {
  TriangleMesh m = shapes::Box(0.12, 0.06, 0.04);
  // Drop the top face (every triangle at z = 0.04).
  std::vector<Eigen::Vector3i> kept;
  for (const auto& f : m.faces)
    if (!(m.vertices[f[0]].z() > 0.039 && m.vertices[f[1]].z() > 0.039 && m.vertices[f[2]].z() > 0.039))
      kept.push_back(f);
  m.faces = kept;
  const PreparedMesh p = PrepareMesh(m, Gripper110());
  EXPECT_FALSE(p.stats.closed);
  EXPECT_GT(p.stats.boundary_edges, 0u);
  ASSERT_FALSE(p.warnings.empty());
  EXPECT_NE(p.warnings[0].find("not closed"), std::string::npos);
  const NgaResult r = NgaPlanner(Gripper110()).Plan(m);
  ASSERT_FALSE(r.axes.empty()) << Describe(r);
  EXPECT_LT(LineAngleDeg(r.axes[0].direction, Eigen::Vector3d::UnitX()), 2.0) << Describe(r);
}

TEST(NgaPrepare, FlipsAnInsideOutMesh) {
  TriangleMesh m = shapes::Box(0.12, 0.06, 0.04);
  for (auto& f : m.faces) std::swap(f[1], f[2]);
  const PreparedMesh p = PrepareMesh(m, Gripper110());
  EXPECT_TRUE(p.stats.flipped);
  EXPECT_GT(p.stats.volume_m3, 0);
  EXPECT_GT(SignedVolume(p.mesh), 0);
}

// Issue #22: max_edge_m = 1e-9 passed the range check and the splitting never ended.
TEST(NgaPrepare, AMaxEdgeThatWouldMakeMillionsOfFacesIsBadInput) {
  const TriangleMesh m = shapes::Box(0.12, 0.06, 0.04, 1.0);
  NgaOptions o = Gripper110();
  o.max_edge_m = 1e-9;
  const std::string e = ErrorOf([&] { PrepareMesh(m, o); });
  EXPECT_NE(e.find("max_edge_m"), std::string::npos) << e;
  EXPECT_NE(e.find("raise max_edge_m"), std::string::npos) << e;
  o.max_edge_m = 0.005;  // ~2500 faces: fine
  EXPECT_EQ(ErrorOf([&] { PrepareMesh(m, o); }), "");
}

TEST(NgaPrepare, SplitsLongEdgesAndStaysClosed) {
  const TriangleMesh m = shapes::Box(0.12, 0.06, 0.04, 1.0);  // one quad per face: 12 triangles
  ASSERT_EQ(m.faces.size(), 12u);
  NgaOptions o = Gripper110();
  const PreparedMesh p = PrepareMesh(m, o);
  EXPECT_GT(p.stats.edge_splits, 0u);
  double longest = 0;
  for (const auto& f : p.mesh.faces)
    for (int k = 0; k < 3; ++k)
      longest = std::max(longest, (p.mesh.vertices[f[(k + 1) % 3]] - p.mesh.vertices[f[k]]).norm());
  EXPECT_LE(longest, o.max_edge_m + 1e-12);
  const MeshTopology t = AnalyzeTopology(p.mesh);
  EXPECT_TRUE(t.closed && t.manifold && t.oriented);
  EXPECT_NEAR(SurfaceArea(p.mesh), SurfaceArea(m), 1e-12);
  EXPECT_NEAR(SignedVolume(p.mesh), SignedVolume(m), 1e-12);
  // ... and the 12-triangle box plans like the gridded one.
  const NgaResult r = NgaPlanner(o).Plan(m);
  ASSERT_FALSE(r.axes.empty());
  EXPECT_LT(LineAngleDeg(r.axes[0].direction, Eigen::Vector3d::UnitX()), 2.0) << Describe(r);
}

// ---- step 1 -------------------------------------------------------------------------------

TEST(NgaSurfaces, PartitionTheMeshIntoFingerSizedParallelPatches) {
  const NgaOptions o = Gripper110();
  for (const TriangleMesh& m : {shapes::Box(0.12, 0.06, 0.04), shapes::Cylinder(0.035, 0.15)}) {
    const PreparedMesh p = PrepareMesh(m, o);
    const auto s = BuildMegaSurfaces(p, o);
    std::vector<int> owner(p.mesh.faces.size(), -1);
    double total = 0, worst = 0;
    for (std::size_t i = 0; i < s.size(); ++i) {
      EXPECT_LE(s[i].area_m2, (1 + o.min_patch_fraction) * o.pad_area_m2 + 1e-12);
      EXPECT_NEAR(s[i].normal.norm(), 1.0, 1e-12);
      double area = 0;
      for (int f : s[i].faces) {
        EXPECT_EQ(owner[f], -1) << "face " << f << " in two surfaces";
        owner[f] = static_cast<int>(i);
        area += p.areas[f];
        // Each triangle was within parallelism_deg of the mean (and of the seed) when it joined; the
        // final mean moves a little.
        worst = std::max(worst, std::acos(std::min(1.0, p.normals[f].dot(s[i].normal))) / kDeg);
      }
      EXPECT_NEAR(area, s[i].area_m2, 1e-15);
      total += area;
    }
    for (std::size_t f = 0; f < owner.size(); ++f) EXPECT_GE(owner[f], 0) << "face " << f << " in no surface";
    EXPECT_LT(worst, o.parallelism_deg + 2) << "worst angle of a triangle to its surface's normal";
    EXPECT_NEAR(total, p.stats.area_m2, 1e-12);
    // The box's faces are flat: their patches are full pads (or merged leftovers), most near the cap.
    int full = 0;
    for (const auto& si : s) full += si.area_m2 > 0.5 * o.pad_area_m2;
    EXPECT_GT(full, static_cast<int>(s.size()) / 2);
  }
}

TEST(NgaSurfaces, NormalSmoothingKeepsANoisySurfaceInFingerSizedPatches) {
  // A cylinder whose vertices are jittered by up to 0.3 mm radially (scan noise).
  TriangleMesh m = shapes::Cylinder(0.035, 0.15, 96);
  auto rng = test::Rng(8);
  std::uniform_real_distribution<double> jitter(-0.0003, 0.0003);
  for (auto& v : m.vertices) {
    const Eigen::Vector2d r(v.x(), v.y());
    if (r.norm() > 0.0349 && v.z() > 1e-9 && v.z() < 0.15 - 1e-9) {
      const Eigen::Vector2d q = r * (1 + jitter(rng) / r.norm());
      v.x() = q.x();
      v.y() = q.y();
    }
  }
  NgaOptions o = Gripper110();
  const PreparedMesh p = PrepareMesh(m, o);
  const std::size_t raw = BuildMegaSurfaces(p, o).size();
  o.normal_smoothing = 2;
  const std::size_t smooth = BuildMegaSurfaces(p, o).size();
  EXPECT_LT(smooth, raw * 3 / 4) << raw << " surfaces without smoothing, " << smooth << " with";
  EXPECT_LT(LineAngleDeg(NgaPlanner(o).Plan(m).axes.at(0).direction, Eigen::Vector3d::UnitZ()), 2.0);
}

TEST(NgaSurfaces, AreDeterministic) {
  const NgaOptions o = Gripper110();
  const PreparedMesh p = PrepareMesh(shapes::Mug(), o);
  const auto a = BuildMegaSurfaces(p, o), b = BuildMegaSurfaces(p, o);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].faces, b[i].faces);
    EXPECT_EQ(a[i].centroid, b[i].centroid);
  }
}

// ---- step 2 -------------------------------------------------------------------------------

TEST(NgaCouples, AreExactlyEquationTwoFoundThroughTheGrid) {
  const NgaOptions o = Gripper110();
  const PreparedMesh p = PrepareMesh(shapes::Box(0.12, 0.06, 0.04), o);
  const auto s = BuildMegaSurfaces(p, o);
  const auto couples = FindFacingCouples(s, o);
  // Brute force over all pairs, straight from eq. (2).
  std::set<std::pair<int, int>> expected, boundary;
  const double amax = std::atan(0.5);
  for (int i = 0; i < static_cast<int>(s.size()); ++i)
    for (int j = i + 1; j < static_cast<int>(s.size()); ++j) {
      const Eigen::Vector3d pij = s[j].centroid - s[i].centroid;
      const double ai = std::acos(std::clamp(pij.normalized().dot(-s[i].normal), -1.0, 1.0));
      const double aj = std::acos(std::clamp((-pij).normalized().dot(-s[j].normal), -1.0, 1.0));
      if (std::abs(std::max(ai, aj) - amax) < 1e-9) {  // on the cone's boundary: either is right
        boundary.insert({i, j});
        continue;
      }
      if (std::max(ai, aj) <= amax && pij.norm() < o.max_opening_m) expected.insert({i, j});
    }
  std::set<std::pair<int, int>> got;
  std::vector<int> count(s.size(), 0);
  for (const auto& c : couples) {
    if (!boundary.count({c.i, c.j})) got.insert({c.i, c.j});
    ++count[c.i];
    ++count[c.j];
  }
  std::vector<std::pair<int, int>> only_got, only_expected;
  std::set_difference(got.begin(), got.end(), expected.begin(), expected.end(), std::back_inserter(only_got));
  std::set_difference(expected.begin(), expected.end(), got.begin(), got.end(), std::back_inserter(only_expected));
  for (auto [i, j] : only_got) ADD_FAILURE() << "extra couple " << i << "-" << j << " " << s[i].centroid.transpose() << " n " << s[i].normal.transpose() << " / " << s[j].centroid.transpose() << " n " << s[j].normal.transpose();
  for (auto [i, j] : only_expected) ADD_FAILURE() << "missing couple " << i << "-" << j << " " << s[i].centroid.transpose() << " n " << s[i].normal.transpose() << " / " << s[j].centroid.transpose() << " n " << s[j].normal.transpose();
  ASSERT_FALSE(couples.empty());
  for (const auto& c : couples) {
    EXPECT_LE(c.alpha_rad, amax + 1e-12);
    EXPECT_LT(c.distance_m, o.max_opening_m);
    // The 120 mm faces (normals +-x) are beyond the 110 mm opening: no couple between them.
    EXPECT_LT(std::abs(c.closing.x()), 0.5);
    EXPECT_NEAR(c.weight, s[c.j].area_m2 / count[c.i] + s[c.i].area_m2 / count[c.j], 1e-15);
    EXPECT_NEAR(c.closing.norm(), 1.0, 1e-12);
    const Eigen::Vector3d expected_d = (s[c.j].normal - s[c.i].normal).normalized();
    EXPECT_LT((c.closing - expected_d).norm(), 1e-12);
  }
}

// ---- step 3 -------------------------------------------------------------------------------

TEST(NgaCriterion, ASingleCoupleLeavesTheDirectionFreeInAPlane) {
  std::vector<MegaSurface> s(2);
  s[0].area_m2 = s[1].area_m2 = 4e-4;
  s[0].centroid = {0, 0, 0};
  s[0].normal = {0, -1, 0};
  s[1].centroid = {0, 0.05, 0};
  s[1].normal = {0, 1, 0};
  const NgaOptions o;
  const auto couples = FindFacingCouples(s, o);
  ASSERT_EQ(couples.size(), 1u);
  const CriterionSolution sol = SolveCriterion(couples, {}, o);
  EXPECT_TRUE(sol.ill_defined);
  EXPECT_NEAR(sol.eigen_gap, 0.0, 1e-12);
  EXPECT_LT(LineAngleDeg(sol.free_plane_normal, Eigen::Vector3d::UnitY()), 1e-6);
  EXPECT_NEAR(sol.direction.dot(Eigen::Vector3d::UnitY()), 0.0, 1e-9);  // u* lies in the grasping plane
  // Weight S_j / N_i + S_i / N_j with N = 1 each.
  EXPECT_NEAR(couples[0].weight, 8e-4, 1e-15);
}

TEST(NgaCriterion, InfluenceScalesTheCouples) {
  // Two families of couples: closing along y (weight 1) and along z (weight 1).
  std::vector<FacingCouple> c(2);
  c[0].closing = Eigen::Vector3d::UnitY();
  c[1].closing = Eigen::Vector3d::UnitZ();
  c[0].weight = c[1].weight = 1;
  NgaOptions o;
  CriterionSolution sol = SolveCriterion(c, {}, o);
  EXPECT_LT(LineAngleDeg(sol.direction, Eigen::Vector3d::UnitX()), 1e-6);
  EXPECT_NEAR(sol.eigen_gap, 1.0, 1e-12);
  // zeta = 0 for the y family: u* is anywhere in the plane perpendicular to z.
  sol = SolveCriterion(c, {0.0, 1.0}, o);
  EXPECT_TRUE(sol.ill_defined);
  EXPECT_NEAR(sol.total_weight, 1.0, 1e-12);
}

TEST(NgaCriterion, CanonicalDirectionPointsUpOrAlongX) {
  EXPECT_EQ(CanonicalDirection({0, 0, -1}), Eigen::Vector3d(0, 0, 1));
  EXPECT_EQ(CanonicalDirection({-1, 0.05, -0.05}), Eigen::Vector3d(1, -0.05, 0.05));
  EXPECT_EQ(CanonicalDirection({0.05, -1, 0.05}), Eigen::Vector3d(-0.05, 1, -0.05));
}

// ---- step 5 -------------------------------------------------------------------------------

TEST(NgaConfine, KeepsTheInsideIntervalContainingOrNearestThePoint) {
  // Two boxes side by side along x with a 20 mm gap.
  TriangleMesh a = shapes::Box(0.04, 0.04, 0.04), b = shapes::Box(0.04, 0.04, 0.04);
  for (auto& v : a.vertices) v.x() -= 0.03;
  for (auto& v : b.vertices) v.x() += 0.03;
  const PreparedMesh p = PrepareMesh(shapes::Append(a, b), NgaOptions{});
  const MeshLineCaster caster(p);
  const Eigen::Vector3d ux = Eigen::Vector3d::UnitX();
  auto seg = ConfineLine(caster, {0.03, 0, 0.02}, ux);  // inside b
  ASSERT_TRUE(seg);
  EXPECT_NEAR(seg->a.x(), 0.01, 1e-12);
  EXPECT_NEAR(seg->b.x(), 0.05, 1e-12);
  seg = ConfineLine(caster, {-0.002, 0, 0.02}, ux);  // in the gap, nearer to a
  ASSERT_TRUE(seg);
  EXPECT_NEAR(seg->a.x(), -0.05, 1e-12);
  EXPECT_NEAR(seg->b.x(), -0.01, 1e-12);
  EXPECT_FALSE(ConfineLine(caster, {0, 0.5, 0.02}, ux));  // misses
  // A line along a grid line of the box's triangulation crosses edges and vertices: each crossing
  // counted once, so the depth stays consistent.
  const auto hits = caster.Cast({-0.1, 0, 0.02}, ux);
  ASSERT_EQ(hits.size(), 4u);
  EXPECT_TRUE(hits[0].entering && !hits[1].entering && hits[2].entering && !hits[3].entering);
}

// ---- step 7 -------------------------------------------------------------------------------

TEST(NgaGrasp, ChecksForceClosureWidthAndThePlate) {
  const NgaOptions o = Gripper110();
  const PreparedMesh p = PrepareMesh(shapes::Box(0.12, 0.06, 0.04), o);
  const MeshLineCaster caster(p);
  const Eigen::Vector3d centre(0, 0, 0.02), u = Eigen::Vector3d::UnitX();
  GraspFrame f;
  // Closing on the top and bottom faces: antipodal, but the lower finger is under the plate.
  GraspChecks g = EvaluateGrasp(caster, centre, u, Eigen::Vector3d::UnitZ(), {}, {}, o, &f);
  EXPECT_TRUE(g.contacts_found && g.force_closure && g.width_ok);
  EXPECT_NEAR(g.width_m, 0.04, 1e-12);
  EXPECT_NEAR(g.worst_contact_angle_deg, 0.0, 1e-6);
  EXPECT_FALSE(g.plate_clear);
  EXPECT_LT(g.hand_min_z_m, 0);
  EXPECT_FALSE(g.passed);
  // Closing on the side faces, from above: passes.
  g = EvaluateGrasp(caster, centre, u, Eigen::Vector3d::UnitY(), {}, {}, o, &f);
  EXPECT_TRUE(g.passed);
  EXPECT_NEAR(g.width_m, 0.06, 1e-12);
  EXPECT_NEAR(g.hand_min_z_m, 0.02 - o.finger_tip_beyond_m, 1e-12);
  EXPECT_LT((f.approach - Eigen::Vector3d(0, 0, -1)).norm(), 1e-12);
  EXPECT_NEAR((f.position - centre).norm(), 0.0, 1e-12);
  // Tilted 30 deg from y in the plane perpendicular to u (still on the side faces): the contact line
  // leaves the 26.6 deg friction cone.
  const Eigen::Vector3d tilted(0, std::cos(30 * kDeg), std::sin(30 * kDeg));
  g = EvaluateGrasp(caster, {0, 0, 0.02}, u, tilted, {}, {}, o, &f);
  EXPECT_TRUE(g.contacts_found);
  EXPECT_FALSE(g.force_closure);
  EXPECT_NEAR(g.worst_contact_angle_deg, 30.0, 1e-6);
  // Closing along the 120 mm edge: the object is wider than the 110 mm opening.
  g = EvaluateGrasp(caster, centre, Eigen::Vector3d::UnitY(), Eigen::Vector3d::UnitX(), {}, {}, o, &f);
  EXPECT_FALSE(g.width_ok);
  EXPECT_FALSE(g.passed);
}

TEST(NgaGrasp, FrameIsRightHandedAndGoesToTheRobot) {
  NgaOptions o = Gripper110();
  Eigen::Isometry3d robot_from_table = Eigen::Isometry3d::Identity();
  robot_from_table.rotate(Eigen::AngleAxisd(std::numbers::pi / 2, Eigen::Vector3d::UnitZ()));
  robot_from_table.pretranslate(Eigen::Vector3d(0.5, -0.1, 0.2));
  o.robot_from_table = robot_from_table.matrix();
  const NgaResult r = NgaPlanner(o).Plan(shapes::Box(0.12, 0.06, 0.04));
  ASSERT_FALSE(r.axes.empty());
  for (const auto& a : r.axes) {
    const Eigen::Matrix3d R = a.table.orientation.toRotationMatrix();
    EXPECT_LT((R.col(0) - a.table.approach).norm(), 1e-9);
    EXPECT_LT((R.col(1) - a.table.binormal).norm(), 1e-9);
    EXPECT_LT((R.col(2) - a.table.axis).norm(), 1e-9);
    EXPECT_NEAR(R.determinant(), 1.0, 1e-9);
    EXPECT_NEAR(a.table.approach.dot(a.table.axis), 0.0, 1e-9);
    EXPECT_LT((a.robot.position - robot_from_table * a.table.position).norm(), 1e-12);
    EXPECT_LT((a.robot.approach - robot_from_table.linear() * a.table.approach).norm(), 1e-12);
    const Eigen::Matrix3d Rr = a.robot.orientation.toRotationMatrix();
    EXPECT_LT((Rr - robot_from_table.linear() * R).norm(), 1e-9);
  }
  NgaOptions bad;
  bad.robot_from_table(0, 0) = 2;  // not a rotation
  EXPECT_THROW(bad.Check(), NgaInputError);
}

// ---- the targets (110 mm gripper) -----------------------------------------------------------

TEST(NgaTargets, BoxTopAxisRunsAlongThe120mmEdge) {
  const NgaResult r = NgaPlanner(Gripper110()).Plan(shapes::Box(0.12, 0.06, 0.04));
  ASSERT_FALSE(r.axes.empty()) << Describe(r);
  const NgaAxis& a = r.axes[0];
  EXPECT_LT(LineAngleDeg(a.direction, Eigen::Vector3d::UnitX()), 2.0) << Describe(r);
  EXPECT_FALSE(a.ill_defined);
  EXPECT_GT(a.eigen_gap, 0.5);
  EXPECT_LT(LineDistance(Eigen::Vector3d(0, 0, 0.02), a.point, a.direction), 0.002);
  EXPECT_NEAR(a.segment.length(), 0.12, 1e-3);  // confined to the box
  // The grasp: across the 60 mm (closing on the top and bottom would put a finger in the plate).
  EXPECT_TRUE(a.checks.passed);
  EXPECT_NEAR(a.checks.width_m, 0.06, 1e-3);
  EXPECT_LT(LineAngleDeg(a.table.binormal, Eigen::Vector3d::UnitY()), 1.0);
  EXPECT_LT(a.table.approach.z(), -0.99);  // from above
}

TEST(NgaTargets, CylinderAxisIsItsRevolutionAxis) {
  const NgaOptions o = Gripper110();
  const double r = 0.035, h = 0.15;
  // Standing, and lying on the plate along a direction 30 deg from x, off the turntable's axis.
  Eigen::Isometry3d lying = Eigen::Isometry3d::Identity();
  lying.rotate(Eigen::AngleAxisd(30 * kDeg, Eigen::Vector3d::UnitZ()));
  lying.rotate(Eigen::AngleAxisd(std::numbers::pi / 2, Eigen::Vector3d::UnitY()));
  lying.pretranslate(Eigen::Vector3d(0.03, -0.02, r));
  lying.translate(Eigen::Vector3d(0, 0, -h / 2));  // centre the cylinder before rotating
  struct Case {
    const char* name;
    Eigen::Isometry3d pose;
  };
  for (const Case& c : {Case{"standing", Eigen::Isometry3d::Identity()}, Case{"lying", lying}}) {
    SCOPED_TRACE(c.name);
    TriangleMesh m = shapes::Cylinder(r, h);
    Transform(m, Eigen::Affine3d(c.pose.matrix()));
    const Eigen::Vector3d axis_dir = c.pose.linear() * Eigen::Vector3d::UnitZ();
    const Eigen::Vector3d axis_point = c.pose * Eigen::Vector3d(0, 0, h / 2);
    const NgaResult res = NgaPlanner(o).Plan(m);
    ASSERT_FALSE(res.axes.empty()) << Describe(res);
    const NgaAxis& a = res.axes[0];
    EXPECT_LT(LineAngleDeg(a.direction, axis_dir), 2.0) << Describe(res);
    EXPECT_LT(LineDistance(a.point, axis_point, axis_dir), 0.002) << Describe(res);
    EXPECT_LT(LineDistance(a.segment.a, axis_point, axis_dir), 0.002);
    EXPECT_NEAR(a.segment.length(), h, 1e-3);  // from cap to cap
    EXPECT_FALSE(a.ill_defined);
    EXPECT_TRUE(a.checks.force_closure);
    EXPECT_NEAR(a.checks.width_m, 2 * r, 1e-3);
  }
}

TEST(NgaTargets, SphereIsFlaggedIllDefined) {
  const NgaResult r = NgaPlanner(Gripper110()).Plan(shapes::Sphere(0.04, 4));
  ASSERT_FALSE(r.axes.empty()) << Describe(r);
  ASSERT_FALSE(r.iterations.empty());
  EXPECT_TRUE(r.iterations[0].solution.ill_defined);
  EXPECT_LT(r.iterations[0].solution.eigen_gap, 0.1);
  for (const auto& a : r.axes) {
    EXPECT_TRUE(a.ill_defined) << Describe(r);
    ASSERT_FALSE(a.warnings.empty());
    EXPECT_NE(a.warnings[0].find("ill-defined"), std::string::npos);
  }
  bool warned = false;
  for (const auto& w : r.warnings) warned = warned || w.find("ill-defined") != std::string::npos;
  EXPECT_TRUE(warned);
}

TEST(NgaTargets, FlatPlateIsFlaggedIllDefined) {
  // 100 x 100 x 5 mm: every direction in the plate's plane fits.
  const NgaResult r = NgaPlanner(Gripper110()).Plan(shapes::Box(0.1, 0.1, 0.005));
  ASSERT_FALSE(r.axes.empty()) << Describe(r);
  const CriterionSolution& first = r.iterations[0].solution;
  EXPECT_TRUE(first.ill_defined);
  EXPECT_LT(first.eigen_gap, 0.01);
  EXPECT_LT(LineAngleDeg(first.free_plane_normal, Eigen::Vector3d::UnitZ()), 1.0);
  for (const auto& a : r.axes) {
    EXPECT_TRUE(a.ill_defined) << Describe(r);
    EXPECT_LT(std::abs(a.direction.z()), 0.05);  // in the plate's plane
  }
  // 150 x 150 x 5 mm: the edges are beyond the opening, only the top/bottom couples remain.
  const NgaResult big = NgaPlanner(Gripper110()).Plan(shapes::Box(0.15, 0.15, 0.005));
  ASSERT_FALSE(big.axes.empty());
  EXPECT_TRUE(big.axes[0].ill_defined);
  EXPECT_NEAR(big.iterations[0].solution.eigen_gap, 0.0, 1e-9);
}

TEST(NgaTargets, MugFirstAxisIsVertical) {
  const NgaResult r = NgaPlanner(Gripper110()).Plan(shapes::Mug(0.04, 0.1));
  ASSERT_FALSE(r.axes.empty()) << Describe(r);
  const NgaAxis& a = r.axes[0];
  // The handle's couples tilt the minimum by about 3 deg in the handle's plane (xz).
  EXPECT_LT(LineAngleDeg(a.direction, Eigen::Vector3d::UnitZ()), 5.0) << Describe(r);
  EXPECT_LT(std::abs(a.direction.y()), std::sin(1.0 * kDeg)) << Describe(r);
  EXPECT_LT(LineDistance(Eigen::Vector3d(0, 0, 0.05), a.point, a.direction), 0.003) << Describe(r);
  EXPECT_NEAR(a.segment.length(), 0.1, 2e-3);
  EXPECT_TRUE(a.checks.passed);
}

// ---- the planner as a whole -------------------------------------------------------------------

TEST(NgaPlanner, IsDeterministic) {
  const TriangleMesh m = shapes::Mug();
  const NgaPlanner p(Gripper110());
  const NgaResult a = p.Plan(m), b = p.Plan(m);
  ASSERT_EQ(a.axes.size(), b.axes.size());
  for (std::size_t k = 0; k < a.axes.size(); ++k) {
    EXPECT_EQ(a.axes[k].direction, b.axes[k].direction);
    EXPECT_EQ(a.axes[k].point, b.axes[k].point);
    EXPECT_EQ(a.axes[k].couples, b.axes[k].couples);
  }
}

TEST(NgaPlanner, HonoursThePanelSizeAndRanksByScore) {
  NgaOptions o = Gripper110();
  o.axes = 2;
  const NgaResult r = NgaPlanner(o).Plan(shapes::Mug());
  EXPECT_LE(r.axes.size(), 2u);
  o.axes = 6;
  const NgaResult full = NgaPlanner(o).Plan(shapes::Mug());
  for (std::size_t k = 0; k < full.axes.size(); ++k) {
    EXPECT_EQ(full.axes[k].rank, static_cast<int>(k) + 1);
    auto key = [](const NgaAxis& a) { return a.score_m2 * a.rank_weight; };
    if (k > 0) {
      EXPECT_LE(key(full.axes[k]), key(full.axes[k - 1]));
    }
    for (int c : full.axes[k].couples) EXPECT_LT(c, static_cast<int>(full.couples.size()));
  }
  EXPECT_LE(full.iterations.size(), static_cast<std::size_t>(4 * o.axes));
}

TEST(NgaRanking, TheRankWeightRampsAcrossTheIllDefinedThreshold) {
  EXPECT_DOUBLE_EQ(DefinitenessRamp(0.04, 0.1, 0.5), 0.0);
  EXPECT_DOUBLE_EQ(DefinitenessRamp(0.05, 0.1, 0.5), 0.0);
  EXPECT_NEAR(DefinitenessRamp(0.1, 0.1, 0.5), 0.5, 1e-12);
  EXPECT_DOUBLE_EQ(DefinitenessRamp(0.15, 0.1, 0.5), 1.0);
  EXPECT_DOUBLE_EQ(DefinitenessRamp(0.3, 0.1, 0.5), 1.0);
  // ramp 0: the step at the threshold (the rule before the ramp).
  EXPECT_DOUBLE_EQ(DefinitenessRamp(0.0999, 0.1, 0.0), 0.0);
  EXPECT_DOUBLE_EQ(DefinitenessRamp(0.1, 0.1, 0.0), 1.0);
  NgaOptions bad;
  bad.ill_defined_ramp = 1.5;
  EXPECT_THROW(bad.Check(), std::invalid_argument);
}

// A square bar 60 x 60 x h mm (one tessellation stretched along z), swept in 0.5 mm steps across the
// height where the bar axis's eigen-gap crosses ill_defined_gap (0.1). The rank weight must follow
// the gap continuously: between two bars it moves by at most the ramp's slope times the gap's move,
// (1 - ill_defined_rank_factor) / (2 ramp ill_defined_gap) = 5 per unit of gap. (The gap itself moves
// by up to ~0.06 between bars 0.5 mm apart: the couples come from patches of a fixed size, so the
// criterion changes in steps with the geometry; printed, docs/nga.md "Where the order jumps".) With
// the ramp off the same sweep shows the factor's step (the test can see one).
TEST(NgaRanking, TheRankWeightFollowsTheEigenGapContinuously) {
  struct Step {
    double gap, key, weight;
    bool ill;
  };
  const auto sweep = [](double ramp) {
    NgaOptions o = Gripper110();
    o.ill_defined_ramp = ramp;
    std::vector<Step> steps;
    const TriangleMesh base = shapes::Box(0.06, 0.06, 0.06);
    for (double h = 0.0620; h <= 0.0760 + 1e-9; h += 0.0005) {
      TriangleMesh bar = base;
      for (Eigen::Vector3d& v : bar.vertices) v.z() *= h / 0.06;
      const NgaResult r = NgaPlanner(o).Plan(bar);
      const auto it = std::find_if(r.axes.begin(), r.axes.end(), [](const NgaAxis& a) { return std::abs(a.direction.z()) > 0.99; });
      if (it == r.axes.end()) {
        ADD_FAILURE() << "no axis along the bar at h " << h;
        continue;
      }
      steps.push_back({it->eigen_gap, it->score_m2 * it->rank_weight, it->rank_weight, it->ill_defined});
      EXPECT_GE(it->rank_weight, o.ill_defined_rank_factor - 1e-12);
      EXPECT_LE(it->rank_weight, 1.0 + 1e-12);
      // The flag keeps the plain threshold (no free plane here: the two large eigenvalues are equal).
      EXPECT_EQ(it->ill_defined, it->eigen_gap < o.ill_defined_gap) << "h " << h;
    }
    return steps;
  };
  const NgaOptions d;
  const double slope = (1 - d.ill_defined_rank_factor) / (2 * d.ill_defined_ramp * d.ill_defined_gap);
  // Largest |weight change| - slope * |gap change| over neighbouring bars (<= 0: within the bound).
  const auto excess = [&](const std::vector<Step>& s) {
    double worst = -1;
    for (std::size_t k = 1; k < s.size(); ++k)
      worst = std::max(worst, std::abs(s[k].weight - s[k - 1].weight) - slope * std::abs(s[k].gap - s[k - 1].gap));
    return worst;
  };
  const auto key_jump = [](const std::vector<Step>& s) {
    double worst = 0, gap_move = 0;
    for (std::size_t k = 1; k < s.size(); ++k) {
      worst = std::max(worst, std::abs(s[k].key - s[k - 1].key) / std::max(s[k].key, s[k - 1].key));
      gap_move = std::max(gap_move, std::abs(s[k].gap - s[k - 1].gap));
    }
    std::printf("  largest relative change of the bar axis's rank key between neighbouring bars %.3f "
                "(the eigen-gap moves by up to %.3f)\n", worst, gap_move);
    return worst;
  };
  const auto ramped = sweep(d.ill_defined_ramp), stepped = sweep(0.0);
  ASSERT_GE(ramped.size(), 20u);
  // The sweep crosses the threshold: flagged at the start, clear at the end.
  EXPECT_TRUE(ramped.front().ill);
  EXPECT_FALSE(ramped.back().ill);
  EXPECT_LE(excess(ramped), 1e-9);
  EXPECT_GT(excess(stepped), 0.2);
  std::printf("ramp %.2f:\n", d.ill_defined_ramp);
  const double kr = key_jump(ramped);
  std::printf("step (ramp 0):\n");
  const double ks = key_jump(stepped);
  EXPECT_LT(kr, ks);
}

TEST(NgaPlanner, TooLargeForTheGripperGivesNoAxesAndSaysWhy) {
  const NgaResult r = NgaPlanner(Gripper110()).Plan(shapes::Box(0.3, 0.3, 0.3));
  EXPECT_TRUE(r.couples.empty());
  EXPECT_TRUE(r.axes.empty());
  ASSERT_FALSE(r.warnings.empty());
  EXPECT_NE(r.warnings.back().find("maximum opening"), std::string::npos);
}

TEST(NgaPlanner, TerminatesWithAZeroReducingCoefficient) {
  NgaOptions o = Gripper110();
  o.reducing_coefficient = 0;
  const NgaResult r = NgaPlanner(o).Plan(shapes::Box(0.12, 0.06, 0.04));
  ASSERT_FALSE(r.axes.empty());
  EXPECT_LE(r.iterations.size(), 4u * 6u);
}

TEST(NgaOptions, RejectBadValuesNamingTheField) {
  auto err = [](auto set) {
    NgaOptions o;
    set(o);
    try {
      o.Check();
    } catch (const NgaInputError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(err([](NgaOptions& o) { o.parallelism_deg = 95; }).find("parallelism_deg"), std::string::npos);
  EXPECT_NE(err([](NgaOptions& o) { o.pad_area_m2 = 0; }).find("pad_area_m2"), std::string::npos);
  EXPECT_NE(err([](NgaOptions& o) { o.cluster_radius_m = -1; }).find("cluster_radius_m"), std::string::npos);
  EXPECT_NE(err([](NgaOptions& o) { o.closing_samples = 0; }).find("closing_samples"), std::string::npos);
  EXPECT_NE(err([](NgaOptions& o) { o.max_facing_deg = 90; }).find("max_facing_deg"), std::string::npos);
  EXPECT_NE(err([](NgaOptions& o) { o.friction = std::nan(""); }).find("friction"), std::string::npos);
  EXPECT_EQ(err([](NgaOptions&) {}), "");
  NgaOptions o;
  EXPECT_NEAR(o.MaxFacingRad(), std::atan(0.5), 1e-15);
  o.max_facing_deg = 20;
  EXPECT_NEAR(o.MaxFacingRad(), 20 * kDeg, 1e-15);
}

// ---- axes.json ------------------------------------------------------------------------------

// A small JSON Schema validator for what docs/axes.schema.json uses: type, const, enum, required,
// properties, additionalProperties: false, items, minItems, maxItems, minimum, maximum,
// exclusiveMinimum, exclusiveMaximum, $ref to #/$defs/...
void Validate(const nlohmann::json& v, const nlohmann::json& schema, const nlohmann::json& root,
              const std::string& where, std::vector<std::string>& errors) {
  if (schema.contains("$ref")) {
    const std::string ref = schema["$ref"];
    const std::string prefix = "#/$defs/";
    if (ref.rfind(prefix, 0) != 0) {
      errors.push_back(where + ": unsupported $ref " + ref);
      return;
    }
    Validate(v, root["$defs"][ref.substr(prefix.size())], root, where, errors);
  }
  if (schema.contains("type")) {
    const std::string t = schema["type"];
    const bool ok = (t == "object" && v.is_object()) || (t == "array" && v.is_array()) ||
                    (t == "string" && v.is_string()) || (t == "boolean" && v.is_boolean()) ||
                    (t == "number" && v.is_number()) ||
                    (t == "integer" && (v.is_number_integer() || (v.is_number() && std::floor(v.get<double>()) == v.get<double>())));
    if (!ok) {
      errors.push_back(where + ": expected " + t + ", got " + v.dump().substr(0, 60));
      return;
    }
  }
  if (schema.contains("const") && v != schema["const"]) errors.push_back(where + ": expected " + schema["const"].dump());
  if (schema.contains("enum") && std::find(schema["enum"].begin(), schema["enum"].end(), v) == schema["enum"].end())
    errors.push_back(where + ": " + v.dump() + " not in enum");
  if (v.is_number()) {
    const double x = v.get<double>();
    if (schema.contains("minimum") && x < schema["minimum"].get<double>()) errors.push_back(where + ": below minimum");
    if (schema.contains("maximum") && x > schema["maximum"].get<double>()) errors.push_back(where + ": above maximum");
    if (schema.contains("exclusiveMinimum") && x <= schema["exclusiveMinimum"].get<double>())
      errors.push_back(where + ": not above exclusiveMinimum");
    if (schema.contains("exclusiveMaximum") && x >= schema["exclusiveMaximum"].get<double>())
      errors.push_back(where + ": not below exclusiveMaximum");
  }
  if (v.is_object()) {
    if (schema.contains("required"))
      for (const auto& k : schema["required"])
        if (!v.contains(k.get<std::string>())) errors.push_back(where + ": missing " + k.get<std::string>());
    const bool closed = schema.contains("additionalProperties") && schema["additionalProperties"] == false;
    for (auto it = v.begin(); it != v.end(); ++it) {
      if (schema.contains("properties") && schema["properties"].contains(it.key()))
        Validate(it.value(), schema["properties"][it.key()], root, where + "." + it.key(), errors);
      else if (closed)
        errors.push_back(where + ": unexpected property " + it.key());
    }
  }
  if (v.is_array()) {
    if (schema.contains("minItems") && v.size() < schema["minItems"].get<std::size_t>()) errors.push_back(where + ": too few items");
    if (schema.contains("maxItems") && v.size() > schema["maxItems"].get<std::size_t>()) errors.push_back(where + ": too many items");
    if (schema.contains("items"))
      for (std::size_t i = 0; i < v.size(); ++i)
        Validate(v[i], schema["items"], root, where + "[" + std::to_string(i) + "]", errors);
  }
}

nlohmann::json LoadSchema() {
  const auto path = test::DataDir() / ".." / ".." / "docs" / "axes.schema.json";
  std::ifstream f(path);
  EXPECT_TRUE(f.good()) << path;
  return nlohmann::json::parse(f);
}

TEST(NgaJson, AxesFileMatchesItsSchema) {
  const nlohmann::json schema = LoadSchema();
  NgaOptions o = Gripper110();
  AxesJsonContext ctx{"ngarig test", "mug.ply", "", "mm"};
  for (const TriangleMesh& m : {shapes::Mug(), shapes::Sphere(0.04, 3), shapes::Box(0.3, 0.3, 0.3)}) {
    const NgaResult r = NgaPlanner(o).Plan(m);
    const nlohmann::json j = nlohmann::json::parse(AxesToJson(r, o, ctx));
    std::vector<std::string> errors;
    Validate(j, schema, schema, "$", errors);
    std::string all;
    for (const auto& e : errors) all += e + "\n";
    EXPECT_TRUE(errors.empty()) << all;
    EXPECT_EQ(j["format"], "ngarig-axes");
    EXPECT_EQ(j["version"], 1);
    EXPECT_EQ(j["axes"].size(), r.axes.size());
    EXPECT_EQ(j["options"]["max_opening_m"], 0.11);
    EXPECT_EQ(j["source"]["mesh_unit"], "mm");
    for (std::size_t k = 0; k < r.axes.size(); ++k) {
      EXPECT_EQ(j["axes"][k]["rank"], r.axes[k].rank);
      EXPECT_EQ(j["axes"][k]["couples"]["count"], r.axes[k].couples.size());
      EXPECT_EQ(j["axes"][k]["couples"]["ids"].size(), std::min<std::size_t>(r.axes[k].couples.size(), 256));
      EXPECT_EQ(j["axes"][k]["couples"]["listed"], j["axes"][k]["couples"]["ids"].size());
      EXPECT_NEAR(j["axes"][k]["direction"][2].get<double>(), r.axes[k].direction.z(), 1e-9);
    }
  }
  // The validator itself rejects what it should.
  std::vector<std::string> errors;
  Validate(nlohmann::json{{"format", "other"}}, schema, schema, "$", errors);
  EXPECT_FALSE(errors.empty());
}

TEST(NgaJson, WritesTheFile) {
  test::TempDir dir;
  const NgaOptions o = Gripper110();
  const NgaResult r = NgaPlanner(o).Plan(shapes::Box(0.12, 0.06, 0.04));
  const auto path = dir / "out" / "axes.json";
  WriteAxesJson(path, r, o, {});
  std::ifstream f(path);
  const auto j = nlohmann::json::parse(f);
  EXPECT_EQ(j["axes"].size(), r.axes.size());
  EXPECT_THROW(WriteAxesJson(dir.path() / "out" / "axes.json" / "x", r, o, {}), std::exception);
}

// ---- pictures -------------------------------------------------------------------------------

TEST(NgaRender, DrawsTheMeshAndEachAxisInItsRankColour) {
  const TriangleMesh m = shapes::Mug();
  const NgaResult r = NgaPlanner(Gripper110()).Plan(m);
  ASSERT_GE(r.axes.size(), 2u);
  NgaRenderOptions o;
  o.title = "mug";
  const BgrImage img = RenderAxes(m, r, o);
  EXPECT_EQ(img.width, 3 * o.view_width_px);
  ASSERT_EQ(img.data.size(), static_cast<std::size_t>(img.width) * img.height * 3);
  for (int rank = 1; rank <= 2; ++rank) {
    uint8_t c[3];
    RankColor(rank, c);
    int count[3] = {0, 0, 0};  // per view
    const int title = 26;
    for (int y = title; y < title + o.view_height_px; ++y)
      for (int x = 0; x < img.width; ++x) {
        const uint8_t* p = &img.data[(static_cast<std::size_t>(y) * img.width + x) * 3];
        if (p[0] == c[0] && p[1] == c[1] && p[2] == c[2]) ++count[x / o.view_width_px];
      }
    for (int v = 0; v < 3; ++v) EXPECT_GT(count[v], 10) << "rank " << rank << " view " << v;
  }
  // Shaded mesh pixels: greys brighter than the background.
  int lit = 0;
  for (std::size_t i = 0; i + 2 < img.data.size(); i += 3) lit += img.data[i + 1] > 120 && img.data[i + 2] > 110;
  EXPECT_GT(lit, 5000);
  test::TempDir dir;
  RenderAxesPng(m, r, dir / "mug.png", o);
  EXPECT_GT(std::filesystem::file_size(dir / "mug.png"), 1000u);
}

}  // namespace
}  // namespace ngarig::planner
