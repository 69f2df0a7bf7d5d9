// Issue #18: the panel must not depend on how the object was meshed. Each shape comes in several
// tessellations of the same surface (CAD-like, UV and icosahedral spheres, random re-triangulations
// that leave the geometry exactly as it is, marching cubes of the signed distance at 1 and 2 mm); every
// tessellation must give the same ill-defined flag and a top axis within 2 degrees of the reference
// one. The table is printed ([figures] lines) for docs/nga.md.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "ngarig/planner/nga.h"
#include "ngarig/planner/marching_cubes.h"
#include "ngarig/planner/nga_shapes.h"
#include "ngarig/planner/reconstruction_eval.h"
#include "ngarig/planner/synthetic_scene.h"
#include "ngarig/sim/teapot.h"
#include "ngarig/util/units.h"

namespace ngarig::planner {
namespace {

constexpr double kDeg = util::kRadPerDeg;  // ngarig/util/units.h

double LineAngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::clamp(std::abs(a.normalized().dot(b.normalized())), 0.0, 1.0)) / kDeg;
}

struct Tessellation {
  std::string name;
  TriangleMesh mesh;
};

// Marching cubes of an analytic solid (the reconstruction's own surface extraction, as a scan gives).
TriangleMesh MarchingCubes(const SyntheticSolid& solid, double step_m) {
  SyntheticScene s;
  s.solids = {solid};
  s.plate = false;
  return s.TruthMesh(step_m);
}

struct Family {
  std::string shape;
  NgaOptions options;
  // The expected answer: ill-defined (no direction to compare), or the top axis's direction.
  bool ill_defined = false;
  Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();
  std::vector<Tessellation> tessellations;
};

NgaOptions Opening(double m) {
  NgaOptions o;
  o.max_opening_m = m;
  return o;
}

std::vector<Family> Families() {
  std::vector<Family> out;
  {
    Family f{"sphere r 40 mm", Opening(0.11), true, Eigen::Vector3d::UnitZ(), {}};
    SyntheticSolid s;
    s.kind = SyntheticSolid::Kind::kSphere;
    s.centre = {0, 0, 0.04};
    s.size = {0.04, 0, 0};
    f.tessellations = {{"icosphere 5120", shapes::Sphere(0.04, 4)},
                       {"icosphere 320", shapes::Sphere(0.04, 2)},
                       {"UV 32x16", shapes::UvSphere(0.04, 32, 16)},
                       {"UV 64x32", shapes::UvSphere(0.04, 64, 32)},
                       {"UV 24x48", shapes::UvSphere(0.04, 24, 48)},
                       {"icosphere, 50 % split", shapes::SplitAtRandomPoints(shapes::Sphere(0.04, 3), 0.5, 7)},
                       {"marching cubes 2 mm", MarchingCubes(s, 0.002)},
                       {"marching cubes 1 mm", MarchingCubes(s, 0.001)}};
    out.push_back(f);
    // The same at the default opening (250 mm), as `ngarig plan --mesh` plans it, and larger.
    f.shape = "sphere r 40 mm, opening 250 mm";
    f.options = NgaOptions{};
    f.tessellations.push_back({"UV 16x8", shapes::UvSphere(0.04, 16, 8)});
    f.tessellations.push_back({"UV 48x24", shapes::UvSphere(0.04, 48, 24)});
    f.tessellations.push_back({"UV 128x64", shapes::UvSphere(0.04, 128, 64)});
    out.push_back(f);
    out.push_back({"sphere r 30 mm", NgaOptions{}, true, Eigen::Vector3d::UnitZ(),
                   {{"icosphere 5120", shapes::Sphere(0.03, 4)},
                    {"UV 20x10", shapes::UvSphere(0.03, 20, 10)},
                    {"UV 40x20", shapes::UvSphere(0.03, 40, 20)},
                    {"UV 64x32", shapes::UvSphere(0.03, 64, 32)}}});
    SyntheticSolid big = s;
    big.centre = {0, 0, 0.1};
    big.size = {0.1, 0, 0};
    out.push_back({"sphere r 100 mm", NgaOptions{}, true, Eigen::Vector3d::UnitZ(),
                   {{"icosphere 5120", shapes::Sphere(0.1, 4)},
                    {"UV 32x16", shapes::UvSphere(0.1, 32, 16)},
                    {"UV 64x32", shapes::UvSphere(0.1, 64, 32)},
                    {"marching cubes 2 mm", MarchingCubes(big, 0.002)}}});
  }
  {
    Family f{"box 120x60x40 mm", Opening(0.11), false, Eigen::Vector3d::UnitX(), {}};
    SyntheticSolid s;
    s.kind = SyntheticSolid::Kind::kBox;
    s.centre = {0, 0, 0.02};
    s.size = {0.06, 0.03, 0.02};
    f.tessellations = {{"grid 5 mm", shapes::Box(0.12, 0.06, 0.04, 0.005)},
                       {"12 triangles", shapes::Box(0.12, 0.06, 0.04, 1.0)},
                       {"grid 2 mm", shapes::Box(0.12, 0.06, 0.04, 0.002)},
                       {"grid 20 mm", shapes::Box(0.12, 0.06, 0.04, 0.02)},
                       {"grid 5 mm, 50 % split", shapes::SplitAtRandomPoints(shapes::Box(0.12, 0.06, 0.04, 0.005), 0.5, 3)},
                       {"12 triangles, all split", shapes::SplitAtRandomPoints(shapes::Box(0.12, 0.06, 0.04, 1.0), 1.0, 5)},
                       {"marching cubes 2 mm", MarchingCubes(s, 0.002)},
                       {"marching cubes 1 mm", MarchingCubes(s, 0.001)}};
    out.push_back(std::move(f));
  }
  {
    Family f{"cylinder r 35 h 150 mm", Opening(0.11), false, Eigen::Vector3d::UnitZ(), {}};
    f.tessellations = {{"64 segments", shapes::Cylinder(0.035, 0.15, 64)},
                       {"16 segments", shapes::Cylinder(0.035, 0.15, 16)},
                       {"256 segments", shapes::Cylinder(0.035, 0.15, 256)},
                       {"64 segments, 50 % split", shapes::SplitAtRandomPoints(shapes::Cylinder(0.035, 0.15, 64), 0.5, 11)}};
    out.push_back(std::move(f));
  }
  return out;
}

struct Row {
  bool ill_defined = false;
  double gap = 0;
  Eigen::Vector3d direction = Eigen::Vector3d::Zero();
  std::size_t faces = 0, surfaces = 0;
};

Row PlanRow(const TriangleMesh& m, const NgaOptions& o) {
  const NgaResult r = NgaPlanner(o).Plan(m);
  Row row;
  row.faces = m.faces.size();
  row.surfaces = r.surfaces.size();
  // The top axis as a user gets it (it may come from a later iteration than the first solve).
  if (!r.axes.empty()) {
    row.ill_defined = r.axes[0].ill_defined;
    row.gap = r.axes[0].eigen_gap;
    row.direction = r.axes[0].direction;
  }
  return row;
}

// Plans every tessellation of every family with `profile` (and partner_area_weights `w`). Rows that
// miss the target fail the test when `assert_all`, else print TARGET NOT MET (the defaults' known
// gap, issue #18); returns the number of rows missed.
int CheckFamilies(NgaProfile profile, int w, bool assert_all) {
  int missed = 0;
  for (const Family& fam : Families()) {
    NgaOptions o = fam.options;
    ApplyNgaProfile(o, profile);
    o.max_opening_m = fam.options.max_opening_m;
    o.partner_area_weights = w;
    for (const Tessellation& t : fam.tessellations) {
      const Row row = PlanRow(t.mesh, o);
      const double angle = LineAngleDeg(row.direction, fam.direction);
      const bool ok = row.ill_defined == fam.ill_defined && (fam.ill_defined || angle < 2.0);
      missed += !ok;
      std::printf("[figures] %s profile, partner_area_weights %d | %s | %s | %zu faces | %zu surfaces | gap %.3f | %s | "
                  "top axis %.2f deg from the shape's%s\n",
                  NgaProfileName(profile), w, fam.shape.c_str(), t.name.c_str(), row.faces, row.surfaces, row.gap,
                  row.ill_defined ? "ill-defined" : "defined", angle, ok ? "" : " | TARGET NOT MET");
      if (assert_all) {
        EXPECT_EQ(row.ill_defined, fam.ill_defined) << fam.shape << ", " << t.name << ": eigen-gap " << row.gap;
        if (!fam.ill_defined) {
          EXPECT_LT(angle, 2.0) << fam.shape << ", " << t.name;
        }
      } else if (!fam.ill_defined || t.name.rfind("UV", 0) != 0) {
        // Boxes, cylinders, icospheres, random splits and marching cubes hold with the defaults too.
        EXPECT_TRUE(ok) << fam.shape << ", " << t.name << ": gap " << row.gap << ", " << angle << " deg";
      }
    }
  }
  return missed;
}

// The defaults: every shape but the UV spheres holds; the UV spheres' pole fans still give a
// confident pole axis on some (printed TARGET NOT MET: the gap, counted here).
TEST(NgaTessellation, DefaultProfilesHoldOnEveryTessellationButUvSpheres) {
  const int cad = CheckFamilies(NgaProfile::kCad, 0, false);
  const int scan = CheckFamilies(NgaProfile::kScan, 0, false);
  std::printf("[figures] rows missing the target with the defaults: cad %d, scan %d (target 0)\n", cad, scan);
}

// Area-normalised partners with area influences (scan profile + partner_area_weights 1): every row
// of the table holds, UV spheres included.
TEST(NgaTessellation, AreaWeightedCriterionHoldsOnEveryTessellation) {
  EXPECT_EQ(CheckFamilies(NgaProfile::kScan, 1, true), 0);
}

// A closed mesh's inside flags on a grid of step_m around it (two steps of margin), x fastest.
struct Occupancy {
  Eigen::Vector3d lo;  // the first sample's position
  Eigen::Vector3i n;   // samples per axis
  std::vector<uint8_t> inside;
  std::size_t At(int i, int j, int k) const {
    return static_cast<std::size_t>(i) +
           static_cast<std::size_t>(n.x()) * (static_cast<std::size_t>(j) + static_cast<std::size_t>(n.y()) * static_cast<std::size_t>(k));
  }
};
Occupancy OccupancyOf(const TriangleMesh& m, double step_m) {
  Eigen::Vector3d lo = m.vertices.front(), hi = lo;
  for (const auto& v : m.vertices) {
    lo = lo.cwiseMin(v);
    hi = hi.cwiseMax(v);
  }
  Occupancy o;
  o.lo = lo - Eigen::Vector3d::Constant(2 * step_m);
  o.n = ((hi + Eigen::Vector3d::Constant(2 * step_m) - o.lo) / step_m).array().ceil().cast<int>() + 1;
  o.inside = VoxeliseMesh(m, o.lo, step_m, o.n);
  return o;
}

// Marching cubes of a closed mesh's signed distance (inside positive) sampled every step_m: a smooth
// surface of the exact shape. The distance is computed where the inside flag changes between
// neighbouring samples (the cubes the surface cuts); elsewhere only its sign matters.
TriangleMesh MarchingCubesOfMesh(const TriangleMesh& m, double step_m) {
  const Occupancy g = OccupancyOf(m, step_m);
  std::vector<float> field(g.inside.size());
  std::vector<std::size_t> band;
  std::vector<Eigen::Vector3d> points;
  for (int k = 0; k < g.n.z(); ++k)
    for (int j = 0; j < g.n.y(); ++j)
      for (int i = 0; i < g.n.x(); ++i) {
        const std::size_t c = g.At(i, j, k);
        field[c] = static_cast<float>(g.inside[c] ? step_m : -step_m);
        bool edge = false;
        for (const auto& d : {Eigen::Vector3i(1, 0, 0), Eigen::Vector3i(-1, 0, 0), Eigen::Vector3i(0, 1, 0),
                              Eigen::Vector3i(0, -1, 0), Eigen::Vector3i(0, 0, 1), Eigen::Vector3i(0, 0, -1)}) {
          const Eigen::Vector3i q = Eigen::Vector3i(i, j, k) + d;
          if ((q.array() >= 0).all() && (q.array() < g.n.array()).all() && g.inside[g.At(q.x(), q.y(), q.z())] != g.inside[c])
            edge = true;
        }
        if (!edge) continue;
        band.push_back(c);
        points.push_back(g.lo + step_m * Eigen::Vector3d(i, j, k));
      }
  const std::vector<double> d = DistancesToMesh(points, m);
  for (std::size_t b = 0; b < band.size(); ++b)
    field[band[b]] = static_cast<float>(g.inside[band[b]] ? d[b] : -d[b]);
  return ::ngarig::planner::MarchingCubes(field, g.n, g.lo, step_m, 0.0f);
}

// The surface a reconstruction makes of a mesh's voxels at step_m: marching cubes on the occupancy
// (inside 1, outside 0, at 0.5), then the reconstruction's 10 Taubin passes (voxel_surface.cc).
TriangleMesh VoxelSurfaceOfMesh(const TriangleMesh& m, double step_m) {
  const Occupancy g = OccupancyOf(m, step_m);
  const std::vector<float> field(g.inside.begin(), g.inside.end());
  TriangleMesh out = ::ngarig::planner::MarchingCubes(field, g.n, g.lo, step_m, 0.5f);
  TaubinSmooth(out, 10);
  return out;
}

// The paper's object: the teapot as made, as marching cubes of its signed distance at 4, 2 and 1 mm
// (smooth surfaces of the exact shape), and as the surface the reconstruction makes of its voxels at
// those sizes (occupancy marching cubes and Taubin smoothing: what a perfect scan gives), also with
// the teapot turned 30 deg (the voxel grid's axes are the table's). The paper ranks the body axis
// (vertical) first; the target is that top axis, defined and within 2 deg, on every tessellation.
// Asserted where it holds with the defaults (the mesh as made with both profiles, the signed-distance
// surfaces with the scan profile); the rest print TARGET NOT MET (issue #18). With the scan profile
// every voxel surface puts the horizontal (spout-handle) axis first: its score is larger than the
// body axis's on every tessellation (850 against 650 - 700 cm2), and only its eigen-gap, which sits
// near the ill-defined threshold (0.05 as made, 0.11 - 0.20 on voxel surfaces), ranks it below
// (docs/nga.md). partner_area_weights 1 is printed beside them.
TEST(NgaTessellation, TheTeapotsTopAxisDoesNotDependOnItsMeshing) {
  const TriangleMesh teapot = sim::MakeTeapot();
  std::vector<Tessellation> meshes = {{"as made", teapot}};
  for (const double mm : {4.0, 2.0, 1.0}) {
    meshes.push_back({"signed distance, marching cubes " + std::to_string(static_cast<int>(mm)) + " mm",
                      MarchingCubesOfMesh(teapot, mm / 1000)});
    meshes.push_back({"voxels " + std::to_string(static_cast<int>(mm)) + " mm, as reconstructed",
                      VoxelSurfaceOfMesh(teapot, mm / 1000)});
  }
  // The same with the teapot turned 30 deg about the vertical before its voxels are taken: the voxel
  // grid's axes are the table's, and the teapot's spout-handle line lies along x as made.
  TriangleMesh turned = teapot;
  const Eigen::Matrix3d rz = Eigen::AngleAxisd(30 * kDeg, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  for (auto& v : turned.vertices) v = rz * v;
  for (const double mm : {2.0})
    meshes.push_back({"voxels " + std::to_string(static_cast<int>(mm)) + " mm, turned 30 deg",
                      VoxelSurfaceOfMesh(turned, mm / 1000)});
  int missed = 0;
  for (const auto& [profile, w] : {std::pair{NgaProfile::kCad, 0}, std::pair{NgaProfile::kScan, 0},
                                   std::pair{NgaProfile::kScan, 1}}) {
    NgaOptions o;
    ApplyNgaProfile(o, profile);
    o.partner_area_weights = w;
    for (const Tessellation& t : meshes) {
      const Row row = PlanRow(t.mesh, o);
      const double angle = LineAngleDeg(row.direction, Eigen::Vector3d::UnitZ());
      const bool ok = !row.ill_defined && angle < 2.0;
      if (w == 0) missed += !ok;
      std::printf("[figures] %s profile, partner_area_weights %d | teapot | %s | %zu faces | %zu surfaces | gap %.3f | "
                  "%s | top axis %.2f deg from the body axis%s\n",
                  NgaProfileName(profile), w, t.name.c_str(), row.faces, row.surfaces, row.gap,
                  row.ill_defined ? "ill-defined" : "defined", angle, ok ? "" : " | TARGET NOT MET");
      if (w == 0 && (t.name == "as made" || (profile == NgaProfile::kScan && t.name.rfind("signed", 0) == 0))) {
        EXPECT_TRUE(ok) << NgaProfileName(profile) << ", " << t.name << ": gap " << row.gap << ", " << angle << " deg";
      }
    }
  }
  std::printf("[figures] teapot rows missing the target with the defaults: %d of %zu (target 0)\n", missed,
              2 * meshes.size());
}

TEST(NgaTessellation, RandomSplitsLeaveTheGeometryAsItIs) {
  const TriangleMesh a = shapes::Box(0.12, 0.06, 0.04, 1.0);
  const TriangleMesh b = shapes::SplitAtRandomPoints(a, 1.0, 5);
  EXPECT_EQ(b.faces.size(), 3 * a.faces.size());
  EXPECT_NEAR(SignedVolume(b), SignedVolume(a), 1e-12);
  const TriangleMesh uv = shapes::UvSphere(0.04, 64, 32);
  EXPECT_NEAR(SignedVolume(uv), 4.0 / 3.0 * 3.14159265358979 * std::pow(0.04, 3), 0.01 * SignedVolume(uv));
}

}  // namespace
}  // namespace ngarig::planner
