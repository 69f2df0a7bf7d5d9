// The Ferrari–Canny epsilon of a grasp (ngarig/planner/grasp_quality.h). The hull of the primitive
// wrenches in six dimensions comes from Qhull (libqhull_r, what scipy and Dex-Net use): it merges the
// facets that a two-finger grasp's coplanar cone edges and coincident torsion wrenches make, which a
// triangulation keeps as slivers (CGAL's d-dimensional triangulation was tried: right, but 3 - 5 ms
// per grasp against Qhull's ~0.1 ms, most of it in exact fallbacks on those degenerate sets).
#include "ngarig/planner/grasp_quality.h"

extern "C" {
#include <libqhull_r/qhull_ra.h>
}

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <numbers>

#include "nga_internal.h"

namespace ngarig::planner {
namespace {

using Wrench = Eigen::Matrix<double, 6, 1>;

}  // namespace

std::vector<Wrench> PrimitiveWrenches(const std::vector<WrenchContact>& contacts, const GraspQualityOptions& o) {
  std::vector<Wrench> w;
  const int m = std::max(o.cone_edges, 1);
  const double rho = o.torque_length_m > 0 ? o.torque_length_m : 1.0;
  const double torsion = 2.0 / 3.0 * o.friction * o.contact_patch_radius_m / rho;
  for (const WrenchContact& c : contacts) {
    const Eigen::Vector3d n = c.inward_normal.normalized();
    Eigen::Vector3d t1 = o.axis - o.axis.dot(n) * n, t2;
    if (t1.norm() < 1e-9) {
      detail::PlaneBasis(n, &t1, &t2);
    } else {
      t1.normalize();
    }
    t2 = n.cross(t1);
    const Eigen::Vector3d r = c.point - o.centre_of_mass;
    for (int k = 0; k < m; ++k) {
      const double th = 2 * std::numbers::pi * k / m;
      const Eigen::Vector3d f = n + o.friction * (std::cos(th) * t1 + std::sin(th) * t2);
      Wrench x;
      x << f, r.cross(f) / rho;
      w.push_back(x);
    }
    if (torsion > 0) {
      Wrench x;
      x << Eigen::Vector3d::Zero(), torsion * n;
      w.push_back(x);
      x.tail<3>() = -torsion * n;
      w.push_back(x);
    }
  }
  return w;
}

GraspQuality EpsilonOfWrenches(const std::vector<Wrench>& wrenches) {
  GraspQuality q;
  q.wrenches = static_cast<int>(wrenches.size());
  if (wrenches.size() < 7) return q;  // six dimensions need seven points
  // Flat sets (rank below six about their mean) hold nothing; Qhull would refuse them.
  Wrench mean = Wrench::Zero();
  for (const Wrench& x : wrenches) mean += x;
  mean /= static_cast<double>(wrenches.size());
  Eigen::Matrix<double, 6, 6> scatter = Eigen::Matrix<double, 6, 6>::Zero();
  for (const Wrench& x : wrenches) scatter += (x - mean) * (x - mean).transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> eig(scatter, Eigen::EigenvaluesOnly);
  if (!(eig.eigenvalues()(0) > 1e-18 * std::max(1.0, eig.eigenvalues()(5)))) return q;

  std::vector<coordT> coords;
  coords.reserve(wrenches.size() * 6);
  for (const Wrench& x : wrenches) coords.insert(coords.end(), x.data(), x.data() + 6);
  // Qhull's messages (a precision problem on a nearly flat set) go to a memory stream, not stderr.
  char* messages = nullptr;
  std::size_t message_size = 0;
  FILE* err = open_memstream(&messages, &message_size);
  qhT qh_storage;
  qhT* qh = &qh_storage;
  qh_zero(qh, err);
  char command[] = "qhull";  // default merging: coplanar cone edges give merged, not sliver, facets
  const int status = qh_new_qhull(qh, 6, static_cast<int>(wrenches.size()), coords.data(), False, command,
                                  nullptr, err);
  if (status == 0) {
    // Qhull's facet planes: normal . x + offset = 0, normal outward and unit, so the origin lies
    // -offset inside each; epsilon is the nearest.
    double nearest = std::numeric_limits<double>::infinity();
    facetT* facet;
    FORALLfacets {
      nearest = std::min(nearest, -facet->offset);
      ++q.hull_facets;
    }
    q.origin_inside = q.hull_facets > 0 && nearest > 1e-12;
    q.epsilon = q.origin_inside ? nearest : 0.0;
  }
  qh_freeqhull(qh, !qh_ALL);
  int still_long = 0, total_long = 0;
  qh_memfreeshort(qh, &still_long, &total_long);
  if (err) std::fclose(err);
  std::free(messages);
  return q;
}

GraspQuality FerrariCannyL1(const std::vector<WrenchContact>& contacts, const GraspQualityOptions& options) {
  return EpsilonOfWrenches(PrimitiveWrenches(contacts, options));
}

}  // namespace ngarig::planner
