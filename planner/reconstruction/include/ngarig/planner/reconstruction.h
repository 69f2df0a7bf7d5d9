#pragma once
// The reconstruction (paper section 3, docs/reconstruction.md): calibrated views -> silhouettes ->
// visual hull, coarse to fine (Fig. 11: big voxels find the object, the box is refined around it) ->
// voxel colouring with the colour-consistency test of eq. (4) and item-buffer visibility
// (Generalized Voxel Coloring: right for cameras all around the object) -> a closed 2-manifold mesh
// that keeps holes (marching cubes), or the paper's convex hull for comparison.
#include <cstddef>
#include <memory>
#include <opencv2/core.hpp>
#include <stdexcept>
#include <string>
#include <vector>

#include "ngarig/planner/calibrated_view.h"
#include "ngarig/planner/mesh.h"
#include "ngarig/planner/reconstruction_options.h"
#include "ngarig/planner/voxel_grid.h"

namespace ngarig::planner {

// The reconstruction failed on valid input (exit code 1): every voxel carved, no view sees the
// object, ... The message says what happened and what to try.
class ReconstructionError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The views prepared once: images and masks undistorted to the pinhole camera of the same K, the
// 3x4 projections, integral images of the masks. Shared by the hull, the colouring and the benchmarks.
class ViewSet {
 public:
  // masks: one per view (CV_8UC1, nonzero = object, the original image geometry). Throws InputError.
  ViewSet(const std::vector<CalibratedView>& views, const std::vector<cv::Mat>& masks, int threads = 0);
  ~ViewSet();
  ViewSet(const ViewSet&) = delete;
  ViewSet& operator=(const ViewSet&) = delete;

  int size() const;
  // Views whose silhouette is empty take no part in the hull (they saw nothing, or segmentation failed).
  bool UsedForHull(int view) const;
  const cv::Mat& UndistortedImage(int view) const;
  const cv::Mat& UndistortedMask(int view) const;
  // Replaces each view's (undistorted) mask (same geometry, nonzero = object); the colour test's
  // pixels and the integral images follow. `used` does not change.
  void SetMasks(const std::vector<cv::Mat>& masks);
  // The same for one view.
  void SetMask(int view, const cv::Mat& mask);
  // A mask of the view's original (distorted) image geometry brought into the undistorted one, as
  // the constructor does with the masks it is given (CV_8UC1, 255 = object).
  cv::Mat Undistorted(int view, const cv::Mat& mask) const;
  // The region searched when ReconstructionOptions::region is empty (see there).
  Eigen::AlignedBox3d AutomaticRegion(bool ground_plane, double ground_z) const;

  struct Impl;
  const Impl& impl() const { return *impl_; }

 private:
  std::unique_ptr<Impl> impl_;
};

struct HullStats {
  Eigen::AlignedBox3d region;        // searched
  Eigen::AlignedBox3d bbox;          // of the hull, metres
  std::size_t cells_tested = 0;      // octree cells and voxels classified, all levels
  std::size_t projections = 0;       // cell/voxel x view projections made
  std::size_t voxels = 0;            // solid voxels of the hull
  std::size_t grid_voxels = 0;       // voxels of the dense grid over the (padded) bbox
};
// The most voxels the dense grid over the hull's bounding box may have (about 20 bytes each through
// colouring: 6 GiB); a larger hull is an InputError naming its size (too few views, no region).
inline constexpr long long kMaxGridVoxels = 300'000'000;

// The visual hull at options.voxel_mm, coarse to fine over options.region (or the automatic region).
// A voxel is solid when its centre falls on the silhouette in every view whose image it lies in, and
// it lies in at least min_views images. Throws ReconstructionError when nothing is left.
VoxelGrid VisualHull(const ViewSet& views, const ReconstructionOptions& options, HullStats* stats = nullptr);

// The self-check's run-away carving test (ReconstructionOptions::self_check_max_runaway_ratio) on the
// voxels each colouring pass removed: the pass about self_check_runaway_depth_mm below the hull
// (1-based; 0 when the test is off or nothing was carved), what it removed over the first pass's
// (0 when carving stopped before it), and whether that is above the limit.
struct RunawayCheck {
  int pass = 0;
  double ratio = 0;
  bool runaway = false;
};
RunawayCheck CheckRunawayCarving(const std::vector<std::size_t>& carved_per_pass, const ReconstructionOptions& options);

struct ColouringStats {
  int iterations = 0;
  std::size_t carved = 0;           // voxels removed by the consistency test
  std::size_t kept_for_topology = 0;  // inconsistent voxels left because removing them would change the
                                      // topology (preserve_topology), summed over the passes
  std::size_t kept_for_silhouettes = 0;  // ... because a silhouette pixel's ray would lose its last voxel
                                         // (silhouette_rule), summed over the passes
  std::size_t tested = 0;           // consistency tests made, all passes
  std::size_t surface_voxels = 0;   // at the end
  std::size_t coloured = 0;         // surface voxels given a colour
  double mean_deviation = 0;        // mean dR+dG+dB of the final surface voxels, 8-bit levels
  std::vector<std::size_t> carved_per_pass;  // voxels each pass removed, in order
  std::size_t tested_final = 0;      // final surface voxels the last test could judge
  std::size_t inconsistent_final = 0;  // ... of which still fail it (kept for topology or silhouettes)
};
// Voxel colouring with item buffers: per view, per pixel the nearest surface voxel; a surface voxel
// is carved when the pixels of its footprint in the views that see it fail eq. (4); repeated until
// nothing changes. Kept voxels get the mean colour of their footprints. Throws ReconstructionError
// when more than max_carved_fraction of the voxels would go.
ColouringStats ColourVoxels(VoxelGrid& grid, const ViewSet& views, const ReconstructionOptions& options);
// Colours of the surface voxels without carving (the hull-only path).
ColouringStats PaintVoxels(VoxelGrid& grid, const ViewSet& views, const ReconstructionOptions& options);

// The consistency test's numbers for every surface voxel, with the current item buffers (for tuning
// the threshold and for tests).
struct VoxelConsistency {
  uint32_t voxel = 0;       // grid index
  int views = 0;            // views that see it
  int pixels = 0;           // visible foreground pixels in all of them
  double deviation = 0;     // eq. (4): dR + dG + dB over all the pixels, 8-bit levels
  double texture = 0;       // mean over the views of the per-view dR + dG + dB (the adaptive term)
  double between = 0;       // dR + dG + dB of the per-view mean colours
  double robust = 0;        // the same over the 75 % of views closest to the median colour
  bool tested = false;      // enough views and pixels to be tested
  bool consistent = true;
  // With per_view: what each view that sees the voxel saw (its visible footprint pixels).
  struct ViewSample {
    int view = 0;
    int pixels = 0;
    float mean[3] = {0, 0, 0};  // B, G, R, 8-bit levels
    float sd[3] = {0, 0, 0};    // within the footprint
    float cos_view = 0;         // between the voxel's outward normal and the direction to the camera
  };
  std::vector<ViewSample> samples;
};
std::vector<VoxelConsistency> MeasureConsistency(VoxelGrid& grid, const ViewSet& views,
                                                 const ReconstructionOptions& options, bool per_view = false);

struct ViewReport {
  std::string name;
  bool used_for_hull = true;
  std::size_t mask_pixels = 0;
  double reprojection_iou = 0;   // the mesh projected into the view vs the silhouette
};

struct ReconstructionTimings {  // seconds, wall clock
  double silhouettes = 0, prepare = 0, hull = 0, colouring = 0, surface = 0, total = 0;
};

// The reconstruction's comparison with its own visual hull (issue #16): voxel colouring refines the
// hull and must never make it worse. After colouring, both meshes are measured against the
// silhouettes (reprojection IoU per view), by topology (components, genus) and by how much of the
// final surface still fails the consistency test. When colouring made the result worse, the result is
// the visual hull ("fell back"), `reason` says why, and the reconstruction is degraded: quality.json,
// the log, report.html and `ngarig run`'s status say so (docs/reconstruction.md, docs/cli.md).
struct SelfCheck {
  bool colouring_run = false;       // voxel colouring was asked for and ran
  bool fell_back = false;           // the result is the visual hull
  std::string reason;               // why it fell back, or why colouring did not run; empty otherwise
  double hull_iou_mean = 0, hull_iou_min = 0;          // hull mesh vs the silhouettes
  double coloured_iou_mean = 0, coloured_iou_min = 0;  // coloured mesh vs the silhouettes
  int hull_components = 0, hull_genus = -1;
  int coloured_components = 0, coloured_genus = -1;
  double hull_volume_m3 = 0, coloured_volume_m3 = 0;
  // Of the coloured result's tested surface voxels, those still failing the consistency test (kept
  // for topology or by the silhouettes): a large share means the test does not fit these images.
  double inconsistent_fraction = 0;
  // The views' own silhouettes against the visual hull they make (IoU per view, before the masks are
  // made consistent with the hull): low where one view's silhouette disagrees with the others (the
  // silhouette method does not fit these images). Below self_check_min_silhouette_agreement the
  // reconstruction is degraded too, whatever colouring did.
  double silhouette_agreement_min = 1, silhouette_agreement_mean = 1;
  std::string least_agreeing_view;
  bool silhouettes_disagree = false;
  // With ground_plane: how far the visual hull's lowest voxel lies above the plate. An object on a
  // turntable stands on it, and cameras above the plate see its hull reach down to it; a hull that
  // floats higher than self_check_max_plate_gap_voxels voxels is missing its lower part (the
  // silhouettes took it for background), and the reconstruction is degraded. -1: not checked.
  double hull_above_plate_mm = -1;
  bool floats_above_plate = false;
  // The result in more than one piece (after the small floating ones are dropped): one object stands
  // on the turntable, so the silhouettes cut it apart (a part coloured like the background in the
  // views that see it) or something else stands there. Degraded.
  bool several_pieces = false;
  // The coloured mesh has one tunnel more than the hull's (kept: within what the marching cubes
  // table reads differently from carving's simple-voxel test, but not the silhouettes' topology).
  bool extra_tunnel = false;
  // The most holes any one view's silhouette has, and whether the hull has more tunnels than that
  // (tunnels no camera saw through, carved by several views together): degraded.
  int max_silhouette_holes = 0;
  bool unseen_tunnels = false;
  // Carving at self_check_runaway_depth_mm below the hull still removed this share of what its first
  // pass removed (0: it never got that deep); above self_check_max_runaway_ratio it fell back.
  double runaway_ratio = 0;
  int runaway_pass = 0;             // the pass compared (1-based), 0 when not checked
  bool runaway_carving = false;
  bool degraded() const {
    return fell_back || silhouettes_disagree || floats_above_plate || several_pieces || extra_tunnel || unseen_tunnels;
  }
};

struct ReconstructionResult {
  std::vector<cv::Mat> masks;       // per view, CV_8UC1, original image geometry
  SilhouetteMethod silhouette_method = SilhouetteMethod::kAuto;
  VoxelGrid voxels;                 // after colouring and clean-up
  TriangleMesh mesh;                // table frame, metres, vertex colours (linear RGB)
  MeshTopology topology;
  std::vector<ViewReport> views;
  HullStats hull;
  ColouringStats colouring;
  std::size_t closed_voxels = 0;    // refilled by the closing after carving
  std::size_t removed_component_voxels = 0;
  int voxel_components = 0;
  std::size_t cavity_voxels_filled = 0;
  // Small silhouette holes (hole_confirm_views): pixels filled, all views; of them, open again because
  // `hole_confirm_views` views (HoleConfirmViews of the views that see the object) see through them.
  std::size_t hole_pixels_filled = 0, hole_pixels_reopened = 0;
  int hole_confirm_views = 0;
  ReconstructionTimings timings;
  double mean_reprojection_iou = 0;
  double min_reprojection_iou = 0;
  TriangleMesh hull_mesh;           // the visual hull's mesh (after the same clean-up), for the self-check
  SelfCheck self_check;
  double voxel_mm = 0;              // the voxel edge used (EffectiveVoxelMm)
};

// The voxel edge Reconstruct uses (millimetres): options.voxel_mm, made finer where it would project
// to more than options.max_voxel_px pixels in the median view (at the region's centre, or the point
// nearest every optical axis), never finer than voxel_mm / 10. See ReconstructionOptions::max_voxel_px.
double EffectiveVoxelMm(const std::vector<CalibratedView>& views, const ReconstructionOptions& options);

// The whole reconstruction. Throws InputError for bad views or options, ReconstructionError when
// it fails on them.
ReconstructionResult Reconstruct(const std::vector<CalibratedView>& views, const ReconstructionOptions& options);

}  // namespace ngarig::planner
