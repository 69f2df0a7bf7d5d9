#include "ngarig/planner/nga_json.h"
#include "ngarig/util/atomic_write.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <fstream>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <vector>

#include "nga_internal.h"

namespace ngarig::planner {
namespace {

using nlohmann::json;

// Couples listed per axis in axes.json: the largest by area. A scanned mesh's axis has tens of
// thousands (a 116 k-triangle reconstruction made a 33 MB file listing them all); the count and
// the total area are always complete.
constexpr std::size_t kListedCouples = 256;

// Rounded to 1e-9 (a nanometre, a square nanometre...) so the file stays readable.
double R(double v, double q = 1e-9) { return std::round(v / q) * q; }
json V(const Eigen::Vector3d& v) { return json::array({R(v.x()), R(v.y()), R(v.z())}); }

json Frame(const GraspFrame& f) {
  return {{"position", V(f.position)},
          {"approach", V(f.approach)},
          {"binormal", V(f.binormal)},
          {"axis", V(f.axis)},
          {"orientation_xyzw",
           json::array({R(f.orientation.x()), R(f.orientation.y()), R(f.orientation.z()), R(f.orientation.w())})},
          {"width_m", R(f.width_m)}};
}

json Options(const NgaOptions& o) {
  const Eigen::Matrix4d& T = o.robot_from_table;
  json rft = {{"R", json::array()}, {"t", json::array()}};
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) rft["R"].push_back(T(r, c));
    rft["t"].push_back(T(r, 3));
  }
  return {{"max_object_extent_m", o.max_object_extent_m},
          {"min_object_extent_m", o.min_object_extent_m},
          {"max_edge_m", o.max_edge_m},
          {"parallelism_deg", o.parallelism_deg},
          {"surface_smoothing", o.surface_smoothing},
          {"normal_smoothing", o.normal_smoothing},
          {"normal_radius_m", o.normal_radius_m},
          {"pad_area_m2", o.pad_area_m2},
          {"influence_area_power", o.influence_area_power},
          {"partner_area_weights", o.partner_area_weights},
          {"max_patch_radius_m", o.max_patch_radius_m > 0 ? o.max_patch_radius_m
                                                          : 1.2 * std::sqrt(o.pad_area_m2 / std::numbers::pi)},
          {"min_patch_fraction", o.min_patch_fraction},
          {"friction", o.friction},
          {"max_facing_deg", o.MaxFacingRad() / detail::kDeg},
          {"max_opening_m", o.max_opening_m},
          {"ill_defined_gap", o.ill_defined_gap},
          {"influent_deg", o.influent_deg},
          {"cluster_radius_m", o.cluster_radius_m},
          {"min_class_fraction", o.min_class_fraction},
          {"axes", o.axes},
          {"reducing_coefficient", o.reducing_coefficient},
          {"min_remaining_weight", o.min_remaining_weight},
          {"max_iterations", o.max_iterations > 0 ? o.max_iterations : 4 * o.axes},
          {"duplicate_angle_deg", o.duplicate_angle_deg},
          {"duplicate_distance_m", o.duplicate_distance_m},
          {"ill_defined_rank_factor", o.ill_defined_rank_factor},
          {"ill_defined_ramp", o.ill_defined_ramp},
          {"rank_failed_last", o.rank_failed_last},
          {"finger_width_m", o.finger_width_m},
          {"finger_thickness_m", o.finger_thickness_m},
          {"finger_length_m", o.finger_length_m},
          {"finger_tip_beyond_m", o.finger_tip_beyond_m},
          {"plate_clearance_m", o.plate_clearance_m},
          {"closing_samples", o.closing_samples},
          {"position_samples", o.position_samples},
          {"quality_cone_edges", o.quality_cone_edges},
          {"contact_patch_radius_m", o.contact_patch_radius_m},
          {"robot_from_table", rft}};
}

}  // namespace

std::string AxesToJson(const NgaResult& r, const NgaOptions& o, const AxesJsonContext& ctx) {
  json j;
  j["format"] = "ngarig-axes";
  j["version"] = kAxesFormatVersion;
  j["generator"] = ctx.generator;
  j["source"] = {{"mesh", ctx.mesh_path}, {"session", ctx.session}, {"mesh_unit", ctx.mesh_unit}};
  j["frame"] = "table";
  j["units"] = {{"length", "m"}, {"area", "m^2"}, {"angle", "deg"}};
  j["options"] = Options(o);
  const NgaMeshStats& m = r.mesh;
  j["mesh"] = {{"input_vertices", m.input_vertices},
               {"input_faces", m.input_faces},
               {"faces", m.faces},
               {"vertices_welded", m.vertices_welded},
               {"degenerate_removed", m.degenerate_removed},
               {"edge_splits", m.edge_splits},
               {"boundary_edges", m.boundary_edges},
               {"nonmanifold_edges", m.nonmanifold_edges},
               {"misoriented_edges", m.misoriented_edges},
               {"components", m.components},
               {"closed", m.closed},
               {"manifold", m.manifold},
               {"oriented", m.oriented},
               {"flipped", m.flipped},
               {"area_m2", R(m.area_m2, 1e-12)},
               {"volume_m3", R(m.volume_m3, 1e-15)},
               {"bbox", {{"min", V(m.box_min)}, {"max", V(m.box_max)}}},
               {"centre_of_mass", V(m.centre_of_mass)},
               {"max_radius_m", R(m.max_radius_m)}};
  // What checks.epsilon was computed with, so a controller (or another tool) can rebuild the
  // primitive wrenches from the contacts (ngarig/planner/grasp_quality.h, docs/nga.md).
  j["grasp_quality"] = {{"method", "ferrari_canny_l1"},
                        {"friction", o.friction},
                        {"cone_edges", o.quality_cone_edges},
                        {"contact_patch_radius_m", o.contact_patch_radius_m},
                        {"torque_origin", V(m.centre_of_mass)},
                        {"torque_length_m", R(m.max_radius_m > 0 ? m.max_radius_m : 1.0)}};
  j["summary"] = {{"surfaces", r.surfaces.size()},
                  {"couples", r.couples.size()},
                  {"iterations", r.iterations.size()},
                  {"axes", r.axes.size()}};
  j["iterations"] = json::array();
  for (const auto& it : r.iterations)
    j["iterations"].push_back({{"direction", V(it.solution.direction)},
                               {"eigenvalues", V(it.solution.eigenvalues)},
                               {"eigen_gap", R(it.solution.eigen_gap)},
                               {"ill_defined", it.solution.ill_defined},
                               {"influent", it.influent},
                               {"classes", it.classes},
                               {"dropped_classes", it.dropped_classes},
                               {"axes_added", it.axes_added},
                               {"duplicates", it.duplicates},
                               {"unconfined", it.unconfined},
                               {"remaining_weight", R(it.remaining_weight)}});
  j["axes"] = json::array();
  for (const auto& a : r.axes) {
    const GraspChecks& c = a.checks;
    std::vector<int> listed(a.couples.begin(), a.couples.end());
    const std::size_t n_listed = std::min(listed.size(), kListedCouples);
    std::partial_sort(listed.begin(), listed.begin() + static_cast<std::ptrdiff_t>(n_listed), listed.end(), [&](int x, int y) {
      return r.couples[x].area_m2 > r.couples[y].area_m2 || (r.couples[x].area_m2 == r.couples[y].area_m2 && x < y);
    });
    listed.resize(n_listed);
    double couples_area = 0;
    for (int id : a.couples) couples_area += r.couples[id].area_m2;
    json ids = json::array(), areas = json::array();
    for (int id : listed) {
      ids.push_back(id);
      areas.push_back(R(r.couples[id].area_m2, 1e-10));
    }
    json ja = {{"rank", a.rank},
               {"score_m2", R(a.score_m2, 1e-10)},
               {"rank_weight", R(a.rank_weight, 1e-6)},
               {"area_m2", R(a.area_m2, 1e-10)},
               {"weight", R(a.weight, 1e-12)},
               {"iteration", a.iteration},
               {"point", V(a.point)},
               {"direction", V(a.direction)},
               {"segment", {{"a", V(a.segment.a)}, {"b", V(a.segment.b)}, {"length_m", R(a.segment.length())}}},
               {"width_m", R(c.width_m)},
               {"eigen_gap", R(a.eigen_gap)},
               {"ill_defined", a.ill_defined},
               {"checks",
                {{"passed", c.passed},
                 {"contacts_found", c.contacts_found},
                 {"force_closure", c.force_closure},
                 {"worst_contact_angle_deg", R(c.worst_contact_angle_deg, 1e-6)},
                 {"friction_cone_deg", R(c.friction_cone_deg, 1e-6)},
                 {"couples_in_cone_fraction", R(c.couples_in_cone_fraction, 1e-6)},
                 {"width_ok", c.width_ok},
                 {"width_m", R(c.width_m)},
                 {"plate_clear", c.plate_clear},
                 {"hand_min_z_m", R(c.hand_min_z_m)},
                 {"epsilon", R(c.epsilon, 1e-9)},
                 {"contacts",
                  json::array({{{"point", V(c.contact_a)}, {"normal", V(c.normal_a)}},
                               {{"point", V(c.contact_b)}, {"normal", V(c.normal_b)}}})}}},
               {"grasp", {{"table", Frame(a.table)}, {"robot", Frame(a.robot)}}},
               {"couples",
                {{"count", a.couples.size()},
                 {"area_m2", R(couples_area, 1e-10)},
                 {"listed", n_listed},
                 {"ids", ids},
                 {"areas_m2", areas}}},
               {"warnings", a.warnings}};
    j["axes"].push_back(std::move(ja));
  }
  j["warnings"] = r.warnings;
  const NgaTimings& t = r.timings;
  j["timings_ms"] = {{"prepare", R(t.prepare_ms, 1e-3)},   {"surfaces", R(t.surfaces_ms, 1e-3)},
                     {"couples", R(t.couples_ms, 1e-3)},   {"index", R(t.index_ms, 1e-3)},
                     {"iterations", R(t.iterations_ms, 1e-3)}, {"quality", R(t.quality_ms, 1e-3)},
                     {"total", R(t.total_ms, 1e-3)}};
  return j.dump(2) + "\n";
}

void WriteAxesJson(const std::filesystem::path& path, const NgaResult& r, const NgaOptions& o,
                   const AxesJsonContext& ctx) {
  const std::string text = AxesToJson(r, o, ctx);
  if (path.has_parent_path()) std::filesystem::create_directories(path.parent_path());
  util::WriteFileAtomic(path, text);  // a controller polling axes.json never reads half of it
}

}  // namespace ngarig::planner
