#include <chrono>
#include <cmath>
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <optional>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "ngarig/planner/mesh_preview.h"
#include "ngarig/planner/reconstruction.h"
#include "ngarig/planner/silhouette.h"
#include "ngarig/planner/voxel_surface.h"
#include "ngarig/util/memory.h"
#include "parallel.h"
#include "silhouette_rays.h"
#include "view_set_impl.h"

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

namespace ngarig::planner {
namespace {

double Since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// One step's wall time in the debug log ("reconstruction step: NAME 0.123 s"), for finding where
// the time goes (SPDLOG_LEVEL=debug in the benchmark, --log-level debug in the CLI).
class StepTimer {
 public:
  explicit StepTimer(const char* name) : name_(name), t0_(std::chrono::steady_clock::now()) {}
  ~StepTimer() { spdlog::debug("reconstruction step: {} {:.3f} s", name_, Since(t0_)); }
  StepTimer(const StepTimer&) = delete;
  StepTimer& operator=(const StepTimer&) = delete;

 private:
  const char* name_;
  std::chrono::steady_clock::time_point t0_;
};

// A mask in the undistorted (pinhole, same K) geometry brought back to the camera's own image: each
// original pixel takes the undistorted pixel its centre maps to. The maps are made once per camera.
cv::Mat ToOriginalGeometry(const cv::Mat& undistorted, const calib::CameraIntrinsics& c) {
  if (c.k1 == 0 && c.k2 == 0 && c.p1 == 0 && c.p2 == 0 && c.k3 == 0) return undistorted;
  struct Map {
    calib::CameraIntrinsics camera;
    cv::Mat x, y;
  };
  static thread_local std::vector<Map> cache;
  const Map* m = nullptr;
  for (const auto& e : cache)
    if (e.camera.width_px == c.width_px && e.camera.height_px == c.height_px && e.camera.fx_px == c.fx_px &&
        e.camera.fy_px == c.fy_px && e.camera.cx_px == c.cx_px && e.camera.cy_px == c.cy_px && e.camera.k1 == c.k1 &&
        e.camera.k2 == c.k2 && e.camera.p1 == c.p1 && e.camera.p2 == c.p2 && e.camera.k3 == c.k3)
      m = &e;
  if (!m) {
    std::vector<cv::Point2f> px;
    px.reserve(static_cast<std::size_t>(c.width_px) * static_cast<std::size_t>(c.height_px));
    for (int y = 0; y < c.height_px; ++y)
      for (int x = 0; x < c.width_px; ++x) px.emplace_back(static_cast<float>(x), static_cast<float>(y));
    const cv::Matx33d K(c.fx_px, 0, c.cx_px, 0, c.fy_px, c.cy_px, 0, 0, 1);
    const cv::Mat D = (cv::Mat_<double>(1, 5) << c.k1, c.k2, c.p1, c.p2, c.k3);
    std::vector<cv::Point2f> und;
    cv::undistortPoints(px, und, K, D, cv::noArray(), K);
    Map e;
    e.camera = c;
    e.x.create(c.height_px, c.width_px, CV_32FC1);
    e.y.create(c.height_px, c.width_px, CV_32FC1);
    for (int y = 0; y < c.height_px; ++y)
      for (int x = 0; x < c.width_px; ++x) {
        const auto& q = und[static_cast<std::size_t>(y) * static_cast<std::size_t>(c.width_px) + static_cast<std::size_t>(x)];
        e.x.at<float>(y, x) = q.x;
        e.y.at<float>(y, x) = q.y;
      }
    if (cache.size() > 4) cache.erase(cache.begin());
    cache.push_back(std::move(e));
    m = &cache.back();
  }
  cv::Mat out;
  cv::remap(undistorted, out, m->x, m->y, cv::INTER_NEAREST, cv::BORDER_CONSTANT, cv::Scalar(0));
  return out;
}

// 255 where the pixel's label is kept (CV_32S labels, one flag per label).
cv::Mat KeptLabels(const cv::Mat& labels, const std::vector<uint8_t>& keep) {
  cv::Mat out(labels.size(), CV_8UC1, cv::Scalar(0));
  for (int y = 0; y < labels.rows; ++y) {
    const int* l = labels.ptr<int>(y);
    uint8_t* o = out.ptr<uint8_t>(y);
    for (int x = 0; x < labels.cols; ++x) o[x] = keep[static_cast<std::size_t>(l[x])] ? 255 : 0;
  }
  return out;
}

// The 8-connected blobs of a mask with at least min_px pixels.
cv::Mat BlobsOfAtLeast(const cv::Mat& mask, int min_px) {
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(mask, labels, stats, centroids, 8, CV_32S);
  std::vector<uint8_t> keep(static_cast<std::size_t>(n), 0);
  for (int i = 1; i < n; ++i) keep[static_cast<std::size_t>(i)] = stats.at<int>(i, cv::CC_STAT_AREA) >= min_px;
  return KeptLabels(labels, keep);
}

// The area in pixels of one voxel's footprint in this view at the grid's solid centre (at least 2): a
// hole in a silhouette smaller than that is no tunnel the voxels can hold (a pixel between two
// voxels' projections).
int VoxelFootprintPx(const PreparedView& v, double voxel_m, const Eigen::Vector3d& solid_centre) {
  const double px = v.f * voxel_m / std::max(1e-6, (solid_centre - v.centre).norm());
  return std::max(2, static_cast<int>(std::ceil(px * px)));
}

// Holes of a mask: background components (4-connected) that do not touch the image border, of at
// least min_px pixels.
int CountHoles(const cv::Mat& mask, int min_px) {
  cv::Mat labels, stats, centroids;
  const cv::Mat inv = mask == 0;
  const int n = cv::connectedComponentsWithStats(inv, labels, stats, centroids, 4, CV_32S);
  int holes = 0;
  for (int i = 1; i < n; ++i) {
    const int x0 = stats.at<int>(i, cv::CC_STAT_LEFT), y0 = stats.at<int>(i, cv::CC_STAT_TOP);
    const int w = stats.at<int>(i, cv::CC_STAT_WIDTH), h = stats.at<int>(i, cv::CC_STAT_HEIGHT);
    holes += !(x0 == 0 || y0 == 0 || x0 + w == mask.cols || y0 + h == mask.rows) &&
             stats.at<int>(i, cv::CC_STAT_AREA) >= min_px;
  }
  return holes;
}

// The blobs (8-connected) of `mask` that share at least one pixel with `reach`.
cv::Mat BlobsTouching(const cv::Mat& mask, const cv::Mat& reach) {
  cv::Mat labels;
  const int n = cv::connectedComponents(mask, labels, 8, CV_32S);
  std::vector<uint8_t> keep(static_cast<std::size_t>(std::max(n, 1)), 0);
  for (int y = 0; y < mask.rows; ++y) {
    const int* l = labels.ptr<int>(y);
    const uint8_t* r = reach.ptr<uint8_t>(y);
    for (int x = 0; x < mask.cols; ++x)
      if (l[x] && r[x]) keep[static_cast<std::size_t>(l[x])] = 1;
  }
  return KeptLabels(labels, keep);
}

// The silhouettes' filled outline: the convex hull of each blob of the mask (undistorted geometry).
cv::Mat ConvexOutline(const cv::Mat& mask) {
  std::vector<std::vector<cv::Point>> contours;
  cv::findContours(mask.clone(), contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
  cv::Mat out(mask.size(), CV_8UC1, cv::Scalar(0));
  for (const auto& c : contours) {
    std::vector<cv::Point> hull;
    cv::convexHull(c, hull);
    cv::fillConvexPoly(out, hull, cv::Scalar(255));
  }
  return out;
}

// Silhouette repair (issue #16): a pixel one view calls background although every other view calls
// the stuff on its ray object (an object colour that happens to match the background behind it there)
// would cut a whole cone out of the hull. The hull that needs two views to remove a voxel shows them:
// where it covers a view's pixel well inside its reprojection (one pixel in) inside the view's outline (the convex hull of its blobs) but the view's mask misses
// it, the mask is wrong. A true hole (the handle's) is seen by several views and is not in that hull.
// Returns the pixels filled, all views.
std::size_t RepairSilhouettes(ViewSet& set, std::vector<cv::Mat>& masks, const std::vector<CalibratedView>& views,
                              const ReconstructionOptions& o) {
  ReconstructionOptions o2 = o;
  o2.hull_veto_views = std::max(2, o.hull_veto_views + 1);
  VoxelGrid robust;
  try {
    robust = VisualHull(set, o2);
  } catch (const ReconstructionError&) {
    return 0;  // nothing to repair from
  }
  const std::vector<cv::Mat> deep = Reprojection(robust, set.impl().views, o.threads);
  std::vector<cv::Mat> repaired(views.size());
  std::size_t filled = 0;
  for (std::size_t k = 0; k < views.size(); ++k) {
    const cv::Mat& m = set.impl().views[k].mask;
    cv::Mat add;
    cv::erode(deep[k], add, cv::getStructuringElement(cv::MORPH_CROSS, cv::Size(3, 3)));
    add &= ~m;
    {
      // Inside the outline and 2 px or more from its edge: along the edge the views' own masks are
      // finer than the voxels (measured: filling there fattens a box, completeness 97.5 -> 89.9 %).
      cv::Mat core;
      cv::erode(ConvexOutline(m), core, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(5, 5)));
      add &= core;
    }
    filled += static_cast<std::size_t>(cv::countNonZero(add));
    repaired[k] = m | add;
    masks[k] |= ToOriginalGeometry(add, views[k].camera);
  }
  set.SetMasks(repaired);
  return filled;
}

// Holes the views confirm (issue #16): the silhouettes' small holes were filled (a speck one view
// misses would drill a tunnel through the whole hull), but a small hole can be true, a bolt hole of a
// bracket several views look through. The hull of the masks with those holes open, needing
// `hole_confirm_views` views to carve a voxel, covers a hole that one view (or fewer than that many)
// alone sees, and leaves a hole open that enough views see through. Each filled pixel that hull does
// not cover is background again. masks: the original geometry, updated; holes: the pixels
// FillSmallHoles filled per view. Returns the pixels reopened, all views; `confirm_views` gets the
// views that had to see through a hole (HoleConfirmViews).
std::size_t ReopenConfirmedHoles(ViewSet& set, std::vector<cv::Mat>& masks, const std::vector<cv::Mat>& holes,
                                 const ReconstructionOptions& o, int& confirm_views) {
  int used = 0;
  for (const auto& v : set.impl().views) used += v.used;
  confirm_views = HoleConfirmViews(used, o);
  if (confirm_views == 0) return 0;
  // A hole smaller than one voxel's footprint (at the point the cameras look at) stays filled
  // whatever the views say; only the views with larger ones change (the paper's workload: none).
  std::vector<Eigen::Vector3d> centres, axes;
  for (const auto& v : set.impl().views) {
    centres.push_back(v.centre);
    axes.push_back(v.camera_from_table_R.row(2).transpose());
  }
  const std::optional<Eigen::Vector3d> aim = o.region.isEmpty() ? PointNearestAxes(centres, axes) : o.region.center();
  std::vector<int> with_holes;
  std::vector<cv::Mat> candidates;
  for (std::size_t k = 0; k < masks.size(); ++k) {
    const PreparedView& v = set.impl().views[k];
    const double px = aim ? v.f * o.voxel_m() / std::max(1e-6, (*aim - v.centre).norm()) : 0.0;
    cv::Mat c = BlobsOfAtLeast(holes[k], std::max(2, static_cast<int>(std::ceil(px * px))));
    if (cv::countNonZero(c) == 0) continue;
    with_holes.push_back(static_cast<int>(k));
    candidates.push_back(std::move(c));
  }
  if (with_holes.empty()) return 0;
  std::optional<StepTimer> masks_step(std::in_place, "holes: masks with the holes open");
  std::vector<cv::Mat> filled;
  for (std::size_t i = 0; i < with_holes.size(); ++i) {
    const int k = with_holes[i];
    filled.push_back(set.UndistortedMask(k).clone());
    set.SetMask(k, set.Undistorted(k, masks[static_cast<std::size_t>(k)] & ~candidates[i]));
  }
  ReconstructionOptions oc = o;
  oc.hull_veto_views = confirm_views;
  masks_step.reset();
  VoxelGrid confirmed;
  try {
    StepTimer step("holes: the hull that needs that many views");
    confirmed = VisualHull(set, oc);
  } catch (const ReconstructionError&) {
    for (std::size_t i = 0; i < with_holes.size(); ++i) set.SetMask(with_holes[i], filled[i]);
    return 0;
  }
  std::vector<PreparedView> views;
  for (const int k : with_holes) views.push_back(set.impl().views[static_cast<std::size_t>(k)]);
  StepTimer step("holes: reprojection and masks");
  const std::vector<cv::Mat> covered = Reprojection(confirmed, views, o.threads);
  std::size_t reopened = 0;
  const Eigen::Vector3d solid_centre = confirmed.SolidBounds().center();
  for (std::size_t i = 0; i < with_holes.size(); ++i) {
    const auto k = static_cast<std::size_t>(with_holes[i]);
    // Less than one voxel's footprint stays filled (VoxelFootprintPx).
    const cv::Mat again = BlobsOfAtLeast(candidates[i] & ~ToOriginalGeometry(covered[i], views[i].camera),
                                         VoxelFootprintPx(views[i], confirmed.voxel_m, solid_centre));
    reopened += static_cast<std::size_t>(cv::countNonZero(again));
    masks[k] &= ~again;
    set.SetMask(with_holes[i], set.Undistorted(with_holes[i], masks[k]));
  }
  return reopened;
}

}  // namespace

double EffectiveVoxelMm(const std::vector<CalibratedView>& views, const ReconstructionOptions& o) {
  if (o.max_voxel_px == 0 || views.empty()) return o.voxel_mm;
  std::vector<Eigen::Vector3d> centres, axes;
  for (const auto& v : views) {
    centres.push_back(v.table_from_camera.translation());
    axes.push_back(v.table_from_camera.linear().col(2).normalized());
  }
  std::optional<Eigen::Vector3d> p;
  if (!o.region.isEmpty()) p = o.region.center();
  else p = PointNearestAxes(centres, axes);
  if (!p) return o.voxel_mm;
  // Millimetres per pixel at p, each view (depth along its optical axis over its focal length).
  std::vector<double> mm_per_px;
  for (std::size_t k = 0; k < views.size(); ++k) {
    const double depth = axes[k].dot(*p - centres[k]);
    const double f = 0.5 * (views[k].camera.fx_px + views[k].camera.fy_px);
    if (depth > 0 && f > 0) mm_per_px.push_back(1e3 * depth / f);
  }
  if (mm_per_px.empty()) return o.voxel_mm;
  std::nth_element(mm_per_px.begin(), mm_per_px.begin() + static_cast<long>(mm_per_px.size() / 2), mm_per_px.end());
  const double limit = o.max_voxel_px * mm_per_px[mm_per_px.size() / 2];
  if (limit >= o.voxel_mm) return o.voxel_mm;
  // Three significant digits, so that the log and quality.json show the edge used.
  const double e = std::max(o.voxel_mm / 10, limit);
  const double scale = std::pow(10.0, 2 - std::floor(std::log10(e)));
  return std::floor(e * scale) / scale;
}

RunawayCheck CheckRunawayCarving(const std::vector<std::size_t>& carved_per_pass, const ReconstructionOptions& o) {
  RunawayCheck c;
  if (o.self_check_runaway_depth_mm <= 0 || carved_per_pass.empty() || carved_per_pass.front() == 0) return c;
  // Each pass removes one layer of the current surface: pass k reaches about k voxels below the hull.
  c.pass = std::max(2, static_cast<int>(std::ceil(o.self_check_runaway_depth_mm / o.voxel_mm - 1e-9)));
  if (static_cast<int>(carved_per_pass.size()) >= c.pass)
    c.ratio = static_cast<double>(carved_per_pass[static_cast<std::size_t>(c.pass - 1)]) /
              static_cast<double>(carved_per_pass.front());
  c.runaway = o.self_check_max_runaway_ratio > 0 && c.ratio > o.self_check_max_runaway_ratio;
  return c;
}

ReconstructionResult Reconstruct(const std::vector<CalibratedView>& views, const ReconstructionOptions& options) {
  options.Check();
  if (views.empty()) throw InputError("reconstruction: no views given");
  for (const auto& v : views) v.Check();
  ReconstructionResult r;
  ReconstructionOptions o = options;
  o.voxel_mm = r.voxel_mm = EffectiveVoxelMm(views, options);
  if (o.voxel_mm != options.voxel_mm)
    spdlog::info("voxels: {} mm, finer than voxel_mm = {} mm, which would be more than max_voxel_px = {} px in the "
                 "typical view", o.voxel_mm, options.voxel_mm, options.max_voxel_px);
  const auto start = std::chrono::steady_clock::now();
  auto t = start;

  r.silhouette_method = ResolveSilhouetteMethod(views, o.silhouette.method);
  SilhouetteOptions so = o.silhouette;
  so.method = r.silhouette_method;
  // Small holes are filled here, after the region's clipping, so that the views can confirm them: on
  // the paths that compare with a measured background (a recorded empty turntable, the dark
  // backdrop). A predicted background learns what stays at one image position while the table turns
  // as the room's, and a highlight on a turned, glossy body does (measured: 4033 pixels of the glossy
  // teapot's highlights "confirmed" by 4 views, genus 7); the colour model has no background image.
  const bool confirm_holes = o.hole_confirm_views > 0 && so.max_hole_px > 0 &&
                             (so.method == SilhouetteMethod::kBackground || so.method == SilhouetteMethod::kDarkThreshold);
  if (confirm_holes) so.max_hole_px = 0;
  r.masks = ComputeSilhouettes(views, so, o.threads);
  if (!o.region.isEmpty() && o.clip_silhouettes_to_region) {
    std::size_t cleared = 0;
    for (std::size_t i = 0; i < views.size(); ++i) {
      const cv::Mat inside = RegionMask(views[i], o.region);
      const std::size_t before = static_cast<std::size_t>(cv::countNonZero(r.masks[i]));
      cv::bitwise_and(r.masks[i], inside, r.masks[i]);
      cleared += before - static_cast<std::size_t>(cv::countNonZero(r.masks[i]));
    }
    spdlog::info("silhouettes: {} pixels outside the region's projection cleared", cleared);
  }
  std::vector<cv::Mat> holes(views.size());
  std::size_t hole_pixels = 0;
  if (confirm_holes)
    for (std::size_t k = 0; k < views.size(); ++k) {
      holes[k] = FillSmallHoles(r.masks[k], o.silhouette.max_hole_px);
      hole_pixels += static_cast<std::size_t>(cv::countNonZero(holes[k]));
    }
  r.timings.silhouettes = Since(t);
  spdlog::info("silhouettes ({}): {} views in {:.3f} s", SilhouetteMethodName(r.silhouette_method), views.size(),
               r.timings.silhouettes);

  t = std::chrono::steady_clock::now();
  ViewSet set(views, r.masks, o.threads);
  r.timings.prepare = Since(t);

  t = std::chrono::steady_clock::now();
  if (hole_pixels > 0) {
    const std::size_t reopened = ReopenConfirmedHoles(set, r.masks, holes, o, r.hole_confirm_views);
    r.hole_pixels_filled = hole_pixels;
    r.hole_pixels_reopened = reopened;
    spdlog::info("silhouettes: {} of the {} pixels of small holes filled are open again: {} or more views see through "
                 "them ({:.3f} s)",
                 reopened, hole_pixels, r.hole_confirm_views, Since(t));
  }
  std::vector<cv::Mat>().swap(holes);  // a mask per view: not kept through the colouring
  if (o.repair_silhouettes) {
    // The repair fills what one view missed; where that bridges a gap the views do see (a notch
    // between a handle and the body), it adds a loop instead. Both hulls are made and the one with the
    // simpler topology (fewer pieces, then fewer tunnels: a missed pixel drills tunnels, a bridge adds a
    // handle) is kept; a tie keeps the repaired one.
    std::vector<cv::Mat> plain_masks = r.masks, plain_set_masks(views.size());
    for (std::size_t k = 0; k < views.size(); ++k) plain_set_masks[k] = set.impl().views[k].mask.clone();
    // Each candidate's hull is kept as VisualHull made it: the one chosen is the hull itself (the
    // masks are the ones it was made from), not made a third time.
    struct Candidate {
      VoxelGrid hull;
      HullStats stats;
      MeshTopology topology;
    };
    auto candidate = [&](const ViewSet& s) {
      Candidate c;
      {
        StepTimer step("candidate hull");
        c.hull = VisualHull(s, o, &c.stats);
      }
      StepTimer step("candidate topology");
      VoxelGrid g = c.hull;
      RemoveSmallComponents(g, o.min_component_fraction, nullptr);
      CropToSolid(g, 2);
      FillCavities(g);
      ReconstructionOptions mo = o;
      mo.smooth = false;
      c.topology = AnalyzeTopology(VoxelSurface(g, mo));
      return c;
    };
    Candidate plain = candidate(set);
    std::size_t filled = 0;
    {
      StepTimer step("repair (its hull, reprojection, masks)");
      filled = RepairSilhouettes(set, r.masks, views, o);
    }
    if (filled) {
      Candidate repaired = candidate(set);
      const bool keep_plain =
          plain.topology.components < repaired.topology.components ||
          (plain.topology.components == repaired.topology.components && plain.topology.genus < repaired.topology.genus);
      spdlog::info("silhouettes: {} pixels that one view missed and the others see as object {} (hull {} piece(s), "
                   "genus {} with them; {}, {} without)",
                   filled, keep_plain ? "left out" : "filled", repaired.topology.components, repaired.topology.genus,
                   plain.topology.components, plain.topology.genus);
      if (keep_plain) {
        r.masks = std::move(plain_masks);
        set.SetMasks(plain_set_masks);
      } else {
        plain = std::move(repaired);
      }
    }
    r.voxels = std::move(plain.hull);
    r.hull = plain.stats;
  } else {
    r.voxels = VisualHull(set, o, &r.hull);
  }
  r.removed_component_voxels = RemoveSmallComponents(r.voxels, o.min_component_fraction, &r.voxel_components);
  const int pad = std::max(2 + static_cast<int>(std::ceil(o.bbox_margin_mm / o.voxel_mm)),
                           3 + static_cast<int>(std::ceil(o.close_radius_mm / o.voxel_mm)));
  CropToSolid(r.voxels, pad);
  r.timings.hull = Since(t);
  spdlog::info("visual hull: {} voxels of {} mm in a {}x{}x{} grid ({} cells tested, {} projections) in {:.3f} s",
               r.hull.voxels, o.voxel_mm, r.voxels.dims.x(), r.voxels.dims.y(), r.voxels.dims.z(), r.hull.cells_tested,
               r.hull.projections, r.timings.hull);

  t = std::chrono::steady_clock::now();
  // Hull-consistent silhouettes: each view's mask becomes what the hull covers there: its own pixels
  // that the hull covers (a shadow or a speck this view took for object, which other views rule out,
  // goes) and the pixels well inside the hull's reprojection (a patch this view missed, which the other
  // views keep, comes back). The colour test, the stored masks and the reprojection figures use these;
  // with silhouette_rule, carving keeps them all covered.
  {
    StepTimer step("hull-consistent silhouettes");
    const std::vector<cv::Mat> covered = Reprojection(r.voxels, set.impl().views, o.threads);
    std::vector<cv::Mat> refined(views.size());
    std::size_t before = 0, after = 0;
    double agreement_sum = 0;
    int agreeing_views = 0;
    const Eigen::Vector3d solid_centre = r.voxels.SolidBounds().center();
    for (std::size_t k = 0; k < views.size(); ++k) {
      if (set.UsedForHull(static_cast<int>(k))) {
        // A blob of the mask the hull does not reach at all (a board standing behind the region, which
        // the other views rule out) is clutter, not a disagreement about the object.
        const cv::Mat object_blobs = BlobsTouching(set.impl().views[k].mask, covered[k]);
        const int holes_seen = CountHoles(object_blobs, VoxelFootprintPx(set.impl().views[k], r.voxels.voxel_m, solid_centre));
        r.self_check.max_silhouette_holes = std::max(r.self_check.max_silhouette_holes, holes_seen);
        const double a = MaskIoU(object_blobs, covered[k]);
        agreement_sum += a;
        ++agreeing_views;
        if (a < r.self_check.silhouette_agreement_min) {
          r.self_check.silhouette_agreement_min = a;
          r.self_check.least_agreeing_view = views[k].name;
        }
      }
      // The hull's voxels are 1.5 - 2 px across: next to the reprojection's edge, the view's own mask
      // decides (one pixel either way).
      cv::Mat inner, near;
      const cv::Mat cross = cv::getStructuringElement(cv::MORPH_CROSS, cv::Size(3, 3));
      cv::erode(covered[k], inner, cross);
      cv::dilate(covered[k], near, cross);
      refined[k] = (set.impl().views[k].mask & near) | inner;
      before += static_cast<std::size_t>(cv::countNonZero(r.masks[k]));
      // The stored masks too (measured: nearer the true masks than the view's own, which include the
      // shadow band the hull rules out; a 5 x 5 disc instead of the cross keeps more of it: cylinder
      // 0.964 vs 0.972 IoU against the truth).
      r.masks[k] = (r.masks[k] & ToOriginalGeometry(near, views[k].camera)) | ToOriginalGeometry(inner, views[k].camera);
      after += static_cast<std::size_t>(cv::countNonZero(r.masks[k]));
    }
    if (agreeing_views) r.self_check.silhouette_agreement_mean = agreement_sum / agreeing_views;
    set.SetMasks(refined);
    spdlog::info("silhouettes made consistent with the hull: {} -> {} pixels", before, after);
  }
  const SilhouetteRays rays(r.voxels, set.impl().views);
  // The hull as the colouring found it, kept for the self-check (and the fallback).
  VoxelGrid hull = r.voxels;
  std::string colouring_failed;  // ColourVoxels gave up (carved too much): the result is the hull
  if (o.colouring) {
    const std::vector<uint8_t> limit = r.voxels.occupied;
    try {
      StepTimer step("colouring passes");
      r.colouring = ColourVoxels(r.voxels, set, o, o.silhouette_rule ? &rays : nullptr);
    } catch (const ReconstructionError& e) {
      if (!o.self_check) throw;
      colouring_failed = e.what();
      r.voxels = hull;
    }
    StepTimer step("closing");
    r.closed_voxels = CloseWithin(r.voxels, limit, o.close_radius_mm / o.voxel_mm, o.preserve_topology, o.threads);
    if (colouring_failed.empty()) spdlog::info("voxel colouring: {} passes, {} voxels carved ({} refilled by the closing), {} surface voxels, mean "
                 "deviation {:.1f}, {:.3f} s",
                 r.colouring.iterations, r.colouring.carved, r.closed_voxels, r.colouring.surface_voxels,
                 r.colouring.mean_deviation, Since(t));
  }
  auto clean_up = [&](VoxelGrid& g, int* components_out) {
    int components = 0;
    const std::size_t removed = RemoveSmallComponents(g, o.min_component_fraction, &components);
    if (components_out) *components_out = components;
    CropToSolid(g, pad);
    const std::size_t filled = FillCavities(g);
    if (g.Count() == 0) throw ReconstructionError("no voxel is left after clean-up");
    return std::make_pair(removed, filled);
  };
  int components = 0;
  std::optional<StepTimer> clean_step(std::in_place, "clean-up and paint");
  const auto [removed, filled] = clean_up(r.voxels, &components);
  r.removed_component_voxels += removed;
  r.voxel_components = std::max(r.voxel_components, components);
  r.cavity_voxels_filled = filled;
  // Colour the surface as it is now (clean-up and carving expose voxels never painted).
  PaintVoxels(r.voxels, set, o);
  clean_step.reset();
  r.timings.colouring = Since(t);

  t = std::chrono::steady_clock::now();
  std::optional<StepTimer> mesh_step(std::in_place, "mesh and topology");
  r.mesh = VoxelSurface(r.voxels, o);
  r.topology = AnalyzeTopology(r.mesh);
  mesh_step.reset();
  auto reprojection = [&](const TriangleMesh& mesh, std::vector<double>& iou) {
    iou.assign(views.size(), 0.0);
    ParallelFor(o.threads, static_cast<int>(views.size()), [&](int i) {
      const auto k = static_cast<std::size_t>(i);
      iou[k] = MaskIoU(RenderMask(mesh, views[k].camera, views[k].table_from_camera), r.masks[k]);
    });
    double sum = 0, mn = 1;
    int used = 0;
    for (std::size_t k = 0; k < views.size(); ++k)
      if (set.UsedForHull(static_cast<int>(k))) {
        sum += iou[k];
        mn = std::min(mn, iou[k]);
        ++used;
      }
    return std::make_pair(used ? sum / used : 0.0, used ? mn : 0.0);
  };
  std::vector<double> iou;
  {
    StepTimer step("mesh reprojection");
    std::tie(r.mean_reprojection_iou, r.min_reprojection_iou) = reprojection(r.mesh, iou);
  }

  // Self-check (issue #16): the coloured result against its own visual hull.
  SelfCheck& sc = r.self_check;
  sc.colouring_run = o.colouring;
  if (o.colouring) {
    StepTimer step("self-check (the hull's mesh and reprojection)");
    clean_up(hull, nullptr);
    r.hull_mesh = VoxelSurface(hull, o);
    const MeshTopology ht = AnalyzeTopology(r.hull_mesh);
    std::vector<double> hull_iou;
    std::tie(sc.hull_iou_mean, sc.hull_iou_min) = reprojection(r.hull_mesh, hull_iou);
    sc.hull_components = ht.components;
    sc.hull_genus = ht.genus;
    sc.hull_volume_m3 = SignedVolume(r.hull_mesh);
    sc.coloured_iou_mean = r.mean_reprojection_iou;
    sc.coloured_iou_min = r.min_reprojection_iou;
    sc.coloured_components = r.topology.components;
    sc.coloured_genus = r.topology.genus;
    sc.coloured_volume_m3 = SignedVolume(r.mesh);
    sc.inconsistent_fraction =
        r.colouring.tested_final ? static_cast<double>(r.colouring.inconsistent_final) / r.colouring.tested_final : 0.0;
    std::vector<std::string> why;
    if (!colouring_failed.empty()) why.push_back(colouring_failed);
    if (sc.coloured_components > sc.hull_components)
      why.push_back(fmt::format("colouring split the object into {} pieces (the hull has {})", sc.coloured_components,
                                sc.hull_components));
    // Carving keeps the voxels' (6, 26) topology; the marching cubes table reads about 1 in 170
    // simple removals differently (tests/planner: SimpleVoxelsKeepTheMarchingCubesSurfaceTopology), so
    // one tunnel more on the mesh is that ambiguity, reported but not a fallback; a closed hole or two
    // tunnels more are colouring's doing.
    std::string note;
    if (sc.coloured_genus < sc.hull_genus || sc.coloured_genus > sc.hull_genus + 1)
      why.push_back(fmt::format("colouring changed the genus from the hull's {} to {}", sc.hull_genus, sc.coloured_genus));
    else if (sc.coloured_genus != sc.hull_genus)
      note = fmt::format("the mesh has one tunnel more than the hull's (genus {} vs {}): within what the marching "
                         "cubes table reads differently from carving's simple-voxel test, so the coloured result is "
                         "kept, but its topology is not the silhouettes'",
                         sc.coloured_genus, sc.hull_genus);
    if (sc.coloured_iou_mean < sc.hull_iou_mean - o.self_check_iou_margin ||
        sc.coloured_iou_min < sc.hull_iou_min - 2 * o.self_check_iou_margin)
      why.push_back(fmt::format("the coloured mesh fits the silhouettes worse (reprojection IoU mean {:.3f}, min {:.3f}; "
                                "hull {:.3f}, {:.3f})",
                                sc.coloured_iou_mean, sc.coloured_iou_min, sc.hull_iou_mean, sc.hull_iou_min));
    // Run-away carving: still as strong as its first pass this deep below the hull.
    const auto& per_pass = r.colouring.carved_per_pass;
    const RunawayCheck run = CheckRunawayCarving(per_pass, o);
    sc.runaway_pass = run.pass;
    sc.runaway_ratio = run.ratio;
    sc.runaway_carving = run.runaway;
    if (run.runaway)
      why.push_back(fmt::format(
          "carving did not settle: pass {} ({:.0f} mm below the hull) still removed {} voxels against the first "
          "pass's {} (ratio {:.2f} > {:.2f}): it dug under what a silhouette missed instead of down to a "
          "consistent surface",
          run.pass, run.pass * o.voxel_mm, per_pass[run.pass - 1], per_pass.front(), run.ratio,
          o.self_check_max_runaway_ratio));
    if (sc.inconsistent_fraction > o.self_check_max_inconsistent)
      why.push_back(fmt::format("{:.0f} % of the final surface still fails the consistency test (the test does not fit "
                                "these images: a higher --threshold or --adaptive)",
                                100 * sc.inconsistent_fraction));
    if (!why.empty() && o.self_check) {
      sc.fell_back = true;
      for (std::size_t k = 0; k < why.size(); ++k) sc.reason += (k ? "; " : "") + why[k];
      spdlog::warn("reconstruction degraded: {}; the result is the visual hull", sc.reason);
      r.voxels = std::move(hull);
      PaintVoxels(r.voxels, set, o);
      r.mesh = VoxelSurface(r.voxels, o);
      r.topology = AnalyzeTopology(r.mesh);
      std::tie(r.mean_reprojection_iou, r.min_reprojection_iou) = reprojection(r.mesh, iou);
    } else if (!why.empty()) {
      sc.reason = "self-check off; it would have fallen back: " + why.front();
      spdlog::warn("reconstruction: {}", sc.reason);
    } else if (!note.empty()) {
      // Degraded, not silent: a tunnel the object may not have changes the grasp panel (issue #16's
      // suite: cylinder and teapot on the colour-model path, teapot glossy).
      sc.extra_tunnel = true;
      sc.reason = note;
      spdlog::warn("reconstruction degraded: {}", note);
    }
  }
  // A check the result fails whatever colouring did: its reason is added, the log warns.
  auto degrade = [&sc](const std::string& why) {
    sc.reason += (sc.reason.empty() ? "" : "; ") + why;
    spdlog::warn("reconstruction degraded: {}", why);
  };
  if (sc.silhouette_agreement_min < o.self_check_min_silhouette_agreement) {
    sc.silhouettes_disagree = true;
    const std::string why = fmt::format(
        "the views' silhouettes disagree: view {} covers only {:.3f} IoU of what the visual hull of all views covers "
        "there (mean {:.3f}; below {:.2f}): the silhouette method ({}) does not fit these images; with a background "
        "pass (scan.background_pass: true) or given masks the silhouettes are measured, not guessed",
        sc.least_agreeing_view, sc.silhouette_agreement_min, sc.silhouette_agreement_mean,
        o.self_check_min_silhouette_agreement, SilhouetteMethodName(r.silhouette_method));
    degrade(why);
  }
  if (o.ground_plane) {
    // The hull (the silhouettes' verdict, before colouring) must stand on the plate.
    const Eigen::AlignedBox3d solid = (sc.fell_back || !o.colouring ? r.voxels : hull).SolidBounds();
    if (!solid.isEmpty()) {
      sc.hull_above_plate_mm = std::max(0.0, (solid.min().z() - o.ground_margin_mm * 1e-3) * 1e3);
      if (sc.hull_above_plate_mm > o.self_check_max_plate_gap_voxels * o.voxel_mm + 1e-6) {
        sc.floats_above_plate = true;
        const std::string why = fmt::format(
            "the visual hull floats {:.1f} mm above the plate (more than {} voxels): an object on the turntable "
            "stands on it, so the silhouettes ({}) missed its lower part; with a background pass "
            "(scan.background_pass: true) or given masks the silhouettes are measured, not guessed",
            sc.hull_above_plate_mm, o.self_check_max_plate_gap_voxels, SilhouetteMethodName(r.silhouette_method));
        degrade(why);
      }
    }
  }
  // A tunnel through the object is seen through by the views that look along it: their silhouettes
  // have a hole there. A hull with more tunnels than any one view's silhouette has holes made them by
  // carving from several views together (a missed patch under the spout), not from a hole anyone saw.
  {
    const int genus = sc.fell_back || !o.colouring ? r.topology.genus : sc.hull_genus;
    if (genus > sc.max_silhouette_holes) {
      sc.unseen_tunnels = true;
      const std::string why = fmt::format(
          "the visual hull has {} tunnel(s) but no view's silhouette has more than {} hole(s): tunnels no camera saw "
          "through, carved by several views' silhouettes together (an object part coloured like what lies behind it)",
          genus, sc.max_silhouette_holes);
      degrade(why);
    }
  }
  if (r.topology.components > 1) {
    sc.several_pieces = true;
    const std::string why = fmt::format(
        "the result is in {} pieces: one object is expected on the turntable, so the silhouettes ({}) cut it apart "
        "(a part coloured like what lies behind it) or something else stands in the scan volume",
        r.topology.components, SilhouetteMethodName(r.silhouette_method));
    degrade(why);
  }
  r.views.resize(views.size());
  for (std::size_t k = 0; k < views.size(); ++k) {
    ViewReport& vr = r.views[k];
    vr.name = views[k].name;
    vr.used_for_hull = set.UsedForHull(static_cast<int>(k));
    vr.mask_pixels = static_cast<std::size_t>(cv::countNonZero(r.masks[k]));
    vr.reprojection_iou = iou[k];
  }
  r.timings.surface = Since(t);
  r.timings.total = Since(start);
  util::ReturnFreedMemory();  // the steps' freed buffers back to the kernel (util/memory.h)
  spdlog::info("mesh: {} vertices, {} faces, {} components, genus {}, {} boundary edges; reprojection IoU mean {:.4f} "
               "min {:.4f}; total {:.3f} s",
               r.topology.vertices, r.topology.faces, r.topology.components, r.topology.genus,
               r.topology.boundary_edges, r.mean_reprojection_iou, r.min_reprojection_iou, r.timings.total);
  return r;
}

}  // namespace ngarig::planner
