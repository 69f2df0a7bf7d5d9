#pragma once
// Grasp quality beyond force closure: the Ferrari–Canny epsilon (L1) of a grasp's contacts
// (Ferrari & Canny, "Planning optimal grasps", ICRA 1992; the figure Dex-Net and GraspIt report),
// docs/nga.md "Grasp quality".
//
//   epsilon = the radius of the largest ball about the origin of wrench space inside the convex hull
//             of the contacts' primitive wrenches (the union, each contact's normal force <= 1 and
//             their sum <= 1: the L1 version). 0 when the hull does not contain the origin strictly
//             (no force closure under the linearised cones) or is not full-dimensional.
//
// The primitive wrenches, so that another tool can rebuild them from axes.json:
//   each contact point p with inward unit normal n, tangents t1 = unit(u - (u.n) n) (u: the
//   grasping axis; any unit vector perpendicular to n when u is parallel to n), t2 = n x t1, and
//   the friction cone's m edges f_k = n + mu (cos(2 pi k / m) t1 + sin(2 pi k / m) t2), k = 0..m-1:
//   the wrench (f_k, (p - c) x f_k / rho), c the object's centre of mass, rho its largest distance
//   from c (so that epsilon has no unit and does not change with the object's scale);
//   a soft finger (contact patch radius a > 0, uniform pressure over a disc: a torsional moment of
//   up to (2/3) mu a per unit normal force) adds (0, +-(2/3) mu a n / rho).
// Two point contacts (a = 0) cannot resist a torque about the line through them: epsilon 0 for any
// two-finger grasp; the patch is what a two-finger grasp holds with.
#include <Eigen/Core>
#include <vector>

namespace ngarig::planner {

struct WrenchContact {
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
  Eigen::Vector3d inward_normal = Eigen::Vector3d::UnitZ();  // unit, into the object
};

struct GraspQualityOptions {
  double friction = 0.5;           // Coulomb mu
  int cone_edges = 8;              // m, edges of the linearised friction cone (Dex-Net's 8); 3..64
  double contact_patch_radius_m = 0.005;  // a; 0: point contacts (no torsional friction)
  Eigen::Vector3d centre_of_mass = Eigen::Vector3d::Zero();  // c, torques about it
  double torque_length_m = 0.1;    // rho > 0: torques divided by it
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();  // u: the cones' first edge leans along it
};

struct GraspQuality {
  double epsilon = 0;      // Ferrari–Canny epsilon (L1), >= 0
  int wrenches = 0;        // primitive wrenches
  int hull_facets = 0;     // facets of their hull (0: not full-dimensional)
  bool origin_inside = false;  // the origin strictly inside the hull: force closure, linearised
};

// The primitive wrenches (6-vectors: force, scaled torque) as documented above.
std::vector<Eigen::Matrix<double, 6, 1>> PrimitiveWrenches(const std::vector<WrenchContact>& contacts,
                                                           const GraspQualityOptions& options);
// epsilon of the convex hull of arbitrary 6-vectors (CGAL's d-dimensional triangulation).
GraspQuality EpsilonOfWrenches(const std::vector<Eigen::Matrix<double, 6, 1>>& wrenches);
GraspQuality FerrariCannyL1(const std::vector<WrenchContact>& contacts, const GraspQualityOptions& options);

}  // namespace ngarig::planner
