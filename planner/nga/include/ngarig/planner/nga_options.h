#pragma once
// Options of the Natural Grasping Axis planner (paper section 2, docs/nga.md). Lengths in metres,
// angles in degrees, areas in square metres. Every constant of the method is here.
#include "ngarig/util/input_error.h"
#include "ngarig/util/option_table.h"
#include <Eigen/Core>
#include <stdexcept>
#include <string>
#include <vector>

namespace ngarig::planner {

// Bad planner options or an unusable input mesh (exit code 2 in the CLI). The message names what
// was wrong and what to do.
using NgaInputError = util::InputError;  // ngarig/util/input_error.h: the one InputError

struct NgaOptions {
  // ---- input checks and preparation -------------------------------------------------------
  double max_object_extent_m = 2.0;   // larger bounding-box side: rejected (a mesh in millimetres?)
  double min_object_extent_m = 0.002; // smaller largest side: rejected (a mesh in kilometres?)
  // Edges longer than this are split (conforming bisection) before the mega-surfaces are grown, so
  // large flat triangles (a 12-triangle box) become finger-sized pieces. 0 disables. Default 10 mm.
  double max_edge_m = 0.01;
  // Taubin lambda|mu smoothing passes (planner/mesh.h TaubinSmooth) applied to the vertex positions
  // before anything else, so that a reconstructed (marching-cubes) mesh's voxel staircase does not
  // break smooth surfaces into slivers of scattered normals. Harmless on smooth CAD meshes (a few
  // tenths of a millimetre of change on the teapot). 0 disables; 0..200.
  int surface_smoothing = 0;

  // ---- step 1: mega-surfaces ----------------------------------------------------------------
  double parallelism_deg = 15.0;     // max angle of a triangle's normal to the region's mean normal
  // Passes of 1-ring normal averaging (across edges sharper than parallelism_deg never) before the
  // growth, so that scanned meshes' noisy normals do not break smooth surfaces into slivers. 0..10.
  int normal_smoothing = 0;
  // Growth normals at the finger-pad scale: each face's normal replaced, for the growth only, by the
  // area-weighted mean normal of the faces within this distance of it that face the same half-space
  // (so a box's 90-degree edges stay sharp and the far side of a thin part never counts). On a
  // reconstructed mesh the carving leaves millimetre lumps a few centimetres wide that otherwise
  // cut a smooth surface into thousands of slivers. 0 (default) disables; 0..0.05 m. The scan
  // profile (`ngarig plan SESSION`, docs/nga.md) uses 0.008.
  double normal_radius_m = 0.0;
  double pad_area_m2 = 0.02 * 0.02;  // region area cap: one finger pad, about 20 mm x 20 mm
  // Region size cap: triangle centroids within this distance of the seed's, so that on thin curved
  // parts (a handle) regions stay finger-sized instead of growing into long strips. 0 (default):
  // 1.2 * sqrt(pad_area_m2 / pi), 13.5 mm for the default pad (a 400 mm^2 disc has radius 11.3 mm).
  double max_patch_radius_m = 0.0;
  // Regions smaller than this fraction of pad_area_m2 left between full ones are merged into the
  // most parallel neighbouring region (within parallelism_deg), if any. [0, 1).
  double min_patch_fraction = 0.25;

  // Initial influence of a mega-surface in eq. (3): zeta_i = (S_i / pad_area_m2)^p. 0 (default, the
  // paper): every mega-surface counts once, so a region cut into many small surfaces weighs more
  // than the same area in one piece. 1: proportional to its area, so the criterion no longer depends
  // on how the surface was cut (the scan profile). [0, 1].
  double influence_area_power = 0.0;
  // How eq. (3)'s inner sum over a mega-surface's partners is normalised. 0 (default, the paper): by
  // their number N_i, so a surface facing many small partners weighs as much as one facing one large
  // one, and the criterion follows how the far side was cut (a UV sphere's pole fans, issue #18). 1:
  // by their area sum_j S_j, the area-weighted mean of (u' d_ij)^2 over what surface i faces. With
  // influence_area_power 1 (the scan profile) this makes every sphere tessellation of
  // tests/planner/nga_tessellation_test.cc ill-defined, but it tilts the teapot's body axis (2.2 deg
  // on the true mesh, 6.8 on a reconstruction, against 0.4 and 1.3): not the default (docs/nga.md,
  // "Tessellation"). 0 or 1.
  int partner_area_weights = 0;

  // ---- step 2: facing couples (eq. 2) --------------------------------------------------------
  double friction = 0.5;           // Coulomb friction mu of the finger pads
  // alpha_max of eq. (2): couples with alpha_ij <= alpha_max face each other. <= 0 (default): the
  // friction cone half-angle atan(mu) (26.57 deg at mu = 0.5), the antipodal condition.
  double max_facing_deg = 0.0;
  double max_opening_m = 0.25;     // d_max, the gripper's maximum opening: ||p_ij|| < d_max

  // ---- step 3: the criterion (eq. 3) --------------------------------------------------------
  // Relative eigen-gap (lambda2 - lambda1) / lambda3 of M below which u* is undetermined within a
  // plane (single couple, sphere, flat plate): the axis is flagged ill_defined. [0, 1).
  // Also: when the first solve's (lambda3 - lambda1) / lambda3 is below it, the object as a whole
  // prefers no direction (sphere, cube) and every axis of the panel is flagged.
  double ill_defined_gap = 0.1;

  // ---- step 4: positioning ------------------------------------------------------------------
  // A couple supports u* (is influent) when the angle between u* and its local grasping plane is at
  // most this: |u*.d_ij| <= sin(influent_deg).
  double influent_deg = 10.0;
  // Midpoints of the influent couples, projected on the plane perpendicular to u*, are clustered
  // on a grid of this cell size (connected occupied cells form one class).
  double cluster_radius_m = 0.01;
  // Classes holding less than this fraction of the direction's influent weight give no axis.
  double min_class_fraction = 0.01;

  // ---- step 6: iteration -------------------------------------------------------------------
  int axes = 6;                       // K, the size of the ranked panel (1..100)
  double reducing_coefficient = 0.1;  // zeta of the couples that produced an axis is multiplied by it
  // Stop when the remaining weight sum(zeta w) / sum(w) falls below this. [0, 1).
  double min_remaining_weight = 0.02;
  int max_iterations = 0;             // criterion solves at most; 0: 4 * axes
  // A new axis within this angle and distance of one already in the panel is a duplicate (its
  // couples are still reduced).
  double duplicate_angle_deg = 10.0;
  double duplicate_distance_m = 0.01;
  // Ranking: by score (the area that generated the axis, discounted by the influence already used
  // by earlier axes), an ill-defined axis's score multiplied by this (its direction is only one
  // choice within a plane). 1: ignore definiteness; 0: ill-defined axes last. [0, 1].
  double ill_defined_rank_factor = 0.5;
  // The rank weight goes from ill_defined_rank_factor to 1 continuously: linearly while the axis's
  // eigen-gap (and the object's first spread, and the axis's angle out of a free plane) rises from
  // ill_defined_gap * (1 - ramp) to ill_defined_gap * (1 + ramp), so an axis whose gap sits at the
  // threshold cannot jump between ranks on a difference far below the mesh's accuracy (docs/nga.md,
  // "Where the order jumps"). The ill_defined flag keeps the plain threshold. 0: the step at
  // ill_defined_gap (the rule before). [0, 1].
  double ill_defined_ramp = 0.5;
  // 1 (default): axes that fail the grasp checks (step 7) are ranked after every axis that passes,
  // and the panel's K counts passing axes: the iteration goes on while fewer than K pass, so a panel
  // of K holds K graspable axes when the object has them (the failing ones fill the remaining places
  // only). 0: the paper's ranking by score alone, K counting every axis. 0 or 1.
  int rank_failed_last = 1;

  // ---- step 7: grasp checks and frames ------------------------------------------------------
  // Hand model: two box fingers. width along the axis u, thickness along the closing direction,
  // length along the approach direction; the fingertip reaches tip_beyond past the contact line.
  double finger_width_m = 0.02;
  double finger_thickness_m = 0.01;
  double finger_length_m = 0.05;
  double finger_tip_beyond_m = 0.01;
  double plate_clearance_m = 0.0;  // the hand must stay at z >= this above the plate top (z = 0)
  // Grasp search: closing directions tried in the plane perpendicular to u (over 180 deg), and
  // positions tried along the confined segment, nearest to the class centre first.
  int closing_samples = 12;
  int position_samples = 9;
  // Grasp quality (ngarig/planner/grasp_quality.h, docs/nga.md "Grasp quality"): each axis's grasp
  // carries the Ferrari–Canny epsilon (L1) of its two contacts under `friction`, the cones
  // linearised with this many edges (3..64), soft fingers with this contact patch radius (the
  // torsional friction a two-finger grasp needs: 0 = point contacts, epsilon 0 for every two-finger
  // grasp; 0..0.05 m). Reported only: it does not change the panel.
  int quality_cone_edges = 8;
  double contact_patch_radius_m = 0.005;
  // The robot's base frame: x_robot = robot_from_table * x_table (rigid, 4 x 4). Default identity.
  Eigen::Matrix4d robot_from_table = Eigen::Matrix4d::Identity();

  // alpha_max in radians (max_facing_deg, or atan(friction) when max_facing_deg <= 0).
  double MaxFacingRad() const;
  double FrictionConeRad() const;  // atan(friction)
  // Throws NgaInputError naming the field and the accepted range.
  void Check() const;
};

// Sets the numeric option `name` (the field's name, as in axes.json's "options"; integers must be
// whole numbers) without checking it (call Check()); throws NgaInputError naming the known options
// for an unknown name. robot_from_table is set directly.
void SetNgaOption(NgaOptions& options, const std::string& name, double value);
// The planner profiles (docs/nga.md). kCad: the paper as written, for meshes from CAD or a
// scanner. kScan: for meshes reconstructed by ngarig (voxel colouring + marching cubes), whose
// carving lumps break the paper's per-face growth: pad-scale growth normals (normal_radius_m
// 8 mm), area-proportional influences (influence_area_power 1), and classes kept down to 0.2 % of
// the influent weight (min_class_fraction 0.002: with area-proportional influences a thin part's
// class, the teapot's handle, weighs little). `ngarig plan SESSION` uses kScan.
enum class NgaProfile { kCad, kScan };
NgaProfile NgaProfileFromName(const std::string& name);  // "cad" | "scan"; throws NgaInputError
const char* NgaProfileName(NgaProfile p);
void ApplyNgaProfile(NgaOptions& o, NgaProfile p);

// Every numeric field of NgaOptions declared once (issue #17): key (the field's name, SI units), kind
// (number | integer), unit, help line, get/set as text (no range check: NgaOptions::Check). The rig
// configuration's plan section, `config init`, `ngarig plan --option`, run.json and axes.json's options
// are made from it; robot_from_table (a matrix) is set on its own.
using NgaOptionField = util::OptionField<NgaOptions>;
const std::vector<NgaOptionField>& NgaOptionFields();
std::vector<std::string> NgaOptionNames();  // the table's keys, in its order
// The numeric option `name` (as SetNgaOption takes it); throws NgaInputError for an unknown name.
double GetNgaOption(const NgaOptions& options, const std::string& name);

}  // namespace ngarig::planner
