#include "ngarig/planner/nga_options.h"

#include "ngarig/util/option_table.h"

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

using O = NgaOptions;

// In the order the names were listed before the table (run.json's and the recorded commands' order).
std::vector<NgaOptionField> MakeFields() {
  return {
      util::NumberOption<O>("max_object_extent_m", util::Field(&O::max_object_extent_m), "m", "a larger bounding-box side is rejected (a mesh in mm?)"),
      util::NumberOption<O>("min_object_extent_m", util::Field(&O::min_object_extent_m), "m", "a smaller largest side is rejected (a mesh in km?)"),
      util::NumberOption<O>("max_edge_m", util::Field(&O::max_edge_m), "m", "longer edges are split before the growth (0: off)"),
      util::NumberOption<O>("parallelism_deg", util::Field(&O::parallelism_deg), "deg", "a face's normal within this of its mega-surface's mean normal"),
      util::NumberOption<O>("pad_area_m2", util::Field(&O::pad_area_m2), "m^2", "a mega-surface's area cap: one finger pad"),
      util::NumberOption<O>("max_patch_radius_m", util::Field(&O::max_patch_radius_m), "m",
          "a mega-surface's faces within this of its seed (0: 1.2 sqrt(pad_area_m2 / pi))"),
      util::NumberOption<O>("min_patch_fraction", util::Field(&O::min_patch_fraction), "fraction",
          "smaller regions (of pad_area_m2) merged into the most parallel neighbour"),
      util::NumberOption<O>("friction", util::Field(&O::friction), "", "Coulomb friction mu of the finger pads"),
      util::NumberOption<O>("max_facing_deg", util::Field(&O::max_facing_deg), "deg", "alpha_max, couples facing within it (<= 0: atan(friction))"),
      util::NumberOption<O>("max_opening_m", util::Field(&O::max_opening_m), "m", "d_max, the gripper's maximum opening"),
      util::NumberOption<O>("ill_defined_gap", util::Field(&O::ill_defined_gap), "fraction",
          "relative eigen-gap below which an axis is flagged ill-defined (and the object isotropic)"),
      util::NumberOption<O>("influent_deg", util::Field(&O::influent_deg), "deg", "a couple supports an axis within this of its grasping plane"),
      util::NumberOption<O>("cluster_radius_m", util::Field(&O::cluster_radius_m), "m", "grid cell of the influent couples' midpoints' classes"),
      util::NumberOption<O>("min_class_fraction", util::Field(&O::min_class_fraction), "fraction", "classes below this of the influent weight give no axis"),
      util::NumberOption<O>("reducing_coefficient", util::Field(&O::reducing_coefficient), "fraction", "an axis's couples' influence multiplied by this"),
      util::NumberOption<O>("min_remaining_weight", util::Field(&O::min_remaining_weight), "fraction", "the iteration stops below this remaining weight"),
      util::NumberOption<O>("duplicate_angle_deg", util::Field(&O::duplicate_angle_deg), "deg", "a new axis within this angle ..."),
      util::NumberOption<O>("duplicate_distance_m", util::Field(&O::duplicate_distance_m), "m", "... and this distance of a panel axis is a duplicate"),
      util::NumberOption<O>("ill_defined_rank_factor", util::Field(&O::ill_defined_rank_factor), "fraction",
          "an ill-defined axis ranks by this share of its score (1: ignore, 0: last)"),
      util::NumberOption<O>("ill_defined_ramp", util::Field(&O::ill_defined_ramp), "fraction",
          "the rank weight ramps over ill_defined_gap x (1 -+ this) (0: a step)"),
      util::NumberOption<O>("finger_width_m", util::Field(&O::finger_width_m), "m", "finger box: width along the axis"),
      util::NumberOption<O>("finger_thickness_m", util::Field(&O::finger_thickness_m), "m", "finger box: thickness along the closing direction"),
      util::NumberOption<O>("finger_length_m", util::Field(&O::finger_length_m), "m", "finger box: length along the approach direction"),
      util::NumberOption<O>("finger_tip_beyond_m", util::Field(&O::finger_tip_beyond_m), "m", "the fingertip reaches this past the contact line"),
      util::NumberOption<O>("plate_clearance_m", util::Field(&O::plate_clearance_m), "m", "the hand stays this high above the plate top"),
      util::NumberOption<O>("normal_radius_m", util::Field(&O::normal_radius_m), "m", "growth normals averaged over this radius (0: per face)"),
      util::NumberOption<O>("influence_area_power", util::Field(&O::influence_area_power), "", "a mega-surface's influence (area / pad)^p (0: the paper)"),
      util::NumberOption<O>("contact_patch_radius_m", util::Field(&O::contact_patch_radius_m), "m",
          "soft-finger patch radius of the grasp quality epsilon (0: point contacts)"),
      util::IntegerOption<O>("surface_smoothing", util::Field(&O::surface_smoothing), "passes", "Taubin smoothing of the vertices first (0: off)"),
      util::IntegerOption<O>("normal_smoothing", util::Field(&O::normal_smoothing), "passes", "1-ring normal averaging before the growth (0: off)"),
      util::IntegerOption<O>("axes", util::Field(&O::axes), "axes", "K, the size of the ranked panel"),
      util::IntegerOption<O>("max_iterations", util::Field(&O::max_iterations), "solves", "criterion solves at most (0: 4 x axes)"),
      util::IntegerOption<O>("closing_samples", util::Field(&O::closing_samples), "directions", "closing directions tried around the axis"),
      util::IntegerOption<O>("rank_failed_last", util::Field(&O::rank_failed_last), "0 or 1",
          "axes failing the grasp checks rank after passing ones, K counts passing ones (0: the paper)"),
      util::IntegerOption<O>("position_samples", util::Field(&O::position_samples), "positions", "grasp positions tried along the confined segment"),
      util::IntegerOption<O>("partner_area_weights", util::Field(&O::partner_area_weights), "0 or 1",
          "eq. (3) normalised by the partners' area, not their number (0: the paper)"),
      util::IntegerOption<O>("quality_cone_edges", util::Field(&O::quality_cone_edges), "edges", "friction cone edges of the grasp quality epsilon"),
  };
}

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

const std::vector<NgaOptionField>& NgaOptionFields() {
  static const std::vector<NgaOptionField> fields = MakeFields();
  return fields;
}

std::vector<std::string> NgaOptionNames() {
  std::vector<std::string> names;
  for (const auto& f : NgaOptionFields()) names.push_back(f.key);
  return names;
}

double GetNgaOption(const NgaOptions& o, const std::string& name) {
  const NgaOptionField* f = util::FindOption(NgaOptionFields(), name);
  if (!f) throw NgaInputError("planner options: no option '" + name + "'");
  return util::ParseOptionNumber(f->get(o));
}

void SetNgaOption(NgaOptions& o, const std::string& name, double value) {
  const NgaOptionField* f = util::FindOption(NgaOptionFields(), name);
  if (!f)
    throw NgaInputError("planner options: no option '" + name + "' (known: " + util::OptionKeys(NgaOptionFields()) + ")");
  if (f->kind == "integer" && (!std::isfinite(value) || std::floor(value) != value || std::abs(value) > 1e9))
    throw NgaInputError("planner options: " + name + " must be a whole number, got " + Num(value));
  try {
    f->set(o, f->kind == "integer" ? std::to_string(static_cast<long long>(value)) : util::FormatOptionNumber(value));
  } catch (const util::InputError& e) {
    throw NgaInputError("planner options: " + name + ": " + e.what());
  }
}

}  // namespace ngarig::planner
