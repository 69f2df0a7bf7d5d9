// The planner on real scanned objects: YCB meshes (closed OBJ, metres). Every top axis must pass the
// force-closure check at mu = 0.5. Reads tests/data/ycb (a stripped copy of one mesh, see its
// PROVENANCE.md) and, when present, ../shared/data/ycb (the five objects as packaged for pybullet);
// the part that needs ../shared/data skips with a message when it is absent.
#include <gtest/gtest.h>

#include <filesystem>
#include <iostream>

#include "ngarig/planner/mesh_io.h"
#include "ngarig/planner/nga.h"
#include "ngarig/test/support.h"

namespace ngarig::planner {
namespace {

// Loads an object and puts it on the plate (its lowest point at z = 0), centred on the turntable.
TriangleMesh OnThePlate(const std::filesystem::path& path) {
  TriangleMesh m = LoadMesh(path);
  const Eigen::AlignedBox3d box = BoundingBox(m);
  const Eigen::Vector3d shift(-box.center().x(), -box.center().y(), -box.min().z());
  for (auto& v : m.vertices) v += shift;
  return m;
}

void CheckTopAxis(const std::string& name, const std::filesystem::path& path) {
  SCOPED_TRACE(name);
  const TriangleMesh m = OnThePlate(path);
  NgaOptions o;  // mu = 0.5, 250 mm opening
  const NgaResult r = NgaPlanner(o).Plan(m);
  ASSERT_FALSE(r.axes.empty()) << name << ": no axes";
  const NgaAxis& a = r.axes[0];
  std::cout << "  " << name << ": " << m.faces.size() << " triangles, " << r.surfaces.size() << " surfaces, "
            << r.couples.size() << " couples, " << r.axes.size() << " axes in " << r.timings.total_ms
            << " ms; top axis dir " << a.direction.transpose() << " gap " << a.eigen_gap
            << (a.ill_defined ? " (ill-defined)" : "") << " width " << a.checks.width_m * 1000
            << " mm, worst contact angle " << a.checks.worst_contact_angle_deg << " deg, grasp "
            << (a.checks.passed ? "passes" : "fails") << "\n";
  EXPECT_TRUE(a.checks.contacts_found);
  EXPECT_TRUE(a.checks.force_closure) << "worst contact angle " << a.checks.worst_contact_angle_deg << " deg";
  EXPECT_LE(a.checks.worst_contact_angle_deg, a.checks.friction_cone_deg);
  EXPECT_TRUE(a.checks.width_ok);
  EXPECT_TRUE(a.checks.passed);
  EXPECT_TRUE(r.mesh.closed);
}

TEST(NgaYcb, ShippedMeshTopAxisIsForceClosure) {
  const auto dir = test::DataDir() / "ycb";
  ASSERT_TRUE(std::filesystem::exists(dir / "tomato_soup_can.obj")) << dir;
  CheckTopAxis("005_tomato_soup_can (tests/data)", dir / "tomato_soup_can.obj");
}

TEST(NgaYcb, SharedMeshesTopAxesAreForceClosure) {
  const auto dir = test::SharedDataDir() / "ycb";
  if (!std::filesystem::exists(dir))
    GTEST_SKIP() << "no YCB meshes at " << dir << " (optional shared data; set NGARIG_SHARED_DATA)";
  int n = 0;
  for (const char* obj : {"YcbBanana", "YcbCrackerBox", "YcbMustardBottle", "YcbPowerDrill", "YcbTomatoSoupCan"}) {
    const auto path = dir / obj / "textured_simple_reoriented.obj";
    if (!std::filesystem::exists(path)) continue;
    CheckTopAxis(obj, path);
    ++n;
  }
  if (n == 0) GTEST_SKIP() << "no YCB object found under " << dir;
}

}  // namespace
}  // namespace ngarig::planner
