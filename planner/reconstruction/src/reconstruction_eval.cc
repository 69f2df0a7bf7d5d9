// Accuracy / completeness (CGAL AABB tree point-to-triangle distances) and volume IoU (both meshes
// scan-converted on one grid by ray parity along z). CGAL stays in this file.
#include "ngarig/planner/reconstruction_eval.h"

#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Simple_cartesian.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "ngarig/planner/reconstruction_options.h"

namespace ngarig::planner {
namespace {

using K = CGAL::Simple_cartesian<double>;
using Triangle = K::Triangle_3;
using Iterator = std::vector<Triangle>::const_iterator;
using Primitive = CGAL::AABB_triangle_primitive<K, Iterator>;
using Tree = CGAL::AABB_tree<CGAL::AABB_traits<K, Primitive>>;

std::vector<Triangle> Triangles(const TriangleMesh& m) {
  std::vector<Triangle> t;
  t.reserve(m.faces.size());
  for (const auto& f : m.faces) {
    const auto& a = m.vertices[static_cast<std::size_t>(f[0])];
    const auto& b = m.vertices[static_cast<std::size_t>(f[1])];
    const auto& c = m.vertices[static_cast<std::size_t>(f[2])];
    if ((b - a).cross(c - a).norm() <= 0) continue;
    t.emplace_back(K::Point_3(a.x(), a.y(), a.z()), K::Point_3(b.x(), b.y(), b.z()), K::Point_3(c.x(), c.y(), c.z()));
  }
  return t;
}

std::vector<double> Distances(const std::vector<Eigen::Vector3d>& pts, const TriangleMesh& to) {
  const auto tris = Triangles(to);
  Tree tree(tris.begin(), tris.end());
  tree.accelerate_distance_queries();
  std::vector<double> d;
  d.reserve(pts.size());
  for (const auto& p : pts) d.push_back(std::sqrt(tree.squared_distance(K::Point_3(p.x(), p.y(), p.z()))));
  return d;
}

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  const auto k = static_cast<std::size_t>(std::clamp(q * static_cast<double>(v.size() - 1), 0.0, static_cast<double>(v.size() - 1)));
  std::nth_element(v.begin(), v.begin() + static_cast<long>(k), v.end());
  return v[k];
}

// Inside flags on the grid (x fastest) by ray parity along +z through each column's centre.
std::vector<uint8_t> ScanConvert(const TriangleMesh& m, const Eigen::Vector3d& lo, double step, const Eigen::Vector3i& n) {
  std::vector<std::vector<float>> hits(static_cast<std::size_t>(n.x()) * static_cast<std::size_t>(n.y()));
  // Column centres, nudged off the lattice so rays miss vertices and edges.
  const double ox = 0.5 + 1.234567e-4, oy = 0.5 + 2.345678e-4;
  for (const auto& f : m.faces) {
    const Eigen::Vector3d& a = m.vertices[static_cast<std::size_t>(f[0])];
    const Eigen::Vector3d& b = m.vertices[static_cast<std::size_t>(f[1])];
    const Eigen::Vector3d& c = m.vertices[static_cast<std::size_t>(f[2])];
    const double det = (b.x() - a.x()) * (c.y() - a.y()) - (b.y() - a.y()) * (c.x() - a.x());
    if (std::abs(det) < 1e-18) continue;
    const int i0 = std::max(0, static_cast<int>(std::floor((std::min({a.x(), b.x(), c.x()}) - lo.x()) / step - ox)));
    const int i1 = std::min(n.x() - 1, static_cast<int>(std::ceil((std::max({a.x(), b.x(), c.x()}) - lo.x()) / step - ox)));
    const int j0 = std::max(0, static_cast<int>(std::floor((std::min({a.y(), b.y(), c.y()}) - lo.y()) / step - oy)));
    const int j1 = std::min(n.y() - 1, static_cast<int>(std::ceil((std::max({a.y(), b.y(), c.y()}) - lo.y()) / step - oy)));
    for (int j = j0; j <= j1; ++j)
      for (int i = i0; i <= i1; ++i) {
        const double px = lo.x() + (i + ox) * step, py = lo.y() + (j + oy) * step;
        const double l1 = ((b.x() - px) * (c.y() - py) - (b.y() - py) * (c.x() - px)) / det;
        const double l2 = ((c.x() - px) * (a.y() - py) - (c.y() - py) * (a.x() - px)) / det;
        const double l3 = 1 - l1 - l2;
        if (l1 < 0 || l2 < 0 || l3 < 0) continue;
        hits[static_cast<std::size_t>(i) + static_cast<std::size_t>(n.x()) * static_cast<std::size_t>(j)].push_back(
            static_cast<float>(l1 * a.z() + l2 * b.z() + l3 * c.z()));
      }
  }
  std::vector<uint8_t> in(static_cast<std::size_t>(n.prod()), 0);
  for (int j = 0; j < n.y(); ++j)
    for (int i = 0; i < n.x(); ++i) {
      auto& h = hits[static_cast<std::size_t>(i) + static_cast<std::size_t>(n.x()) * static_cast<std::size_t>(j)];
      std::sort(h.begin(), h.end());
      for (std::size_t k = 0; k + 1 < h.size(); k += 2) {
        const int z0 = std::max(0, static_cast<int>(std::ceil((h[k] - lo.z()) / step - 0.5)));
        const int z1 = std::min(n.z() - 1, static_cast<int>(std::floor((h[k + 1] - lo.z()) / step - 0.5)));
        for (int z = z0; z <= z1; ++z)
          in[static_cast<std::size_t>(i) + static_cast<std::size_t>(n.x()) * (static_cast<std::size_t>(j) + static_cast<std::size_t>(n.y()) * static_cast<std::size_t>(z))] = 1;
      }
    }
  return in;
}

}  // namespace

std::vector<double> DistancesToMesh(const std::vector<Eigen::Vector3d>& points, const TriangleMesh& mesh) {
  return Distances(points, mesh);
}

std::vector<uint8_t> VoxeliseMesh(const TriangleMesh& mesh, const Eigen::Vector3d& first_centre, double step,
                                  const Eigen::Vector3i& dims) {
  return ScanConvert(mesh, first_centre - Eigen::Vector3d::Constant(0.5 * step), step, dims);
}

namespace {

// Points sampled uniformly on the surface and the face each lies on.
std::vector<Eigen::Vector3d> Sample(const TriangleMesh& m, int count, uint64_t seed, std::vector<std::size_t>* faces) {
  std::vector<double> cdf;
  cdf.reserve(m.faces.size());
  double total = 0;
  for (const auto& f : m.faces) {
    const auto& a = m.vertices[static_cast<std::size_t>(f[0])];
    total += 0.5 * (m.vertices[static_cast<std::size_t>(f[1])] - a).cross(m.vertices[static_cast<std::size_t>(f[2])] - a).norm();
    cdf.push_back(total);
  }
  std::vector<Eigen::Vector3d> out;
  if (total <= 0 || count <= 0) return out;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> U(0, 1);
  out.reserve(static_cast<std::size_t>(count));
  for (int i = 0; i < count; ++i) {
    const double r = U(rng) * total;
    const std::size_t k = std::min(cdf.size() - 1, static_cast<std::size_t>(std::lower_bound(cdf.begin(), cdf.end(), r) - cdf.begin()));
    const auto& f = m.faces[k];
    double u = U(rng), v = U(rng);
    if (u + v > 1) {
      u = 1 - u;
      v = 1 - v;
    }
    const auto& a = m.vertices[static_cast<std::size_t>(f[0])];
    out.push_back(a + u * (m.vertices[static_cast<std::size_t>(f[1])] - a) + v * (m.vertices[static_cast<std::size_t>(f[2])] - a));
    if (faces) faces->push_back(k);
  }
  return out;
}

}  // namespace

std::vector<Eigen::Vector3d> SampleSurface(const TriangleMesh& m, int count, uint64_t seed) {
  return Sample(m, count, seed, nullptr);
}

namespace {

// Counts per point the cameras that see it (see CamerasSeeing), with the truth's tree built once.
std::vector<int> CountSeeing(const std::vector<Eigen::Vector3d>& pts, const std::vector<Eigen::Vector3d>& normals,
                             const Tree& tree, const std::vector<ObservingCamera>& cameras) {
  std::vector<int> seen(pts.size(), 0);
  // Start each segment a little off the surface so it does not hit the point's own face.
  constexpr double kOffsetM = 2e-4;
  std::vector<Eigen::Isometry3d> camera_from_table;
  for (const auto& c : cameras) camera_from_table.push_back(c.table_from_camera.inverse());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, pts.size(), 512), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t i = r.begin(); i < r.end(); ++i) {
      const Eigen::Vector3d& p = pts[i];
      const Eigen::Vector3d& n = normals[i];
      int count = 0;
      for (std::size_t k = 0; k < cameras.size(); ++k) {
        const auto& c = cameras[k];
        const Eigen::Vector3d centre = c.table_from_camera.translation();
        if (n.dot(centre - p) <= 0) continue;
        const Eigen::Vector3d x_in_camera = camera_from_table[k] * p;
        const auto px = c.camera.Project(x_in_camera);
        if (!px || px->x() < -0.5 || px->y() < -0.5 || px->x() > c.camera.width_px - 0.5 ||
            px->y() > c.camera.height_px - 0.5)
          continue;
        const Eigen::Vector3d a = p + kOffsetM * n;
        if (tree.do_intersect(K::Segment_3(K::Point_3(a.x(), a.y(), a.z()), K::Point_3(centre.x(), centre.y(), centre.z()))))
          continue;
        ++count;
      }
      seen[i] = count;
    }
  });
  return seen;
}

Eigen::Vector3d FaceNormal(const TriangleMesh& m, std::size_t f) {
  const auto& F = m.faces[f];
  const Eigen::Vector3d n = (m.vertices[static_cast<std::size_t>(F[1])] - m.vertices[static_cast<std::size_t>(F[0])])
                                .cross(m.vertices[static_cast<std::size_t>(F[2])] - m.vertices[static_cast<std::size_t>(F[0])]);
  const double l = n.norm();
  return l > 0 ? Eigen::Vector3d(n / l) : Eigen::Vector3d::Zero();
}

Eigen::Vector3d TriangleNormal(const Triangle& t) {
  const auto n = CGAL::cross_product(t.vertex(1) - t.vertex(0), t.vertex(2) - t.vertex(0));
  const Eigen::Vector3d e(n.x(), n.y(), n.z());
  const double l = e.norm();
  return l > 0 ? Eigen::Vector3d(e / l) : Eigen::Vector3d::Zero();
}

std::vector<double> Subset(const std::vector<double>& v, const std::vector<int>& seen, int min_views) {
  std::vector<double> out;
  for (std::size_t i = 0; i < v.size(); ++i)
    if (seen[i] >= min_views) out.push_back(v[i]);
  return out;
}

}  // namespace

std::vector<int> CamerasSeeing(const std::vector<Eigen::Vector3d>& points, const std::vector<Eigen::Vector3d>& normals,
                               const TriangleMesh& truth, const std::vector<ObservingCamera>& cameras) {
  if (points.size() != normals.size()) throw InputError("CamerasSeeing: one normal per point is needed");
  const auto tris = Triangles(truth);
  Tree tree(tris.begin(), tris.end());
  return CountSeeing(points, normals, tree, cameras);
}

Evaluation EvaluateAgainstTruth(const TriangleMesh& rec, const TriangleMesh& truth, const EvaluationOptions& o) {
  return EvaluateAgainstTruth(rec, truth, {}, o);
}

Evaluation EvaluateAgainstTruth(const TriangleMesh& rec, const TriangleMesh& truth,
                                const std::vector<ObservingCamera>& cameras, const EvaluationOptions& o) {
  if (rec.faces.empty()) throw InputError("evaluation: the reconstruction has no faces");
  if (truth.faces.empty()) throw InputError("evaluation: the truth mesh has no faces");
  if (o.observed_min_views < 1) throw InputError("evaluation: observed_min_views must be at least 1");
  Evaluation e;
  e.against_mesh = true;
  const auto rec_pts = SampleSurface(rec, o.samples, o.seed);
  // The truth's tree, built once: accuracy and the observed figures both query it.
  const auto truth_tris = Triangles(truth);
  Tree tree(truth_tris.begin(), truth_tris.end());
  tree.accelerate_distance_queries();
  // Each reconstruction point's nearest truth point (and that face's normal, for visibility).
  std::vector<Eigen::Vector3d> nearest(rec_pts.size()), nearest_normals(rec_pts.size());
  std::vector<double> d_acc(rec_pts.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, rec_pts.size(), 512), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t i = r.begin(); i < r.end(); ++i) {
      const auto& p = rec_pts[i];
      const auto hit = tree.closest_point_and_primitive(K::Point_3(p.x(), p.y(), p.z()));
      nearest[i] = Eigen::Vector3d(hit.first.x(), hit.first.y(), hit.first.z());
      nearest_normals[i] = TriangleNormal(*hit.second);
      d_acc[i] = (p - nearest[i]).norm();
    }
  });
  std::vector<std::size_t> truth_faces;
  const auto truth_pts = Sample(truth, o.samples, o.seed + 1, &truth_faces);
  const auto d_comp = Distances(truth_pts, rec);
  e.accuracy_p50_m = Percentile(d_acc, 0.5);
  e.accuracy_p90_m = Percentile(d_acc, 0.9);
  e.accuracy_max_m = d_acc.empty() ? 0 : *std::max_element(d_acc.begin(), d_acc.end());
  e.completeness_p90_m = Percentile(d_comp, 0.9);
  auto within = [&](const std::vector<double>& d) {
    std::size_t k = 0;
    for (const double x : d) k += x <= o.tolerance_m;
    return d.empty() ? 0.0 : static_cast<double>(k) / static_cast<double>(d.size());
  };
  e.completeness = within(d_comp);
  if (!cameras.empty()) {
    // Truth points and their faces' normals; the reconstruction's points by their nearest truth point.
    std::vector<Eigen::Vector3d> normals(truth_pts.size());
    for (std::size_t i = 0; i < truth_pts.size(); ++i) normals[i] = FaceNormal(truth, truth_faces[i]);
    const auto seen_truth = CountSeeing(truth_pts, normals, tree, cameras);
    const auto seen_rec = CountSeeing(nearest, nearest_normals, tree, cameras);
    const auto comp_obs = Subset(d_comp, seen_truth, o.observed_min_views);
    const auto acc_obs = Subset(d_acc, seen_rec, o.observed_min_views);
    e.observed_measured = true;
    e.observed_min_views = o.observed_min_views;
    e.observed_fraction = truth_pts.empty() ? 0 : static_cast<double>(comp_obs.size()) / static_cast<double>(truth_pts.size());
    e.observed_completeness = within(comp_obs);
    e.observed_completeness_p90_m = Percentile(comp_obs, 0.9);
    e.observed_accuracy_p50_m = Percentile(acc_obs, 0.5);
    e.observed_accuracy_p90_m = Percentile(acc_obs, 0.9);
  }
  Eigen::AlignedBox3d box = BoundingBox(rec);
  box.extend(BoundingBox(truth));
  const double step = o.volume_voxel_m;
  const Eigen::Vector3d lo = box.min() - Eigen::Vector3d::Constant(2 * step);
  const Eigen::Vector3i n = ((box.sizes() + Eigen::Vector3d::Constant(4 * step)) / step).array().ceil().cast<int>();
  const auto a = ScanConvert(rec, lo, step, n);
  const auto b = ScanConvert(truth, lo, step, n);
  std::size_t inter = 0, uni = 0, na = 0, nb = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    inter += a[i] && b[i];
    uni += a[i] || b[i];
    na += a[i];
    nb += b[i];
  }
  e.volume_iou = uni ? static_cast<double>(inter) / static_cast<double>(uni) : 0;
  e.volume_m3 = static_cast<double>(na) * step * step * step;
  e.truth_volume_m3 = static_cast<double>(nb) * step * step * step;
  return e;
}

TriangleMesh TruthErrorMap(const TriangleMesh& rec, const TriangleMesh& truth, const std::vector<ObservingCamera>& cameras,
                           const EvaluationOptions& o) {
  if (rec.faces.empty()) throw InputError("error map: the reconstruction has no faces");
  TriangleMesh m = truth;
  const auto d = Distances(truth.vertices, rec);
  const auto normals = VertexNormals(truth);
  const auto seen = cameras.empty() ? std::vector<int>(truth.vertices.size(), o.observed_min_views)
                                    : CamerasSeeing(truth.vertices, normals, truth, cameras);
  m.colors.resize(truth.vertices.size());
  for (std::size_t i = 0; i < truth.vertices.size(); ++i) {
    if (seen[i] < o.observed_min_views) {
      m.colors[i] = Eigen::Vector3f(0.12f, 0.16f, 0.35f);  // unobserved (linear RGB)
      continue;
    }
    // Green up to the tolerance, then yellow (2x) and red (3x and beyond).
    const double t = std::clamp((d[i] - o.tolerance_m) / (2 * o.tolerance_m), 0.0, 1.0);
    m.colors[i] = d[i] <= o.tolerance_m ? Eigen::Vector3f(0.05f, 0.6f, 0.08f)
                                        : Eigen::Vector3f(1.0f, static_cast<float>(0.85 * (1 - t)), 0.0f);
  }
  return m;
}

}  // namespace ngarig::planner
