// The paper's triangulation (section 4: Delaunay of the voxel points, whose outer surface is their
// convex hull), kept to show what it does to the handle. CGAL stays in this file.
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/convex_hull_3.h>

#include <map>

#include "ngarig/planner/voxel_surface.h"

namespace ngarig::planner {

TriangleMesh ConvexHullMesh(const std::vector<Eigen::Vector3d>& points) {
  using K = CGAL::Exact_predicates_inexact_constructions_kernel;
  using Point = K::Point_3;
  using Mesh = CGAL::Surface_mesh<Point>;
  if (points.size() < 4) throw InputError("convex hull: needs at least four points, got " + std::to_string(points.size()));
  std::vector<Point> pts;
  pts.reserve(points.size());
  for (const auto& p : points) pts.emplace_back(p.x(), p.y(), p.z());
  Mesh hull;
  CGAL::convex_hull_3(pts.begin(), pts.end(), hull);
  if (hull.number_of_faces() < 4) throw InputError("convex hull: the points do not span a volume (all coplanar?)");
  TriangleMesh out;
  std::map<Mesh::Vertex_index, int> index;
  for (const auto v : hull.vertices()) {
    const Point& p = hull.point(v);
    index[v] = static_cast<int>(out.vertices.size());
    out.vertices.emplace_back(p.x(), p.y(), p.z());
  }
  for (const auto f : hull.faces()) {
    std::vector<int> ids;
    for (const auto v : CGAL::vertices_around_face(hull.halfedge(f), hull)) ids.push_back(index[v]);
    for (std::size_t k = 1; k + 1 < ids.size(); ++k) out.faces.emplace_back(ids[0], ids[k], ids[k + 1]);
  }
  return out;
}

}  // namespace ngarig::planner
