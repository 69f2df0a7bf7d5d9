// NgaPlanner::Plan: steps 1-7 and the iteration of step 6 (paper section 2.4).
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <sstream>

#include "nga_internal.h"
#include "ngarig/planner/nga.h"

namespace ngarig::planner {
namespace {

std::string Fmt(double v, int precision = 3) {
  std::ostringstream s;
  s.precision(precision);
  s << v;
  return s.str();
}

struct GraspChoice {
  GraspChecks checks;
  GraspFrame frame;
};

// Tries closing directions (by decreasing support of the class's couples) and positions along the
// segment (nearest to the class centre first); returns the first grasp passing every check, else
// the best-supported grasp at the centre.
GraspChoice ChooseGrasp(const MeshLineCaster& caster, const std::vector<FacingCouple>& couples,
                        const std::vector<double>& zeta, const AxisClass& cls, const Eigen::Vector3d& u,
                        const Segment& seg, const NgaOptions& o) {
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (int c : cls.couples) {
    const Eigen::Vector3d d = couples[c].closing - couples[c].closing.dot(u) * u;
    scatter += couples[c].weight * zeta[c] * d * d.transpose();
  }
  Eigen::Vector3d e1, e2;
  detail::PlaneBasis(u, &e1, &e2);
  // The principal closing direction within the plane perpendicular to u.
  const Eigen::Matrix2d s2{{e1.dot(scatter * e1), e1.dot(scatter * e2)}, {e2.dot(scatter * e1), e2.dot(scatter * e2)}};
  const double theta0 = 0.5 * std::atan2(2 * s2(0, 1), s2(0, 0) - s2(1, 1));
  struct Dir {
    Eigen::Vector3d b;
    double support;
  };
  std::vector<Dir> dirs;
  const int nd = o.closing_samples;
  for (int k = 0; k < nd; ++k) {
    const double th = theta0 + std::numbers::pi * k / nd;
    const Eigen::Vector3d b = std::cos(th) * e1 + std::sin(th) * e2;
    dirs.push_back({b, b.dot(scatter * b)});
  }
  std::stable_sort(dirs.begin(), dirs.end(), [](const Dir& a, const Dir& b) { return a.support > b.support; });

  const Eigen::Vector3d axis_vec = seg.b - seg.a;
  const double len = axis_vec.norm();
  const double s0 = std::clamp((cls.point - seg.a).dot(u), 0.0, len);
  std::vector<double> positions{s0};
  const int np = o.position_samples;
  std::vector<double> others;
  for (int k = 0; k < np; ++k) others.push_back(len * (k + 0.5) / np);
  std::stable_sort(others.begin(), others.end(),
                   [&](double x, double y) { return std::abs(x - s0) < std::abs(y - s0); });
  for (double s : others)
    if (std::abs(s - s0) > 1e-9) positions.push_back(s);
  if (np == 1) positions.resize(1);

  GraspChoice first;
  bool have_first = false;
  for (const Dir& d : dirs)
    for (double s : positions) {
      GraspChoice c;
      c.checks = EvaluateGrasp(caster, seg.a + s * u, u, d.b, couples, cls.couples, o, &c.frame);
      if (c.checks.passed) return c;
      if (!have_first) {
        first = c;
        have_first = true;
      }
    }
  return first;
}

bool Duplicate(const NgaAxis& a, const Eigen::Vector3d& u, const Segment& seg, const NgaOptions& o) {
  const double cos_t = std::cos(o.duplicate_angle_deg * detail::kDeg);
  if (std::abs(a.direction.dot(u)) < cos_t) return false;
  const Eigen::Vector3d mid = 0.5 * (seg.a + seg.b);
  const double dist = (mid - a.point).cross(a.direction).norm();
  return dist <= o.duplicate_distance_m;
}

}  // namespace

NgaPlanner::NgaPlanner(NgaOptions options) : options_(std::move(options)) { options_.Check(); }

NgaResult NgaPlanner::Plan(const TriangleMesh& mesh) const {
  detail::Stopwatch sw;
  PreparedMesh p = PrepareMesh(mesh, options_);
  const double prep_ms = sw.Lap();
  NgaResult r = Plan(p);
  r.timings.prepare_ms = prep_ms;
  r.timings.total_ms += prep_ms;
  return r;
}

NgaResult NgaPlanner::Plan(const PreparedMesh& p) const {
  const NgaOptions& o = options_;
  detail::Stopwatch sw, total;
  NgaResult r;
  r.mesh = p.stats;
  r.warnings = p.warnings;
  r.surfaces = BuildMegaSurfaces(p, o);
  r.timings.surfaces_ms = sw.Lap();
  r.couples = FindFacingCouples(r.surfaces, o);
  r.timings.couples_ms = sw.Lap();
  const MeshLineCaster caster(p);
  r.timings.index_ms = sw.Lap();

  auto warn = [&](const std::string& w) {
    spdlog::warn("planner: {}", w);
    r.warnings.push_back(w);
  };
  r.influence.assign(r.couples.size(), 1.0);
  if (r.couples.empty()) {
    warn("no facing couples: no two surfaces face each other within the friction cone (" +
         Fmt(o.MaxFacingRad() / detail::kDeg) + " deg) closer than the maximum opening (" +
         Fmt(o.max_opening_m * 1000) + " mm); the object is too large for the gripper or has no opposite faces");
    r.timings.total_ms = total.Lap();
    return r;
  }
  double w0 = 0;
  for (const auto& c : r.couples) w0 += c.weight;

  std::vector<NgaAxis> found;
  bool isotropic = false;  // the object as a whole prefers no direction (sphere, cube)
  double first_spread = 1;  // the first solve's (l3 - l1) / l3
  // When the first solve is undetermined within a plane (a plate), every later direction in that
  // plane is another member of the same undetermined family.
  std::vector<Eigen::Vector3d> free_planes;
  double first_gap = 1;     // the first solve's eigen-gap (the free plane's definiteness)
  const double sin_infl = std::sin(o.influent_deg * detail::kDeg);
  const int max_it = o.max_iterations > 0 ? o.max_iterations : 4 * o.axes;
  // The panel is full when it holds K axes (K passing axes with rank_failed_last).
  auto full = [&] {
    const auto n = o.rank_failed_last ? std::count_if(found.begin(), found.end(), [](const NgaAxis& a) { return a.checks.passed; })
                                      : static_cast<std::ptrdiff_t>(found.size());
    return n >= o.axes;
  };
  for (int it = 0; it < max_it && !full(); ++it) {
    NgaIteration rec;
    rec.solution = SolveCriterion(r.couples, r.influence, o);
    if (rec.solution.total_weight <= 0) break;
    const Eigen::Vector3d u = rec.solution.direction;
    if (it == 0) {
      const Eigen::Vector3d& ev = rec.solution.eigenvalues;
      first_spread = ev[2] > 0 ? (ev[2] - ev[0]) / ev[2] : 0.0;
      isotropic = ev[2] <= 0 || first_spread < o.ill_defined_gap;
      first_gap = rec.solution.eigen_gap;
    }
    const bool in_free_plane = std::any_of(free_planes.begin(), free_planes.end(),
                                           [&](const Eigen::Vector3d& n) { return std::abs(n.dot(u)) <= sin_infl; });
    // The rank weight, continuous in what the flags threshold: the direction's own gap, the object's
    // spread and (for a free plane) the first gap or the angle out of the plane, whichever is larger.
    double definite = std::min(DefinitenessRamp(rec.solution.eigen_gap, o.ill_defined_gap, o.ill_defined_ramp),
                               DefinitenessRamp(first_spread, o.ill_defined_gap, o.ill_defined_ramp));
    for (const Eigen::Vector3d& n : free_planes)
      definite = std::min(definite, std::max(DefinitenessRamp(first_gap, o.ill_defined_gap, o.ill_defined_ramp),
                                             DefinitenessRamp(std::abs(n.dot(u)), sin_infl, o.ill_defined_ramp)));
    // Only the first solve speaks for the object as a whole (a plate: free within its plane).
    if (it == 0 && rec.solution.ill_defined && rec.solution.free_plane_normal.squaredNorm() > 0)
      free_planes.push_back(rec.solution.free_plane_normal);
    const Positioning pos = PositionAxes(r.surfaces, r.couples, r.influence, u, o);
    rec.influent = static_cast<int>(pos.influent.size());
    rec.classes = static_cast<int>(pos.classes.size());
    rec.dropped_classes = pos.dropped_classes;
    for (const AxisClass& cls : pos.classes) {
      const auto seg = ConfineLine(caster, cls.point, u);
      if (!seg) {
        ++rec.unconfined;
        continue;
      }
      if (std::any_of(found.begin(), found.end(), [&](const NgaAxis& a) { return Duplicate(a, u, *seg, o); })) {
        ++rec.duplicates;
        continue;
      }
      NgaAxis ax;
      ax.iteration = it;
      ax.direction = u;
      ax.point = cls.point;
      ax.segment = *seg;
      ax.score_m2 = cls.effective_area_m2;
      ax.area_m2 = cls.area_m2;
      ax.weight = cls.weight;
      ax.eigen_gap = rec.solution.eigen_gap;
      ax.ill_defined = rec.solution.ill_defined || isotropic || in_free_plane;
      ax.rank_weight = o.ill_defined_rank_factor + (1 - o.ill_defined_rank_factor) * definite;
      ax.couples = cls.couples;
      GraspChoice g = ChooseGrasp(caster, r.couples, r.influence, cls, u, *seg, o);
      ax.checks = g.checks;
      ax.table = g.frame;
      ax.robot = TransformFrame(g.frame, o.robot_from_table);
      if (ax.ill_defined) {
        std::string w = "the direction is ill-defined: ";
        if (isotropic)
          w += "the object as a whole prefers no direction (first eigen-spread (l3 - l1) / l3 below " +
               Fmt(o.ill_defined_gap) + ": a sphere- or cube-like object)";
        else if (!rec.solution.ill_defined)
          w += "it lies in the plane within which the object's first, ill-defined axis was free to turn";
        else if (rec.solution.free_plane_normal.squaredNorm() > 0)
          w += "eigen-gap " + Fmt(ax.eigen_gap) + " < " + Fmt(o.ill_defined_gap) +
               ", any direction perpendicular to the closing direction fits (a single couple or a flat part)";
        else
          w += "eigen-gap " + Fmt(ax.eigen_gap) + " < " + Fmt(o.ill_defined_gap) +
               ", every direction fits about as well here";
        ax.warnings.push_back(w);
      }
      if (!ax.checks.passed) {
        std::string w = "no grasp along this axis passed every check:";
        if (!ax.checks.contacts_found) w += " no contacts found;";
        if (ax.checks.contacts_found && !ax.checks.force_closure)
          w += " contact angle " + Fmt(ax.checks.worst_contact_angle_deg) + " deg outside the friction cone;";
        if (ax.checks.contacts_found && !ax.checks.width_ok) w += " wider than the opening;";
        if (!ax.checks.plate_clear) w += " the fingers hit the plate;";
        w.pop_back();
        ax.warnings.push_back(w);
      }
      found.push_back(std::move(ax));
      ++rec.axes_added;
    }
    for (int c : pos.influent) r.influence[c] *= o.reducing_coefficient;
    double rest = 0;
    for (std::size_t k = 0; k < r.couples.size(); ++k) rest += r.couples[k].weight * r.influence[k];
    rec.remaining_weight = rest / w0;
    // No couple of any weight supports the direction: the remaining couples agree on no axis.
    const bool stalled = pos.influent_weight < 0.01 * rec.solution.total_weight;
    r.iterations.push_back(rec);
    if (stalled || rec.remaining_weight < o.min_remaining_weight) break;
  }

  auto key = [](const NgaAxis& a) { return a.score_m2 * a.rank_weight; };
  std::stable_sort(found.begin(), found.end(), [&](const NgaAxis& a, const NgaAxis& b) {
    if (o.rank_failed_last && a.checks.passed != b.checks.passed) return a.checks.passed;
    return key(a) > key(b);
  });
  if (static_cast<int>(found.size()) > o.axes) found.resize(o.axes);
  for (std::size_t k = 0; k < found.size(); ++k) found[k].rank = static_cast<int>(k) + 1;
  r.timings.iterations_ms = sw.Lap();
  // Grasp quality of the panel's axes only (reported, not ranked by: ~0.5 ms each).
  for (NgaAxis& a : found) a.checks.epsilon = ContactQuality(a.checks, a.direction, p.stats, o).epsilon;
  r.timings.quality_ms = sw.Lap();
  r.axes = std::move(found);
  if (r.axes.empty())
    warn("the criterion found directions but no axis could be positioned inside the object");
  else if (r.axes.front().ill_defined)
    warn("the first axis is ill-defined (eigen-gap " + Fmt(r.axes.front().eigen_gap) +
         "): the object has no preferred grasping direction (sphere, plate or a single couple)");
  r.timings.total_ms = total.Lap();
  return r;
}

}  // namespace ngarig::planner
