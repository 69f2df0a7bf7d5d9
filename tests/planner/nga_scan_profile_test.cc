// The planner's scan profile (NgaProfile::kScan, docs/nga.md): pad-scale growth normals
// (normal_radius_m) and area-proportional influences (influence_area_power), for meshes whose
// surface carries the millimetre lumps that voxel carving leaves. The lumps here are a smooth random
// field (fixed seed) of about 1 mm amplitude and 12-30 mm wavelength, displacing each vertex along
// its normal, like those of a 2 mm-voxel reconstruction of the teapot (issue #8).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

#include "ngarig/planner/mesh.h"
#include "ngarig/planner/nga.h"
#include "ngarig/planner/nga_shapes.h"
#include "ngarig/sim/teapot.h"
#include "ngarig/test/support.h"
#include "ngarig/util/units.h"

namespace ngarig::planner {
namespace {

constexpr double kDeg = util::kRadPerDeg;  // ngarig/util/units.h

double AngleToZDeg(const Eigen::Vector3d& d) { return std::acos(std::min(1.0, std::abs(d.normalized().z()))) / kDeg; }
double DistanceToZAxis(const Eigen::Vector3d& g, const Eigen::Vector3d& u) {
  const Eigen::Vector3d n = u.cross(Eigen::Vector3d::UnitZ());
  if (n.norm() < 1e-9) return Eigen::Vector2d(g.x(), g.y()).norm();
  return std::abs(g.dot(n.normalized()));
}

// Displaces every vertex along its (area-weighted) normal by a sum of 16 plane waves of 12-30 mm
// (the lumps, amplitude_m) and 16 of 3-6 mm (the voxel staircase, a third of it).
TriangleMesh Lumpy(TriangleMesh m, double amplitude_m, unsigned seed) {
  std::vector<Eigen::Vector3d> vn(m.vertices.size(), Eigen::Vector3d::Zero());
  for (const auto& f : m.faces) {
    const Eigen::Vector3d n = (m.vertices[f[1]] - m.vertices[f[0]]).cross(m.vertices[f[2]] - m.vertices[f[0]]);
    for (int k = 0; k < 3; ++k) vn[f[k]] += n;
  }
  auto rng = test::Rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> g(0, 1);
  struct Wave {
    Eigen::Vector3d k;
    double phase, amplitude;
  };
  std::vector<Wave> waves;
  for (int i = 0; i < 32; ++i) {
    const bool lump = i < 16;
    const double wavelength = lump ? 0.012 + 0.018 * u(rng) : 0.003 + 0.003 * u(rng);
    // 16 unit waves have an RMS of 2.8: / 4 gives about 0.7 of the amplitude.
    waves.push_back({Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized() * (2 * std::numbers::pi / wavelength),
                     2 * std::numbers::pi * u(rng), (lump ? 1.0 : 1.0 / 3.0) * amplitude_m / 4.0});
  }
  for (std::size_t v = 0; v < m.vertices.size(); ++v) {
    double h = 0;
    for (const auto& w : waves) h += w.amplitude * std::sin(w.k.dot(m.vertices[v]) + w.phase);
    m.vertices[v] += h * vn[v].normalized();
  }
  return m;
}

NgaOptions Profile(NgaProfile p, double opening_m) {
  NgaOptions o;
  ApplyNgaProfile(o, p);
  o.max_opening_m = opening_m;
  return o;
}

TEST(NgaScanProfile, NamesAndValues) {
  EXPECT_EQ(NgaProfileFromName("scan"), NgaProfile::kScan);
  EXPECT_EQ(NgaProfileFromName("cad"), NgaProfile::kCad);
  EXPECT_THROW(NgaProfileFromName("lab"), NgaInputError);
  NgaOptions o;
  ApplyNgaProfile(o, NgaProfile::kScan);
  EXPECT_DOUBLE_EQ(o.normal_radius_m, 0.008);
  EXPECT_DOUBLE_EQ(o.influence_area_power, 1.0);
  EXPECT_DOUBLE_EQ(o.min_class_fraction, 0.002);
  ApplyNgaProfile(o, NgaProfile::kCad);
  EXPECT_DOUBLE_EQ(o.min_class_fraction, NgaOptions{}.min_class_fraction);
  EXPECT_DOUBLE_EQ(o.normal_radius_m, NgaOptions{}.normal_radius_m);
  EXPECT_DOUBLE_EQ(o.influence_area_power, NgaOptions{}.influence_area_power);
  NgaOptions bad;
  bad.normal_radius_m = 0.06;
  EXPECT_THROW(bad.Check(), NgaInputError);
  bad = NgaOptions{};
  bad.influence_area_power = 1.5;
  EXPECT_THROW(bad.Check(), NgaInputError);
  bad.influence_area_power = -0.1;
  EXPECT_THROW(bad.Check(), NgaInputError);
}

// Each couple's weight is zeta_i S_j / N_i + zeta_j S_i / N_j with zeta = (S / pad)^p.
TEST(NgaScanProfile, CoupleWeightsFollowTheAreaInfluence) {
  const TriangleMesh m = shapes::Box(0.12, 0.06, 0.04);
  for (double p : {0.0, 0.5, 1.0}) {
    NgaOptions o;
    o.max_opening_m = 0.11;
    o.influence_area_power = p;
    const NgaResult r = NgaPlanner(o).Plan(m);
    ASSERT_FALSE(r.couples.empty());
    std::vector<int> count(r.surfaces.size(), 0);
    for (const auto& c : r.couples) {
      ++count[c.i];
      ++count[c.j];
    }
    for (const auto& c : r.couples) {
      const double si = r.surfaces[c.i].area_m2, sj = r.surfaces[c.j].area_m2;
      const double want = std::pow(si / o.pad_area_m2, p) * sj / count[c.i] + std::pow(sj / o.pad_area_m2, p) * si / count[c.j];
      ASSERT_NEAR(c.weight, want, 1e-12 * std::max(1.0, want)) << "p " << p << " couple " << c.id;
    }
  }
}

// Pad-scale normals never average across a 90-degree edge: the box keeps its analytic answer
// (issue #8: top axis along the 120 mm edge within 2 deg) under the scan profile.
TEST(NgaScanProfile, ABoxKeepsItsTopAxis) {
  const NgaResult r = NgaPlanner(Profile(NgaProfile::kScan, 0.11)).Plan(shapes::Box(0.12, 0.06, 0.04));
  ASSERT_FALSE(r.axes.empty());
  EXPECT_LT(std::acos(std::min(1.0, std::abs(r.axes[0].direction.x()))) / kDeg, 2.0);
}

// A lumpy cylinder (r 35 mm, h 150 mm): the scan profile grows far fewer, larger regions, and its
// first axis is the cylinder's, on it.
TEST(NgaScanProfile, ALumpyCylinderKeepsItsAxis) {
  const TriangleMesh m = Lumpy(shapes::Cylinder(0.035, 0.15, 160), 0.001, 5);
  const NgaResult cad = NgaPlanner(Profile(NgaProfile::kCad, 0.11)).Plan(m);
  const NgaResult scan = NgaPlanner(Profile(NgaProfile::kScan, 0.11)).Plan(m);
  std::printf("[figures] lumpy cylinder: cad %zu mega-surfaces, %zu couples; scan %zu mega-surfaces, %zu couples\n",
              cad.surfaces.size(), cad.couples.size(), scan.surfaces.size(), scan.couples.size());
  EXPECT_LT(2 * scan.surfaces.size(), cad.surfaces.size());
  ASSERT_FALSE(scan.axes.empty());
  EXPECT_LT(AngleToZDeg(scan.axes[0].direction), 3.0);
  EXPECT_LT(DistanceToZAxis(scan.axes[0].point, scan.axes[0].direction), 0.002);
}

// The lumpy teapot: the scan profile's panel holds the paper's four axes (issue #8's teapot panel,
// here on a lumpy copy of the true mesh rather than a reconstruction): the body's revolution axis
// (vertical, its segment on the turntable axis), the horizontal lid/base axis through the body, and
// axes whose two grasp contacts lie on the spout (x > body radius) and on the handle (x < -body
// radius, within 10 deg of vertical), all passing the grasp checks.
TEST(NgaScanProfile, ALumpyTeapotKeepsThePapersPanel) {
  const TriangleMesh m = Lumpy(sim::MakeTeapot(), 0.001, 7);
  const NgaResult r = NgaPlanner(Profile(NgaProfile::kScan, 0.25)).Plan(m);
  {
    const NgaResult cad = NgaPlanner(Profile(NgaProfile::kCad, 0.25)).Plan(m);
    std::printf("[figures] lumpy teapot: cad %zu mega-surfaces, first axis %.1f deg from vertical; scan %zu, %.1f deg\n",
                cad.surfaces.size(), cad.axes.empty() ? -1.0 : AngleToZDeg(cad.axes[0].direction), r.surfaces.size(),
                r.axes.empty() ? -1.0 : AngleToZDeg(r.axes[0].direction));
  }
  const double body_r = 0.11 + 0.005;
  const NgaAxis *body = nullptr, *lid_base = nullptr, *spout = nullptr, *handle = nullptr;
  std::string panel;
  for (const auto& a : r.axes) {
    const Eigen::Vector3d mid = 0.5 * (a.segment.a + a.segment.b);
    panel += "  #" + std::to_string(a.rank) + " " + std::to_string(AngleToZDeg(a.direction)) + " deg from vertical, mid (" +
             std::to_string(mid.x()) + ", " + std::to_string(mid.y()) + ", " + std::to_string(mid.z()) + ")" +
             (a.checks.passed ? "" : " fails") + "\n";
    if (!a.checks.passed) continue;
    if (!body && AngleToZDeg(a.direction) < 5 && std::hypot(mid.x(), mid.y()) < 0.005) body = &a;
    if (!lid_base && AngleToZDeg(a.direction) > 84 && DistanceToZAxis(a.point, a.direction) < 0.01 && mid.z() > 0.04 &&
        mid.z() < 0.11 && a.segment.length() > 0.18)
      lid_base = &a;
    for (double sign : {1.0, -1.0}) {
      const bool on = sign * mid.x() > body_r && sign * a.checks.contact_a.x() > body_r &&
                      sign * a.checks.contact_b.x() > body_r && std::abs(mid.y()) < 0.01;
      if (on && sign > 0 && !spout) spout = &a;
      if (on && sign < 0 && !handle && AngleToZDeg(a.direction) < 10) handle = &a;
    }
  }
  EXPECT_NE(body, nullptr) << panel;
  EXPECT_NE(lid_base, nullptr) << panel;
  EXPECT_NE(spout, nullptr) << panel;
  EXPECT_NE(handle, nullptr) << panel;
  if (body) {
    EXPECT_LE(body->rank, 3) << panel;
  }
  if (lid_base) {
    EXPECT_LE(lid_base->rank, 3) << panel;
  }
}

// rank_failed_last (default 1): axes that fail the grasp checks come after every passing one, and K
// counts passing axes; 0 gives the paper's ranking by score alone with K counting every axis.
TEST(NgaRanking, AxesFailingTheGraspChecksRankLast) {
  const TriangleMesh m = sim::MakeTeapot();
  NgaOptions paper;
  paper.rank_failed_last = 0;
  const NgaResult a = NgaPlanner(paper).Plan(m);
  const NgaResult b = NgaPlanner(NgaOptions{}).Plan(m);
  const auto passing = [](const NgaResult& r) {
    return std::count_if(r.axes.begin(), r.axes.end(), [](const NgaAxis& x) { return x.checks.passed; });
  };
  // The paper's panel of this teapot holds an axis that fails (a horizontal one across the spout).
  ASSERT_LT(passing(a), static_cast<long>(a.axes.size()));
  for (std::size_t k = 1; k < a.axes.size(); ++k) {
    const auto key = [](const NgaAxis& x) { return x.score_m2 * x.rank_weight; };
    EXPECT_GE(key(a.axes[k - 1]), key(a.axes[k]));
  }
  // Failing axes last, and the panel holds at least as many passing axes.
  ASSERT_EQ(b.axes.size(), static_cast<std::size_t>(NgaOptions{}.axes));
  for (std::size_t k = 1; k < b.axes.size(); ++k)
    EXPECT_FALSE(!b.axes[k - 1].checks.passed && b.axes[k].checks.passed) << "rank " << k;
  EXPECT_GE(passing(b), passing(a));
  for (std::size_t k = 0; k < b.axes.size(); ++k) EXPECT_EQ(b.axes[k].rank, static_cast<int>(k) + 1);
  NgaOptions bad;
  bad.rank_failed_last = 2;
  EXPECT_THROW(bad.Check(), NgaInputError);
}

}  // namespace
}  // namespace ngarig::planner
