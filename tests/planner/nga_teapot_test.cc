// The paper's object: the Utah teapot (sim/teapot.h: closed, body radius 11 cm, z up, base at z = 0,
// spout towards +x, handle towards -x) with the default 250 mm gripper. The paper's Fig. 13 panel:
// the body's revolution axis (vertical), the lid/base axis (horizontal, through the body, made by
// the couples between the cover and the base), one through the spout and one on the handle.
// Tolerances (docs/nga.md): directions within 3 deg (body) and 6 deg (lid/base: the spout and handle
// tilt the horizontal solve by about 4 deg), positions within 3 mm of the body's axis (body) and 10 mm
// (lid/base); the spout and handle axes are located by their grasp contacts, which must lie on that
// part (|x| beyond the body's 11 cm radius), and must pass the grasp checks.
#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <cmath>
#include <numbers>
#include <nlohmann/json.hpp>
#include <sstream>

#include "ngarig/planner/nga.h"
#include "ngarig/planner/nga_json.h"
#include "ngarig/planner/nga_render.h"
#include "ngarig/sim/teapot.h"
#include "ngarig/test/support.h"
#include "ngarig/util/units.h"

namespace ngarig::planner {
namespace {

constexpr double kDeg = util::kRadPerDeg;  // ngarig/util/units.h

double LineAngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::clamp(std::abs(a.normalized().dot(b.normalized())), 0.0, 1.0)) / kDeg;
}
// Distance between the axis line (g, u) and the turntable's axis (the z axis through the origin).
double DistanceToZAxis(const Eigen::Vector3d& g, const Eigen::Vector3d& u) {
  const Eigen::Vector3d n = u.cross(Eigen::Vector3d::UnitZ());
  if (n.norm() < 1e-9) return Eigen::Vector2d(g.x(), g.y()).norm();
  return std::abs(g.dot(n.normalized()));
}

std::string Describe(const NgaResult& r) {
  std::ostringstream s;
  for (const auto& a : r.axes)
    s << "  #" << a.rank << " dir " << a.direction.transpose() << " seg " << a.segment.a.transpose() << " -> "
      << a.segment.b.transpose() << " score " << a.score_m2 << (a.ill_defined ? " ill-defined" : "")
      << (a.checks.passed ? " ok" : " fails") << " contacts " << a.checks.contact_a.transpose() << " / "
      << a.checks.contact_b.transpose() << "\n";
  return s.str();
}

// Issue #18, determinism: the panel does not depend on the number of threads (the planner's parallel loops
// split the work into fixed ranges joined in order). The teapot with the scan profile (the most couples),
// planned on the machine's threads and with TBB held to one: the same axes.json panel, digit for digit.
TEST(NgaDeterminism, ThePanelDoesNotDependOnTheThreadCount) {
  const TriangleMesh mesh = sim::MakeTeapot();
  NgaOptions o;
  ApplyNgaProfile(o, NgaProfile::kScan);
  auto panel = [&] {
    const nlohmann::json j = nlohmann::json::parse(AxesToJson(NgaPlanner(o).Plan(mesh), o, {}));
    return j.at("axes").dump();
  };
  const std::string many = panel();
  std::string one;
  {
    tbb::global_control only(tbb::global_control::max_allowed_parallelism, 1);
    one = panel();
  }
  EXPECT_GT(many.size(), 100u);
  EXPECT_EQ(one, many);
}

class NgaTeapot : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    mesh_ = new TriangleMesh(sim::MakeTeapot());
    result_ = new NgaResult(NgaPlanner(NgaOptions{}).Plan(*mesh_));
  }
  static void TearDownTestSuite() {
    delete result_;
    delete mesh_;
  }
  static TriangleMesh* mesh_;
  static NgaResult* result_;
};
TriangleMesh* NgaTeapot::mesh_ = nullptr;
NgaResult* NgaTeapot::result_ = nullptr;

TEST_F(NgaTeapot, PanelStartsWithTheBodysRevolutionAxis) {
  const NgaResult& r = *result_;
  ASSERT_FALSE(r.axes.empty());
  const NgaAxis& a = r.axes[0];
  EXPECT_LT(LineAngleDeg(a.direction, Eigen::Vector3d::UnitZ()), 3.0) << Describe(r);
  EXPECT_LT(DistanceToZAxis(a.point, a.direction), 0.003) << Describe(r);
  EXPECT_FALSE(a.ill_defined);
  // Confined from the base to the lid's knob.
  EXPECT_LT(std::min(a.segment.a.z(), a.segment.b.z()), 0.005);
  EXPECT_GT(std::max(a.segment.a.z(), a.segment.b.z()), 0.16);
  EXPECT_TRUE(a.checks.passed);
  EXPECT_LT(a.checks.width_m, 0.25);
}

TEST_F(NgaTeapot, PanelHasTheLidBaseAxis) {
  const NgaResult& r = *result_;
  const NgaAxis* found = nullptr;
  for (const auto& a : r.axes) {
    if (std::abs(a.direction.z()) > std::sin(6 * kDeg) || DistanceToZAxis(a.point, a.direction) > 0.01) continue;
    // Generated (in good part) by the couples between the cover and the base: closing vertically.
    double vertical = 0, all = 0;
    for (int c : a.couples) {
      all += r.couples[c].weight;
      if (std::abs(r.couples[c].closing.z()) > std::cos(20 * kDeg)) vertical += r.couples[c].weight;
    }
    if (vertical < 0.3 * all) continue;
    found = &a;
    break;
  }
  ASSERT_NE(found, nullptr) << Describe(r);
  EXPECT_LE(found->rank, 3);
  EXPECT_GT(found->segment.length(), 0.18);  // across the body
  const double mid_z = 0.5 * (found->segment.a.z() + found->segment.b.z());
  EXPECT_GT(mid_z, 0.04);
  EXPECT_LT(mid_z, 0.11);
  // Its direction within the horizontal plane is undetermined (a body of revolution): flagged.
  EXPECT_TRUE(found->ill_defined);
}

TEST_F(NgaTeapot, PanelHasAnAxisThroughTheSpoutAndOneOnTheHandle) {
  const NgaResult& r = *result_;
  const double body = 0.11 + 0.005;
  auto on = [&](double sign) -> const NgaAxis* {
    for (const auto& a : r.axes) {
      const Eigen::Vector3d mid = 0.5 * (a.segment.a + a.segment.b);
      if (sign * mid.x() > body && a.checks.passed && sign * a.checks.contact_a.x() > body &&
          sign * a.checks.contact_b.x() > body)
        return &a;
    }
    return nullptr;
  };
  const NgaAxis* spout = on(+1);
  const NgaAxis* handle = on(-1);
  ASSERT_NE(spout, nullptr) << Describe(r);
  ASSERT_NE(handle, nullptr) << Describe(r);
  // Both lie in the teapot's symmetry plane y = 0 (the spout and handle are centred on it).
  for (const NgaAxis* a : {spout, handle}) {
    const Eigen::Vector3d mid = 0.5 * (a->segment.a + a->segment.b);
    EXPECT_LT(std::abs(mid.y()), 0.01) << Describe(r);
    EXPECT_GT(a->rank, 1);
  }
  // The handle's axis runs along its vertical back: within 10 deg of vertical.
  EXPECT_LT(LineAngleDeg(handle->direction, Eigen::Vector3d::UnitZ()), 10.0) << Describe(r);
}

TEST_F(NgaTeapot, PictureShowsThePanel) {
  test::TempDir dir;
  NgaRenderOptions o;
  o.title = "Utah teapot";
  RenderAxesPng(*mesh_, *result_, dir / "teapot.png", o);
  EXPECT_GT(std::filesystem::file_size(dir / "teapot.png"), 10000u);
}

}  // namespace
}  // namespace ngarig::planner
