#pragma once
// The reconstruction suite (issue #16): ground-truth objects x materials x silhouette paths on the
// simulated rig, each reconstructed with the default options and measured against its truth — and
// the real Middlebury sets at their defaults. Used by `ngarig bench reconstruction` (the table) and by
// tests/eval (a subset, the properties). docs/reconstruction.md has the table and how to read it.
//
// Per case: the default rig (20 views of 18 deg, 640 x 480, the boards, fixed lights), the object in
// the given material, true cameras (so the figures are the reconstruction's, not the calibration's),
// the frames with noise, the background pass rendered once and shared by every object.
#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "ngarig/planner/calibrated_view.h"
#include "ngarig/planner/mesh.h"
#include "ngarig/planner/reconstruction.h"
#include "ngarig/planner/reconstruction_eval.h"
#include "ngarig/planner/reconstruction_options.h"
#include "ngarig/sim/objects.h"
#include "ngarig/sim/rig.h"

namespace ngarig::eval {

struct SuiteOptions {
  sim::RigConfig rig;                       // the rig (default: sim::RigConfig{}); its object is replaced
  planner::ReconstructionOptions reconstruction;  // what every case is reconstructed with (default options)
  std::filesystem::path ycb_dir;            // YCB objects' folder (optional)
  std::filesystem::path out_dir;            // when set: per case masks, meshes and pictures under it
  double truth_mesh_step_m = 0.001;         // marching-cubes step of the built-in shapes
  int threads = 0;                          // rendering and evaluation threads (0 = all cores)
  planner::EvaluationOptions evaluation;    // samples, tolerance (2 mm), observed_min_views (2)
};

// One rendered sweep of an object in a material: the views (with their background frames), the
// renderer's exact masks and the true mesh.
struct RenderedCase {
  sim::SuiteObject object;
  std::string material;
  std::vector<planner::CalibratedView> views;  // image + background + true camera, no mask
  std::vector<cv::Mat> true_masks;             // coverage >= 0.5
  double render_s = 0;
};

// The empty turntable's frames, the same for every object of a rig (rendered once).
class BackgroundPass {
 public:
  explicit BackgroundPass(const sim::RigConfig& rig);
  const std::vector<cv::Mat>& frames() const { return frames_; }

 private:
  std::vector<cv::Mat> frames_;
};

RenderedCase RenderCase(const std::string& object, const std::string& material, const SuiteOptions& options,
                        const BackgroundPass& background);

// A case's inputs, for study outside the suite: dir/views/ (the frames), dir/background/ (the empty
// turntable), dir/masks/ (the true masks), PNG named after the views, and dir/cameras.json (per view:
// name, fx fy cx cy, dist [k1 k2 p1 p2 k3], w, h, table_from_camera as 16 numbers, row-major).
// Throws util::WriteError naming the file it cannot write (each file written whole or not at all).
void WriteCaseInputs(const RenderedCase& rendered, const std::filesystem::path& dir);

// One mesh against the truth.
struct MeshFigures {
  bool measured = false;
  double accuracy_p90_mm = 0, accuracy_p90_observed_mm = 0;
  double completeness = 0, completeness_observed = 0;  // fractions within tolerance
  int components = 0, genus = -1;
  double volume_ratio = 0;          // volume / truth's volume
  double volume_ratio_visible = 0;  // volume / the visible-truth volume (VisibleTruthVolume)
  double reprojection_iou_mean = 0, reprojection_iou_min = 0;  // against the reconstruction's silhouettes
  double truth_mask_iou_mean = 0, truth_mask_iou_min = 0;      // mesh reprojected vs the true masks
};

// Issue #18's scan-vs-truth check: the NGA panel planned on the reconstruction against the panel
// planned on the true mesh, both with the scan profile (what `ngarig plan SESSION` uses), so only the
// mesh differs. Target: the same ill-defined flag on the top axis, the top axis within 5 degrees and
// 3 mm (where the truth's is defined), and every well-defined axis of the truth's top 4 present in
// the scan's top 4 (within 10 degrees and 10 mm).
struct PanelComparison {
  bool measured = false;
  std::string error;                   // a planner failed: its message
  bool truth_ill_defined = false, scan_ill_defined = false;
  double top_angle_deg = 0;            // between the two top axes' directions
  double top_distance_mm = 0;          // of the truth's top axis point from the scan's top axis line
  int truth_top = 0, matched_top = 0;  // the truth's well-defined top-4 axes, how many the scan's top 4 has
  bool ok = false;
};

PanelComparison ComparePanels(const planner::TriangleMesh& scan, const planner::TriangleMesh& truth);

struct CaseResult {
  std::string object, material;
  planner::SilhouetteMethod path = planner::SilhouetteMethod::kBackground;
  int truth_genus = 0, truth_components = 1;
  double truth_volume_m3 = 0, visible_truth_volume_m3 = 0;
  double silhouette_iou_mean = 0, silhouette_iou_min = 0;  // masks vs the true masks
  std::string error;                 // the reconstruction threw: its message (figures empty)
  MeshFigures result;                // the reconstruction's final mesh
  MeshFigures hull;                  // its visual hull's mesh (the self-check's baseline)
  planner::SelfCheck self_check;     // what the reconstruction decided
  PanelComparison panel;             // the NGA panel on the result against the panel on the truth
  double reconstruct_s = 0;
  // The targets for this case (TargetsFor): topology, volume, never worse than the hull.
  bool topology_ok = false, volume_ok = false, not_worse_than_hull = false;
};

// The volume of the truth plus every part of space that fewer than `min_views` cameras can see as
// empty (in front of the truth's surface in their image): what any method that keeps what the views
// cannot rule out must keep (an open cavity's hidden bottom, the foot under a bulge). Metres^3.
double VisibleTruthVolume(const planner::TriangleMesh& truth, const std::vector<planner::ObservingCamera>& cameras,
                          int min_views, double step_m);

// Reconstructs the case with the silhouette path (kBackground or kColourModel) and measures it.
CaseResult RunCase(const RenderedCase& rendered, planner::SilhouetteMethod path, const SuiteOptions& options);

// A real data set (Middlebury par file) at the CLI's defaults: no truth, so the figures are the
// reprojection IoU, components and genus, the self-check's verdict and the time.
struct RealSetResult {
  std::string name;
  int views = 0;
  std::string error;
  planner::MeshTopology topology;
  double reprojection_iou_mean = 0, reprojection_iou_min = 0;
  double hull_iou_mean = 0, hull_iou_min = 0;
  int hull_components = 0, hull_genus = -1;
  planner::SelfCheck self_check;
  double seconds = 0;
  double peak_rss_mib = 0;
};
RealSetResult RunMiddlebury(const std::filesystem::path& par_file, const SuiteOptions& options);

// The table (one line per case), with the targets' verdicts.
std::string FormatSuiteTable(const std::vector<CaseResult>& cases, const std::vector<RealSetResult>& real);
// The same as JSON text (for docs and regressions).
std::string SuiteToJsonText(const std::vector<CaseResult>& cases, const std::vector<RealSetResult>& real);

}  // namespace ngarig::eval
