#pragma once
// The Natural Grasping Axis planner (paper section 2; docs/nga.md).
//
//   NgaResult r = NgaPlanner(options).Plan(mesh);   // mesh: closed, table frame, metres
//
// Steps, each callable on its own (the tests do):
//   PrepareMesh        checks (empty, NaN, unit), orientation, long-edge splitting, normals, adjacency
//   BuildMegaSurfaces  step 1: finger-sized regions of near-parallel triangles
//   FindFacingCouples  step 2, eq. (2): couples within the friction cone and the gripper's opening
//   SolveCriterion     step 3, eq. (3): u* = eigenvector of the smallest eigenvalue of M, eigen-gap
//   PositionAxes       step 4: influent couples, projection, classes, their centres
//   ConfineLine        step 5: the part of the line inside the object's envelope
//   EvaluateGrasp      step 7: contacts, force closure, width, hand/plate collision, grasp frame
// NgaPlanner::Plan iterates steps 3-7 (step 6) and ranks the panel.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "ngarig/planner/grasp_quality.h"
#include "ngarig/planner/mesh.h"
#include "ngarig/planner/nga_options.h"

namespace ngarig::planner {

// ---- preparation ----------------------------------------------------------------------------

struct NgaMeshStats {
  std::size_t input_vertices = 0, input_faces = 0;
  std::size_t faces = 0;            // faces of the working mesh (after cleaning and edge splitting)
  std::size_t degenerate_removed = 0, vertices_welded = 0, edge_splits = 0;
  std::size_t boundary_edges = 0, nonmanifold_edges = 0, misoriented_edges = 0;
  int components = 0;
  bool closed = false, manifold = false, oriented = false;
  bool flipped = false;             // the mesh was inside out (negative volume) and was flipped
  double area_m2 = 0, volume_m3 = 0;
  // Centre of mass (uniform density: the volume centroid of a closed mesh, else the area centroid)
  // and the largest vertex distance from it: the grasp quality's torque origin and length.
  Eigen::Vector3d centre_of_mass = Eigen::Vector3d::Zero();
  double max_radius_m = 0;
  Eigen::Vector3d box_min = Eigen::Vector3d::Zero(), box_max = Eigen::Vector3d::Zero();
};

// The planner's working copy of the mesh.
struct PreparedMesh {
  TriangleMesh mesh;                       // cleaned, outward, long edges split
  std::vector<Eigen::Vector3d> normals;    // unit face normals (zero for degenerate faces)
  std::vector<double> areas;               // face areas, m^2
  std::vector<Eigen::Vector3d> centroids;  // face centroids
  // Edge-adjacent faces (CSR): neighbours of face f are adj[adj_start[f] .. adj_start[f + 1]).
  std::vector<int> adj_start, adj;
  NgaMeshStats stats;
  std::vector<std::string> warnings;
};

// Throws NgaInputError for an empty mesh, a non-finite coordinate, a bad index or a mesh whose size
// says it is in the wrong unit. Open, non-manifold or inconsistently oriented meshes are accepted
// with a warning (docs/nga.md); an inside-out closed mesh is flipped with a warning.
PreparedMesh PrepareMesh(const TriangleMesh& mesh, const NgaOptions& options);

// ---- step 1 ---------------------------------------------------------------------------------

struct MegaSurface {
  std::vector<int> faces;        // faces of the PreparedMesh
  double area_m2 = 0;            // S_i
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();  // c_i, area-weighted
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();   // n_i, outward unit (area-weighted mean)
};

// Deterministic region growing: seeds by decreasing area (then index); a region takes the nearest
// (to its seed) edge-adjacent free triangle whose normal is within parallelism_deg of the region's
// mean normal while its area stays within pad_area_m2; small leftovers are merged (min_patch_fraction).
std::vector<MegaSurface> BuildMegaSurfaces(const PreparedMesh& mesh, const NgaOptions& options);

// ---- step 2 ---------------------------------------------------------------------------------

struct FacingCouple {
  int id = 0;
  int i = 0, j = 0;              // mega-surfaces, i < j
  double alpha_rad = 0;          // alpha_ij = max(alpha_i, alpha_j)
  double distance_m = 0;         // ||p_ij||
  Eigen::Vector3d closing = Eigen::Vector3d::UnitX();  // d_ij = (n_j - n_i) / ||n_j - n_i||
  Eigen::Vector3d midpoint = Eigen::Vector3d::Zero();  // (c_i + c_j) / 2
  double area_m2 = 0;            // S_i + S_j
  // The couple's weight in eq. (3) before any reduction: both ordered terms,
  // zeta_i S_j / N_i + zeta_j S_i / N_j, with the initial influences zeta of
  // NgaOptions::influence_area_power (1 by default, the paper).
  double weight = 0;
};

// Couples with alpha_ij <= alpha_max and ||p_ij|| < d_max, found through a uniform grid over the
// centroids (cell d_max). Ordered by (i, j); ids are their indices.
std::vector<FacingCouple> FindFacingCouples(const std::vector<MegaSurface>& surfaces, const NgaOptions& options);

// ---- step 3 ---------------------------------------------------------------------------------

struct CriterionSolution {
  Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();  // u*, canonical sign (docs/nga.md)
  Eigen::Vector3d eigenvalues = Eigen::Vector3d::Zero(); // of M, ascending
  Eigen::Matrix3d eigenvectors = Eigen::Matrix3d::Identity();  // columns, matching eigenvalues
  double eigen_gap = 0;      // (lambda2 - lambda1) / lambda3, in [0, 1]
  bool ill_defined = true;   // eigen_gap < ill_defined_gap (or M = 0)
  // Normal of the plane within which u* is undetermined when ill_defined and lambda3 stands out
  // (a single couple, a flat plate): the common closing direction. Zero otherwise.
  Eigen::Vector3d free_plane_normal = Eigen::Vector3d::Zero();
  double total_weight = 0;   // sum of zeta * w
};

// M = sum_c zeta_c w_c d_c d_c^T; `influence` is zeta per couple (empty: all 1).
CriterionSolution SolveCriterion(const std::vector<FacingCouple>& couples, const std::vector<double>& influence,
                                 const NgaOptions& options);
// The sign convention for axis directions: up when |z| > 0.1, else +x when |x| > 0.1, else +y.
Eigen::Vector3d CanonicalDirection(const Eigen::Vector3d& u);

// ---- step 4 ---------------------------------------------------------------------------------

struct AxisClass {
  std::vector<int> couples;      // influent couples of the class (ids)
  double weight = 0;             // sum of zeta w of its couples
  double area_m2 = 0;            // area of the distinct mega-surfaces of its couples
  // The same, each surface weighted by the largest influence zeta of its couples in the class (the
  // area not yet used by earlier axes): the axis score.
  double effective_area_m2 = 0;
  Eigen::Vector3d point = Eigen::Vector3d::Zero();  // weighted centroid of the couples' midpoints (3D)
};

struct Positioning {
  std::vector<int> influent;     // couples with |u.d| <= sin(influent_deg) and zeta > 0
  double influent_weight = 0;
  std::vector<AxisClass> classes;  // by decreasing effective area; classes under min_class_fraction dropped
  int dropped_classes = 0;
};

Positioning PositionAxes(const std::vector<MegaSurface>& surfaces, const std::vector<FacingCouple>& couples,
                         const std::vector<double>& influence, const Eigen::Vector3d& u, const NgaOptions& options);

// ---- step 5 ---------------------------------------------------------------------------------

// All crossings of a line with the mesh, through a bounding-volume hierarchy.
class MeshLineCaster {
 public:
  explicit MeshLineCaster(const PreparedMesh& mesh);
  ~MeshLineCaster();
  MeshLineCaster(MeshLineCaster&&) noexcept;
  MeshLineCaster& operator=(MeshLineCaster&&) noexcept;

  struct Hit {
    double t = 0;     // point = origin + t * direction (direction as given, not normalised)
    int face = -1;
    bool entering = false;  // direction . normal < 0
  };
  // Every crossing of the infinite line, sorted by t; crossings within 1e-9 m of each other on the
  // same side (a line through an edge or a vertex) are reported once.
  std::vector<Hit> Cast(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction) const;
  const PreparedMesh& mesh() const { return *mesh_; }

 private:
  struct Bvh;
  const PreparedMesh* mesh_;
  std::unique_ptr<Bvh> bvh_;
};

struct Segment {
  Eigen::Vector3d a = Eigen::Vector3d::Zero(), b = Eigen::Vector3d::Zero();  // a + s (b - a), along u
  double length() const { return (b - a).norm(); }
};

// The inside interval (winding depth > 0) of the line p + t u that contains p, else the one nearest
// to p; nullopt when the line misses the object.
std::optional<Segment> ConfineLine(const MeshLineCaster& caster, const Eigen::Vector3d& p, const Eigen::Vector3d& u);

// ---- step 7 ---------------------------------------------------------------------------------

// A grasp frame (fields of gpd_ros GraspConfig / moveit_msgs Grasp): the hand's rotation has columns
// (approach, binormal, axis) as in GPD.
struct GraspFrame {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();   // between the two contacts
  Eigen::Vector3d approach = -Eigen::Vector3d::UnitZ(); // the hand moves along it towards the object
  Eigen::Vector3d binormal = Eigen::Vector3d::UnitX();  // closing direction of the fingers
  Eigen::Vector3d axis = Eigen::Vector3d::UnitY();      // the grasping axis u
  Eigen::Quaterniond orientation = Eigen::Quaterniond::Identity();
  double width_m = 0;                                   // distance between the contacts
};
GraspFrame TransformFrame(const GraspFrame& f, const Eigen::Matrix4d& b_from_a);

struct GraspChecks {
  bool contacts_found = false;
  Eigen::Vector3d contact_a = Eigen::Vector3d::Zero(), contact_b = Eigen::Vector3d::Zero();  // a: -binormal side
  Eigen::Vector3d normal_a = Eigen::Vector3d::Zero(), normal_b = Eigen::Vector3d::Zero();    // outward
  // Antipodal force closure under friction mu: the contact line within both friction cones.
  bool force_closure = false;
  double worst_contact_angle_deg = 180;  // max angle between the contact line and the inward normals
  double friction_cone_deg = 0;          // atan(mu)
  double couples_in_cone_fraction = 0;   // of the axis's couples with alpha_ij <= atan(mu)
  bool width_ok = false;                 // contacts within the opening, the object no wider there
  double width_m = 0;
  bool plate_clear = false;              // the finger boxes stay above z = plate_clearance_m
  double hand_min_z_m = 0;
  bool passed = false;                   // all of the above
  // Ferrari–Canny epsilon (L1) of the two contacts (grasp_quality.h; NgaOptions::friction,
  // quality_cone_edges, contact_patch_radius_m, torques about the centre of mass over its radius).
  // 0 when no contacts were found or the linearised cones do not close the grasp.
  double epsilon = 0;
};

// Evaluates a grasp at `centre` on the axis u with the fingers closing along `binormal` (unit,
// perpendicular to u): contacts are the outermost crossings of the closing line within the opening.
// The rank weight's ramp: 0 for value <= threshold * (1 - ramp), 1 for value >= threshold * (1 + ramp),
// linear in between; with ramp 0 the step (0 below the threshold, 1 at or above it).
double DefinitenessRamp(double value, double threshold, double ramp);

GraspChecks EvaluateGrasp(const MeshLineCaster& caster, const Eigen::Vector3d& centre, const Eigen::Vector3d& u,
                          const Eigen::Vector3d& binormal, const std::vector<FacingCouple>& couples,
                          const std::vector<int>& axis_couples, const NgaOptions& options, GraspFrame* frame);
// The Ferrari–Canny epsilon of checks' contacts (0 when none were found) for the grasp along u.
GraspQuality ContactQuality(const GraspChecks& checks, const Eigen::Vector3d& u, const NgaMeshStats& mesh,
                            const NgaOptions& options);

// ---- the panel ------------------------------------------------------------------------------

struct NgaAxis {
  int rank = 0;                 // 1 = best: by score_m2 * rank_weight
  double score_m2 = 0;          // effective area of the mega-surfaces that generated the axis
  // In [ill_defined_rank_factor, 1]: 1 for a well-defined axis, the factor for one far below the
  // threshold, continuous in between (NgaOptions::ill_defined_ramp).
  double rank_weight = 1;
  double area_m2 = 0;           // their plain area
  double weight = 0;            // sum of zeta w of its couples when it was found
  int iteration = 0;            // criterion solve that produced it (0-based)
  Eigen::Vector3d point = Eigen::Vector3d::Zero();      // g, on the axis (the class centre)
  Eigen::Vector3d direction = Eigen::Vector3d::UnitZ(); // u*, unit, canonical sign
  Segment segment;              // the confined part of the line
  double eigen_gap = 0;
  bool ill_defined = false;
  GraspChecks checks;
  GraspFrame table;             // in the table frame
  GraspFrame robot;             // through options.robot_from_table
  std::vector<int> couples;     // contributing couple ids
  std::vector<std::string> warnings;
};

struct NgaIteration {
  CriterionSolution solution;
  int influent = 0;
  int classes = 0;
  int dropped_classes = 0;      // classes under min_class_fraction
  int axes_added = 0;
  int duplicates = 0;
  int unconfined = 0;           // classes whose line missed the object
  double remaining_weight = 1;  // sum(zeta w) / sum(w) after the reduction
};

struct NgaTimings {
  double prepare_ms = 0, surfaces_ms = 0, couples_ms = 0, index_ms = 0, iterations_ms = 0, total_ms = 0;
  double quality_ms = 0;  // the panel's grasp quality (epsilon), after the iterations
};

struct NgaResult {
  NgaMeshStats mesh;
  std::vector<MegaSurface> surfaces;
  std::vector<FacingCouple> couples;
  std::vector<double> influence;        // final zeta per couple
  std::vector<NgaIteration> iterations;
  std::vector<NgaAxis> axes;            // ranked (axes[0].rank == 1)
  std::vector<std::string> warnings;    // mesh and planning warnings, also logged
  NgaTimings timings;
};

class NgaPlanner {
 public:
  explicit NgaPlanner(NgaOptions options);  // runs options.Check()
  const NgaOptions& options() const { return options_; }
  NgaResult Plan(const TriangleMesh& mesh) const;
  // The same on an already prepared mesh (keeps its stats and warnings).
  NgaResult Plan(const PreparedMesh& mesh) const;

 private:
  NgaOptions options_;
};

}  // namespace ngarig::planner
