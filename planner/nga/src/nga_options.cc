#include "ngarig/planner/nga_options.h"

#include <Eigen/LU>
#include <cmath>
#include <numbers>
#include <sstream>

namespace ngarig::planner {
namespace {

std::string Num(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

}  // namespace

double NgaOptions::FrictionConeRad() const { return std::atan(friction); }

double NgaOptions::MaxFacingRad() const {
  return max_facing_deg > 0 ? max_facing_deg * std::numbers::pi / 180.0 : FrictionConeRad();
}

void NgaOptions::Check() const {
  auto bad = [](const std::string& what) { throw NgaInputError("planner options: " + what); };
  auto range = [&](const char* name, double v, double lo, double hi, bool lo_open, bool hi_open,
                   const std::string& extra = "") {
    const bool ok = std::isfinite(v) && (lo_open ? v > lo : v >= lo) && (hi_open ? v < hi : v <= hi);
    if (!ok)
      bad(std::string(name) + " must be in " + (lo_open ? "(" : "[") + Num(lo) + ", " + Num(hi) +
          (hi_open ? ")" : "]") + ", got " + Num(v) + extra);
  };
  range("max_object_extent_m", max_object_extent_m, 0, 100, true, false);
  range("min_object_extent_m", min_object_extent_m, 0, max_object_extent_m, false, true);
  range("max_edge_m", max_edge_m, 0, 1, false, false);
  range("parallelism_deg", parallelism_deg, 0, 90, true, true);
  if (surface_smoothing < 0 || surface_smoothing > 200)
    bad("surface_smoothing must be in 0..200, got " + std::to_string(surface_smoothing));
  if (normal_smoothing < 0 || normal_smoothing > 10)
    bad("normal_smoothing must be in 0..10, got " + std::to_string(normal_smoothing));
  range("normal_radius_m", normal_radius_m, 0, 0.05, false, false, " m");
  range("pad_area_m2", pad_area_m2, 0, 1, true, true, " m^2");
  range("influence_area_power", influence_area_power, 0, 1, false, false);
  range("max_patch_radius_m", max_patch_radius_m, 0, 1, false, false);
  range("min_patch_fraction", min_patch_fraction, 0, 1, false, true);
  range("friction", friction, 0, 2, true, false);
  if (!std::isfinite(max_facing_deg) || max_facing_deg >= 90)
    bad("max_facing_deg must be < 90 (<= 0: the friction cone atan(friction)), got " + Num(max_facing_deg));
  if (!(max_opening_m > 0 && max_opening_m <= 2))
    bad("max_opening_m must be in (0, 2] m, got " + Num(max_opening_m) + " (is the unit mm?)");
  range("ill_defined_gap", ill_defined_gap, 0, 1, false, true);
  range("influent_deg", influent_deg, 0, 90, true, true);
  range("cluster_radius_m", cluster_radius_m, 0, 1, true, false);
  range("min_class_fraction", min_class_fraction, 0, 1, false, true);
  if (axes < 1 || axes > 100) bad("axes must be in 1..100, got " + std::to_string(axes));
  if (!(reducing_coefficient >= 0 && reducing_coefficient < 1))
    bad("reducing_coefficient must be in [0, 1), got " + Num(reducing_coefficient));
  range("min_remaining_weight", min_remaining_weight, 0, 1, false, true);
  if (max_iterations < 0 || max_iterations > 10000)
    bad("max_iterations must be in 0..10000 (0: 4 * axes), got " + std::to_string(max_iterations));
  range("duplicate_angle_deg", duplicate_angle_deg, 0, 90, false, false);
  range("duplicate_distance_m", duplicate_distance_m, 0, 1, false, false);
  range("ill_defined_rank_factor", ill_defined_rank_factor, 0, 1, false, false);
  range("ill_defined_ramp", ill_defined_ramp, 0, 1, false, false);
  if (partner_area_weights != 0 && partner_area_weights != 1)
    bad("partner_area_weights must be 0 or 1, got " + std::to_string(partner_area_weights));
  if (rank_failed_last != 0 && rank_failed_last != 1)
    bad("rank_failed_last must be 0 or 1, got " + std::to_string(rank_failed_last));
  range("finger_width_m", finger_width_m, 0, 0.5, true, false);
  range("finger_thickness_m", finger_thickness_m, 0, 0.5, true, false);
  range("finger_length_m", finger_length_m, 0, 1, true, false);
  range("finger_tip_beyond_m", finger_tip_beyond_m, 0, finger_length_m, false, false);
  range("plate_clearance_m", plate_clearance_m, -0.1, 0.1, false, false);
  if (closing_samples < 1 || closing_samples > 360)
    bad("closing_samples must be in 1..360, got " + std::to_string(closing_samples));
  if (position_samples < 1 || position_samples > 1000)
    bad("position_samples must be in 1..1000, got " + std::to_string(position_samples));
  if (quality_cone_edges < 3 || quality_cone_edges > 64)
    bad("quality_cone_edges must be in 3..64, got " + std::to_string(quality_cone_edges));
  range("contact_patch_radius_m", contact_patch_radius_m, 0, 0.05, false, false, " m");
  if (!robot_from_table.allFinite()) bad("robot_from_table has a non-finite entry");
  const Eigen::Matrix3d R = robot_from_table.topLeftCorner<3, 3>();
  if ((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-6 || R.determinant() < 0 ||
      (robot_from_table.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 1e-9)
    bad("robot_from_table must be a rigid transform (rotation with det +1, last row 0 0 0 1)");
}

namespace {

struct DoubleField {
  const char* name;
  double NgaOptions::*field;
};
struct IntField {
  const char* name;
  int NgaOptions::*field;
};
constexpr DoubleField kDoubles[] = {
    {"max_object_extent_m", &NgaOptions::max_object_extent_m},
    {"min_object_extent_m", &NgaOptions::min_object_extent_m},
    {"max_edge_m", &NgaOptions::max_edge_m},
    {"parallelism_deg", &NgaOptions::parallelism_deg},
    {"pad_area_m2", &NgaOptions::pad_area_m2},
    {"max_patch_radius_m", &NgaOptions::max_patch_radius_m},
    {"min_patch_fraction", &NgaOptions::min_patch_fraction},
    {"friction", &NgaOptions::friction},
    {"max_facing_deg", &NgaOptions::max_facing_deg},
    {"max_opening_m", &NgaOptions::max_opening_m},
    {"ill_defined_gap", &NgaOptions::ill_defined_gap},
    {"influent_deg", &NgaOptions::influent_deg},
    {"cluster_radius_m", &NgaOptions::cluster_radius_m},
    {"min_class_fraction", &NgaOptions::min_class_fraction},
    {"reducing_coefficient", &NgaOptions::reducing_coefficient},
    {"min_remaining_weight", &NgaOptions::min_remaining_weight},
    {"duplicate_angle_deg", &NgaOptions::duplicate_angle_deg},
    {"duplicate_distance_m", &NgaOptions::duplicate_distance_m},
    {"ill_defined_rank_factor", &NgaOptions::ill_defined_rank_factor},
    {"ill_defined_ramp", &NgaOptions::ill_defined_ramp},
    {"finger_width_m", &NgaOptions::finger_width_m},
    {"finger_thickness_m", &NgaOptions::finger_thickness_m},
    {"finger_length_m", &NgaOptions::finger_length_m},
    {"finger_tip_beyond_m", &NgaOptions::finger_tip_beyond_m},
    {"plate_clearance_m", &NgaOptions::plate_clearance_m},
    {"normal_radius_m", &NgaOptions::normal_radius_m},
    {"influence_area_power", &NgaOptions::influence_area_power},
    {"contact_patch_radius_m", &NgaOptions::contact_patch_radius_m},
};
constexpr IntField kInts[] = {
    {"surface_smoothing", &NgaOptions::surface_smoothing},
    {"normal_smoothing", &NgaOptions::normal_smoothing}, {"axes", &NgaOptions::axes},
    {"max_iterations", &NgaOptions::max_iterations},     {"closing_samples", &NgaOptions::closing_samples},
    {"rank_failed_last", &NgaOptions::rank_failed_last},
    {"position_samples", &NgaOptions::position_samples},
    {"partner_area_weights", &NgaOptions::partner_area_weights},
    {"quality_cone_edges", &NgaOptions::quality_cone_edges},
};

}  // namespace

NgaProfile NgaProfileFromName(const std::string& name) {
  if (name == "cad") return NgaProfile::kCad;
  if (name == "scan") return NgaProfile::kScan;
  throw NgaInputError("planner profile '" + name + "': expected cad or scan");
}

const char* NgaProfileName(NgaProfile p) { return p == NgaProfile::kScan ? "scan" : "cad"; }

void ApplyNgaProfile(NgaOptions& o, NgaProfile p) {
  const NgaOptions defaults;
  o.normal_radius_m = p == NgaProfile::kScan ? 0.008 : defaults.normal_radius_m;
  o.influence_area_power = p == NgaProfile::kScan ? 1.0 : defaults.influence_area_power;
  o.min_class_fraction = p == NgaProfile::kScan ? 0.002 : defaults.min_class_fraction;
}

std::vector<std::string> NgaOptionNames() {
  std::vector<std::string> names;
  for (const auto& f : kDoubles) names.emplace_back(f.name);
  for (const auto& f : kInts) names.emplace_back(f.name);
  return names;
}

double GetNgaOption(const NgaOptions& o, const std::string& name) {
  for (const auto& f : kDoubles)
    if (name == f.name) return o.*f.field;
  for (const auto& f : kInts)
    if (name == f.name) return o.*f.field;
  throw NgaInputError("planner options: no option '" + name + "'");
}

void SetNgaOption(NgaOptions& o, const std::string& name, double value) {
  for (const auto& f : kDoubles)
    if (name == f.name) {
      o.*f.field = value;
      return;
    }
  for (const auto& f : kInts)
    if (name == f.name) {
      if (!std::isfinite(value) || std::floor(value) != value || std::abs(value) > 1e9)
        throw NgaInputError("planner options: " + name + " must be a whole number, got " + Num(value));
      o.*f.field = static_cast<int>(value);
      return;
    }
  std::string known;
  for (const auto& n : NgaOptionNames()) known += (known.empty() ? "" : ", ") + n;
  throw NgaInputError("planner options: no option '" + name + "' (known: " + known + ")");
}

}  // namespace ngarig::planner
