// The Ferrari–Canny epsilon (planner/nga/grasp_quality.h, issue #18 item 4): the hull distance on
// wrench sets whose answer is known exactly, the invariances the figure must have, the physics it
// must order right, and its place in the planner's panel. The same figures are recomputed from
// axes.json by an independent brute force (numpy, no hull library) in grasp_quality_check.py.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <numbers>
#include <random>

#include "ngarig/planner/grasp_quality.h"
#include "ngarig/planner/nga.h"
#include "ngarig/planner/nga_shapes.h"

namespace ngarig::planner {
namespace {

using Wrench = Eigen::Matrix<double, 6, 1>;

TEST(GraspQuality, CrossPolytopeIsOneOverRootSix) {
  // The hull of +-e_k is the cross-polytope; its facets x.s = 1 (s in {+-1}^6) lie 1/sqrt(6) away.
  std::vector<Wrench> w;
  for (int k = 0; k < 6; ++k)
    for (double s : {-1.0, 1.0}) w.push_back(s * Wrench::Unit(k));
  const GraspQuality q = EpsilonOfWrenches(w);
  EXPECT_TRUE(q.origin_inside);
  EXPECT_NEAR(q.epsilon, 1 / std::sqrt(6.0), 1e-12);
  EXPECT_EQ(q.hull_facets, 64);
}

TEST(GraspQuality, HypercubeIsOneAndShiftsOutward) {
  std::vector<Wrench> w;
  for (int m = 0; m < 64; ++m) {
    Wrench x;
    for (int k = 0; k < 6; ++k) x(k) = (m >> k) & 1 ? 1.0 : -1.0;
    w.push_back(x);
  }
  GraspQuality q = EpsilonOfWrenches(w);
  EXPECT_NEAR(q.epsilon, 1.0, 1e-12);
  EXPECT_EQ(q.hull_facets, 12);  // its 12 faces (coplanar simplices merged into one facet)
  // Moved by 0.25 along x: the nearest face is 0.75 away; by 1: the origin on a face (0); by 1.5: outside.
  for (auto [shift, expected] : {std::pair{0.25, 0.75}, {1.0, 0.0}, {1.5, 0.0}}) {
    std::vector<Wrench> moved = w;
    for (auto& x : moved) x(0) += shift;
    q = EpsilonOfWrenches(moved);
    EXPECT_NEAR(q.epsilon, expected, 1e-12) << "shift " << shift;
    EXPECT_EQ(q.origin_inside, expected > 0) << "shift " << shift;
  }
}

TEST(GraspQuality, AFlatOrTooSmallSetHoldsNothing) {
  std::vector<Wrench> w;
  for (int k = 0; k < 5; ++k)
    for (double s : {-1.0, 1.0}) w.push_back(s * Wrench::Unit(k));  // no sixth dimension
  GraspQuality q = EpsilonOfWrenches(w);
  EXPECT_EQ(q.epsilon, 0);
  EXPECT_FALSE(q.origin_inside);
  EXPECT_EQ(q.hull_facets, 0);
  q = EpsilonOfWrenches({Wrench::Unit(0), -Wrench::Unit(0)});
  EXPECT_EQ(q.epsilon, 0);
}

// Two antipodal contacts on a sphere of radius r (centre at the origin) along x.
std::vector<WrenchContact> Antipodal(double r, double offset_z = 0) {
  return {{Eigen::Vector3d(-r, 0, offset_z), Eigen::Vector3d::UnitX()},
          {Eigen::Vector3d(r, 0, offset_z), -Eigen::Vector3d::UnitX()}};
}

GraspQualityOptions Opts(double mu, double patch_m, double rho, Eigen::Vector3d axis = Eigen::Vector3d::UnitZ()) {
  GraspQualityOptions o;
  o.friction = mu;
  o.contact_patch_radius_m = patch_m;
  o.torque_length_m = rho;
  o.axis = axis;
  return o;
}

TEST(GraspQuality, TwoPointContactsCannotResistTwistAboutTheirLine) {
  const GraspQuality hard = FerrariCannyL1(Antipodal(0.04), Opts(0.5, 0.0, 0.04));
  EXPECT_EQ(hard.epsilon, 0);
  EXPECT_FALSE(hard.origin_inside);
  const GraspQuality soft = FerrariCannyL1(Antipodal(0.04), Opts(0.5, 0.005, 0.04));
  EXPECT_TRUE(soft.origin_inside);
  EXPECT_GT(soft.epsilon, 0.01);
  EXPECT_EQ(soft.wrenches, 2 * (8 + 2));
}

TEST(GraspQuality, ContactsOutsideTheirConesGiveZero) {
  // The contact line 40 deg off both inward normals (mu 0.5: cone 26.6 deg): no closure.
  const double t = 40 * std::numbers::pi / 180;
  const Eigen::Vector3d n(std::cos(t), std::sin(t), 0);
  const std::vector<WrenchContact> c{{Eigen::Vector3d(-0.04, 0, 0), n}, {Eigen::Vector3d(0.04, 0, 0), -n}};
  EXPECT_EQ(FerrariCannyL1(c, Opts(0.5, 0.005, 0.04)).epsilon, 0);
  // Within the cones (20 deg off): closure.
  const double t2 = 20 * std::numbers::pi / 180;
  const Eigen::Vector3d n2(std::cos(t2), std::sin(t2), 0);
  const std::vector<WrenchContact> c2{{Eigen::Vector3d(-0.04, 0, 0), n2}, {Eigen::Vector3d(0.04, 0, 0), -n2}};
  EXPECT_GT(FerrariCannyL1(c2, Opts(0.5, 0.005, 0.04)).epsilon, 0);
}

TEST(GraspQuality, InvariantUnderRigidMotions) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> uni(-1, 1);
  const std::vector<WrenchContact> c{{Eigen::Vector3d(-0.03, 0.004, 0.01), Eigen::Vector3d(1, 0.1, -0.05).normalized()},
                                     {Eigen::Vector3d(0.035, -0.002, 0.012), Eigen::Vector3d(-1, 0.05, 0.1).normalized()}};
  GraspQualityOptions o = Opts(0.6, 0.006, 0.05, Eigen::Vector3d(0, 0.2, 1).normalized());
  o.centre_of_mass = Eigen::Vector3d(0.002, 0.001, 0.003);
  const double e0 = FerrariCannyL1(c, o).epsilon;
  ASSERT_GT(e0, 0);
  for (int trial = 0; trial < 5; ++trial) {
    const Eigen::Matrix3d R = Eigen::Quaterniond(uni(rng), uni(rng), uni(rng), uni(rng)).normalized().toRotationMatrix();
    const Eigen::Vector3d t(uni(rng), uni(rng), uni(rng));
    std::vector<WrenchContact> m;
    for (const auto& k : c) m.push_back({R * k.point + t, R * k.inward_normal});
    GraspQualityOptions om = o;
    om.centre_of_mass = R * o.centre_of_mass + t;
    om.axis = R * o.axis;
    EXPECT_NEAR(FerrariCannyL1(m, om).epsilon, e0, 1e-9) << "trial " << trial;
  }
}

TEST(GraspQuality, ScaleFreeWithTorquesOverTheRadius) {
  // Three point contacts 120 deg apart on a sphere's equator (hard fingers close it with friction).
  std::vector<WrenchContact> c;
  for (int k = 0; k < 3; ++k) {
    const double a = 2 * std::numbers::pi * k / 3;
    const Eigen::Vector3d n(std::cos(a), std::sin(a), 0);
    c.push_back({0.05 * n, -n});
  }
  const double e = FerrariCannyL1(c, Opts(0.4, 0.0, 0.05)).epsilon;
  ASSERT_GT(e, 0);
  for (double k : {0.1, 3.0}) {
    std::vector<WrenchContact> s = c;
    for (auto& x : s) x.point *= k;
    EXPECT_NEAR(FerrariCannyL1(s, Opts(0.4, 0.0, 0.05 * k)).epsilon, e, 1e-12) << "scale " << k;
  }
}

TEST(GraspQuality, OrdersGraspsAsThePhysicsDoes) {
  // More friction, a larger pad, finer cones (the linearised cone is inscribed in the true one) and
  // a grasp through the centre of mass each hold more.
  const double r = 0.04;
  const double base = FerrariCannyL1(Antipodal(r), Opts(0.5, 0.005, r)).epsilon;
  EXPECT_GT(FerrariCannyL1(Antipodal(r), Opts(0.8, 0.005, r)).epsilon, base);
  EXPECT_GT(FerrariCannyL1(Antipodal(r), Opts(0.5, 0.010, r)).epsilon, base);
  GraspQualityOptions fine = Opts(0.5, 0.005, r);
  fine.cone_edges = 32;
  EXPECT_GT(FerrariCannyL1(Antipodal(r), fine).epsilon, base);
  EXPECT_LT(FerrariCannyL1(Antipodal(r, 0.02), Opts(0.5, 0.005, r)).epsilon, base);
}

TEST(GraspQuality, EveryPassingAxisOfAPanelHoldsAndEveryClosureFailureDoesNot) {
  NgaOptions o;
  for (const TriangleMesh& mesh : {shapes::Box(0.12, 0.06, 0.04), shapes::Mug(), shapes::Cylinder(0.03, 0.1)}) {
    const NgaResult r = NgaPlanner(o).Plan(mesh);
    ASSERT_FALSE(r.axes.empty());
    EXPECT_GT(r.mesh.max_radius_m, 0);
    for (const NgaAxis& a : r.axes) {
      if (a.checks.contacts_found && a.checks.force_closure) {
        EXPECT_GT(a.checks.epsilon, 0) << "axis " << a.rank;
      }
      if (!a.checks.contacts_found) {
        EXPECT_EQ(a.checks.epsilon, 0) << "axis " << a.rank;
      }
      EXPECT_GE(a.checks.epsilon, 0);
    }
  }
}

TEST(GraspQuality, CentreOfMassIsTheVolumeCentroid) {
  // A box on the plate: its centre; a mug: pulled towards its handle (-x), not the area centroid.
  NgaOptions o;
  const PreparedMesh box = PrepareMesh(shapes::Box(0.12, 0.06, 0.04), o);
  EXPECT_NEAR((box.stats.centre_of_mass - Eigen::Vector3d(0, 0, 0.02)).norm(), 0, 1e-9);
  EXPECT_NEAR(box.stats.max_radius_m, std::sqrt(0.06 * 0.06 + 0.03 * 0.03 + 0.02 * 0.02), 1e-9);
  // The same box split finely: the same centre (the tessellation does not move it).
  const PreparedMesh fine = PrepareMesh(shapes::Box(0.12, 0.06, 0.04, 0.002), o);
  EXPECT_NEAR((fine.stats.centre_of_mass - box.stats.centre_of_mass).norm(), 0, 1e-9);
  // The mug's handle is on its -x side: the centre moves that way, off the body's axis.
  const PreparedMesh mug = PrepareMesh(shapes::Mug(), o);
  EXPECT_LT(mug.stats.centre_of_mass.x(), -0.001);
  EXPECT_NEAR(mug.stats.centre_of_mass.y(), 0, 1e-6);
}

}  // namespace
}  // namespace ngarig::planner
