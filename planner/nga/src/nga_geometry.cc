// Step 5 (confining: line/mesh crossings through a BVH) and step 7 (grasp checks and frames).
#include <algorithm>
#include <cstdint>
#include <cmath>
#include <limits>
#include <numeric>

#include "nga_internal.h"
#include "ngarig/planner/nga.h"

namespace ngarig::planner {

// A binary bounding-volume hierarchy over the faces (median split on the longest axis, leaves of
// up to 4 faces).
struct MeshLineCaster::Bvh {
  static constexpr int kLeaf = 8;
  struct Node {
    Eigen::Vector3d lo, hi;
    int left = -1, right = -1;  // children, or -1 for a leaf
    int begin = 0, end = 0;     // leaf: faces order[begin, end)
  };
  std::vector<Node> nodes;
  std::vector<int> order;

  // order[] is sorted along a Morton curve of the centroids: halving a range splits space, so the
  // tree is built by halving ranges, node bounds bottom-up.
  int Build(const PreparedMesh& m, int begin, int end) {
    const int id = static_cast<int>(nodes.size());
    nodes.emplace_back();
    if (end - begin <= kLeaf) {
      const auto& V = m.mesh.vertices;
      Eigen::Vector3d lo = V[m.mesh.faces[order[begin]][0]], hi = lo;
      for (int k = begin; k < end; ++k)
        for (int c = 0; c < 3; ++c) {
          lo = lo.cwiseMin(V[m.mesh.faces[order[k]][c]]);
          hi = hi.cwiseMax(V[m.mesh.faces[order[k]][c]]);
        }
      nodes[id].lo = lo;
      nodes[id].hi = hi;
      nodes[id].begin = begin;
      nodes[id].end = end;
      return id;
    }
    const int mid = (begin + end) / 2;
    const int l = Build(m, begin, mid);
    const int r = Build(m, mid, end);
    nodes[id].left = l;
    nodes[id].right = r;
    nodes[id].lo = nodes[l].lo.cwiseMin(nodes[r].lo);
    nodes[id].hi = nodes[l].hi.cwiseMax(nodes[r].hi);
    return id;
  }
};

namespace {

uint64_t Spread3(uint64_t x) {  // the low 21 bits -> every third bit
  x &= 0x1fffff;
  x = (x | x << 32) & 0x1f00000000ffffull;
  x = (x | x << 16) & 0x1f0000ff0000ffull;
  x = (x | x << 8) & 0x100f00f00f00f00full;
  x = (x | x << 4) & 0x10c30c30c30c30c3ull;
  x = (x | x << 2) & 0x1249249249249249ull;
  return x;
}

}  // namespace

MeshLineCaster::MeshLineCaster(const PreparedMesh& mesh) : mesh_(&mesh), bvh_(std::make_unique<Bvh>()) {
  const int n = static_cast<int>(mesh.mesh.faces.size());
  if (n == 0) return;
  Eigen::AlignedBox3d box;
  for (int f = 0; f < n; ++f) box.extend(mesh.centroids[f]);
  const Eigen::Vector3d lo = box.min(), size = box.sizes().cwiseMax(1e-12);
  // 39-bit Morton code above a 25-bit face index, sorted.
  std::vector<uint64_t> keyed(n);
  for (int f = 0; f < n; ++f) {
    const Eigen::Vector3d q = ((mesh.centroids[f] - lo).cwiseQuotient(size) * 8191.0).cwiseMax(0.0);
    const uint64_t code = Spread3(static_cast<uint64_t>(q.x())) | Spread3(static_cast<uint64_t>(q.y())) << 1 |
                          Spread3(static_cast<uint64_t>(q.z())) << 2;
    keyed[f] = code << 25 | static_cast<uint64_t>(f);
  }
  std::sort(keyed.begin(), keyed.end());
  bvh_->order.resize(n);
  for (int k = 0; k < n; ++k) bvh_->order[k] = static_cast<int>(keyed[k] & ((uint64_t{1} << 25) - 1));
  bvh_->nodes.reserve(2 * static_cast<std::size_t>(n) / Bvh::kLeaf * 2 + 8);
  bvh_->Build(mesh, 0, n);
}
MeshLineCaster::~MeshLineCaster() = default;
MeshLineCaster::MeshLineCaster(MeshLineCaster&&) noexcept = default;
MeshLineCaster& MeshLineCaster::operator=(MeshLineCaster&&) noexcept = default;

std::vector<MeshLineCaster::Hit> MeshLineCaster::Cast(const Eigen::Vector3d& o, const Eigen::Vector3d& d) const {
  std::vector<Hit> hits;
  if (bvh_->nodes.empty()) return hits;
  const Eigen::Vector3d inv(1.0 / d.x(), 1.0 / d.y(), 1.0 / d.z());
  auto box_hit = [&](const Bvh::Node& n) {
    double t0 = -std::numeric_limits<double>::infinity(), t1 = std::numeric_limits<double>::infinity();
    for (int k = 0; k < 3; ++k) {
      if (d[k] == 0) {
        if (o[k] < n.lo[k] || o[k] > n.hi[k]) return false;
        continue;
      }
      double a = (n.lo[k] - o[k]) * inv[k], b = (n.hi[k] - o[k]) * inv[k];
      if (a > b) std::swap(a, b);
      t0 = std::max(t0, a);
      t1 = std::min(t1, b);
      if (t0 > t1) return false;
    }
    return true;
  };
  const auto& V = mesh_->mesh.vertices;
  const auto& F = mesh_->mesh.faces;
  int stack[128];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const Bvh::Node& n = bvh_->nodes[stack[--top]];
    if (!box_hit(n)) continue;
    if (n.left >= 0) {
      stack[top++] = n.left;
      stack[top++] = n.right;
      continue;
    }
    for (int k = n.begin; k < n.end; ++k) {
      const int f = bvh_->order[k];
      // Moller-Trumbore, both sides, barycentric bounds inclusive.
      const Eigen::Vector3d& a = V[F[f][0]];
      const Eigen::Vector3d e1 = V[F[f][1]] - a, e2 = V[F[f][2]] - a;
      const Eigen::Vector3d pv = d.cross(e2);
      const double det = e1.dot(pv);
      if (std::abs(det) < 1e-300) continue;
      const double idet = 1.0 / det;
      const Eigen::Vector3d tv = o - a;
      const double u = tv.dot(pv) * idet;
      if (u < -1e-12 || u > 1 + 1e-12) continue;
      const Eigen::Vector3d qv = tv.cross(e1);
      const double v = d.dot(qv) * idet;
      if (v < -1e-12 || u + v > 1 + 1e-12) continue;
      const double t = e2.dot(qv) * idet;
      const double side = d.dot(mesh_->normals[f]);
      if (side == 0) continue;  // the line lies in the face's plane: no crossing
      hits.push_back({t, f, side < 0});
    }
  }
  std::sort(hits.begin(), hits.end(), [](const Hit& x, const Hit& y) { return x.t != y.t ? x.t < y.t : x.face < y.face; });
  // One crossing per (position, side): a line through an edge or vertex hits every face around it.
  const double eps = 1e-9 / std::max(d.norm(), 1e-300);
  std::vector<Hit> out;
  out.reserve(hits.size());
  for (const Hit& h : hits) {
    bool dup = false;
    for (auto it = out.rbegin(); it != out.rend() && h.t - it->t <= eps; ++it)
      if (it->entering == h.entering) {
        dup = true;
        break;
      }
    if (!dup) out.push_back(h);
  }
  return out;
}

namespace {

struct Interval {
  double t0, t1;
};

// Inside intervals of the line from its crossings: winding depth (entering +1, leaving -1) when
// consistent, else crossings paired in order (open or inconsistently oriented meshes).
std::vector<Interval> InsideIntervals(const std::vector<MeshLineCaster::Hit>& hits) {
  std::vector<Interval> out;
  int depth = 0;
  bool consistent = true;
  double start = 0;
  for (const auto& h : hits) {
    if (h.entering) {
      if (depth == 0) start = h.t;
      ++depth;
    } else {
      --depth;
      if (depth < 0) {
        consistent = false;
        break;
      }
      if (depth == 0) {
        if (!out.empty() && start - out.back().t1 <= 1e-9)
          out.back().t1 = h.t;  // touching pieces (a handle welded on a body)
        else
          out.push_back({start, h.t});
      }
    }
  }
  if (consistent && depth == 0) return out;
  out.clear();
  for (std::size_t k = 0; k + 1 < hits.size(); k += 2) out.push_back({hits[k].t, hits[k + 1].t});
  return out;
}

}  // namespace

std::optional<Segment> ConfineLine(const MeshLineCaster& caster, const Eigen::Vector3d& p, const Eigen::Vector3d& u) {
  const auto intervals = InsideIntervals(caster.Cast(p, u));
  const Interval* best = nullptr;
  double best_dist = std::numeric_limits<double>::infinity();
  for (const auto& iv : intervals) {
    const double dist = iv.t0 <= 0 && 0 <= iv.t1 ? 0.0 : std::min(std::abs(iv.t0), std::abs(iv.t1));
    if (dist < best_dist) {
      best_dist = dist;
      best = &iv;
    }
  }
  if (!best || best->t1 - best->t0 <= 0) return std::nullopt;
  return Segment{p + best->t0 * u, p + best->t1 * u};
}

GraspFrame TransformFrame(const GraspFrame& f, const Eigen::Matrix4d& T) {
  const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
  GraspFrame g = f;
  g.position = R * f.position + T.topRightCorner<3, 1>();
  g.approach = R * f.approach;
  g.binormal = R * f.binormal;
  g.axis = R * f.axis;
  g.orientation = Eigen::Quaterniond(R) * f.orientation;
  g.orientation.normalize();
  return g;
}

GraspChecks EvaluateGrasp(const MeshLineCaster& caster, const Eigen::Vector3d& centre, const Eigen::Vector3d& u,
                          const Eigen::Vector3d& binormal_in, const std::vector<FacingCouple>& couples,
                          const std::vector<int>& axis_couples, const NgaOptions& o, GraspFrame* frame) {
  GraspChecks g;
  const double cone = o.FrictionConeRad();
  g.friction_cone_deg = cone / detail::kDeg;
  if (!axis_couples.empty()) {
    int in = 0;
    for (int c : axis_couples) in += couples[c].alpha_rad <= cone + 1e-12;
    g.couples_in_cone_fraction = static_cast<double>(in) / static_cast<double>(axis_couples.size());
  }
  // The approach is perpendicular to the axis and the closing direction; from above when it can be.
  Eigen::Vector3d b = (binormal_in - binormal_in.dot(u) * u).normalized();
  Eigen::Vector3d a = b.cross(u);  // (a, b, u) right-handed
  if (a.z() > 1e-9 || (std::abs(a.z()) <= 1e-9 && CanonicalDirection(a) == a)) {
    a = -a;
    b = -b;
  }

  const double half = 0.5 * o.max_opening_m;
  const auto hits = caster.Cast(centre, b);
  int depth_start = 0;  // winding depth at the opened fingers' position on the -b side
  std::vector<const MeshLineCaster::Hit*> window;
  for (const auto& h : hits) {
    if (h.t < -half)
      depth_start += h.entering ? 1 : -1;
    else if (h.t <= half)
      window.push_back(&h);
  }
  int depth_end = depth_start;
  for (const auto* h : window) depth_end += h->entering ? 1 : -1;
  const auto& N = caster.mesh().normals;
  if (!window.empty() && window.front()->entering && !window.back()->entering) {
    g.contacts_found = true;
    const double ta = window.front()->t, tb = window.back()->t;
    g.contact_a = centre + ta * b;
    g.contact_b = centre + tb * b;
    g.normal_a = N[window.front()->face];
    g.normal_b = N[window.back()->face];
    g.width_m = tb - ta;
    const double ang_a = std::acos(std::clamp(-b.dot(g.normal_a), -1.0, 1.0));
    const double ang_b = std::acos(std::clamp(b.dot(g.normal_b), -1.0, 1.0));
    g.worst_contact_angle_deg = std::max(ang_a, ang_b) / detail::kDeg;
    g.force_closure = g.worst_contact_angle_deg <= g.friction_cone_deg + 1e-9;
    g.width_ok = depth_start == 0 && depth_end == 0 && g.width_m > 0 && g.width_m <= o.max_opening_m;
  }

  // Two box fingers on the contacts (or on the opening's ends when none was found).
  const Eigen::Vector3d pos = g.contacts_found ? Eigen::Vector3d(0.5 * (g.contact_a + g.contact_b)) : centre;
  const double ta = g.contacts_found ? (g.contact_a - pos).dot(b) : -half;
  const double tb = g.contacts_found ? (g.contact_b - pos).dot(b) : half;
  double min_z = std::numeric_limits<double>::infinity();
  for (int finger = 0; finger < 2; ++finger) {
    const double t_in = finger == 0 ? ta : tb;
    const double t_out = finger == 0 ? ta - o.finger_thickness_m : tb + o.finger_thickness_m;
    for (double tt : {t_in, t_out})
      for (double ww : {-0.5 * o.finger_width_m, 0.5 * o.finger_width_m})
        for (double aa : {o.finger_tip_beyond_m, o.finger_tip_beyond_m - o.finger_length_m}) {
          const Eigen::Vector3d corner = pos + tt * b + ww * u + aa * a;
          min_z = std::min(min_z, corner.z());
        }
  }
  g.hand_min_z_m = min_z;
  g.plate_clear = min_z >= o.plate_clearance_m - 1e-12;
  g.passed = g.contacts_found && g.force_closure && g.width_ok && g.plate_clear;

  if (frame) {
    frame->position = pos;
    frame->approach = a;
    frame->binormal = b;
    frame->axis = u;
    Eigen::Matrix3d R;
    R.col(0) = a;
    R.col(1) = b;
    R.col(2) = u;
    frame->orientation = Eigen::Quaterniond(R).normalized();
    frame->width_m = g.width_m;
  }
  return g;
}

}  // namespace ngarig::planner

namespace ngarig::planner {

GraspQuality ContactQuality(const GraspChecks& g, const Eigen::Vector3d& u, const NgaMeshStats& mesh,
                            const NgaOptions& o) {
  if (!g.contacts_found) return {};
  GraspQualityOptions q;
  q.friction = o.friction;
  q.cone_edges = o.quality_cone_edges;
  q.contact_patch_radius_m = o.contact_patch_radius_m;
  q.centre_of_mass = mesh.centre_of_mass;
  q.torque_length_m = mesh.max_radius_m > 0 ? mesh.max_radius_m : 1.0;
  q.axis = u;
  return FerrariCannyL1({{g.contact_a, -g.normal_a}, {g.contact_b, -g.normal_b}}, q);
}

}  // namespace ngarig::planner
