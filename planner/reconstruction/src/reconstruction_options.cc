#include "ngarig/planner/reconstruction_options.h"

#include <cmath>
#include <sstream>

namespace ngarig::planner {
namespace {

[[noreturn]] void Bad(const std::string& what) { throw InputError("reconstruction options: " + what); }

std::string Num(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

void Range(const char* name, double v, double lo, double hi, const char* unit = "") {
  if (!(v >= lo && v <= hi) || !std::isfinite(v))
    Bad(std::string(name) + " must be in [" + Num(lo) + ", " + Num(hi) + "]" + unit + ", got " + Num(v));
}

}  // namespace

const char* SilhouetteMethodName(SilhouetteMethod m) {
  switch (m) {
    case SilhouetteMethod::kAuto: return "auto";
    case SilhouetteMethod::kGiven: return "given";
    case SilhouetteMethod::kBackground: return "background";
    case SilhouetteMethod::kDarkThreshold: return "dark";
    case SilhouetteMethod::kColourModel: return "colour-model";
    case SilhouetteMethod::kPredicted: return "predicted";
  }
  return "?";
}

SilhouetteMethod SilhouetteMethodFromName(const std::string& name) {
  for (auto m : {SilhouetteMethod::kAuto, SilhouetteMethod::kGiven, SilhouetteMethod::kBackground,
                 SilhouetteMethod::kDarkThreshold, SilhouetteMethod::kColourModel, SilhouetteMethod::kPredicted})
    if (name == SilhouetteMethodName(m)) return m;
  throw InputError("unknown silhouette method '" + name + "': use auto, given, background, dark, colour-model or predicted");
}

const char* ConsistencyMeasureName(ConsistencyMeasure m) {
  switch (m) {
    case ConsistencyMeasure::kPixels: return "pixels";
    case ConsistencyMeasure::kViewMeans: return "view-means";
    case ConsistencyMeasure::kRobust: return "robust";
  }
  return "?";
}

ConsistencyMeasure ConsistencyMeasureFromName(const std::string& name) {
  for (auto m : {ConsistencyMeasure::kPixels, ConsistencyMeasure::kViewMeans, ConsistencyMeasure::kRobust})
    if (name == ConsistencyMeasureName(m)) return m;
  throw InputError("unknown consistency measure '" + name + "': use pixels, view-means or robust");
}

const char* SurfaceMethodName(SurfaceMethod m) {
  return m == SurfaceMethod::kMarchingCubes ? "marching-cubes" : "convex-hull";
}

SurfaceMethod SurfaceMethodFromName(const std::string& name) {
  if (name == "marching-cubes" || name == "mc") return SurfaceMethod::kMarchingCubes;
  if (name == "convex-hull" || name == "delaunay") return SurfaceMethod::kConvexHull;
  throw InputError("unknown surface method '" + name + "': use marching-cubes or convex-hull");
}

void SilhouetteOptions::Check() const {
  Range("silhouette.shadow_min_ratio", shadow_min_ratio, 0, 1);
  Range("silhouette.shadow_max_ratio", shadow_max_ratio, shadow_min_ratio, 1);
  Range("silhouette.background_chi2", background_chi2, 0.5, 1000);
  Range("silhouette.dark_threshold", dark_threshold, 0, 1);
  Range("silhouette.dark_dilate_px", dark_dilate_px, 0, 100, " px");
  Range("silhouette.dark_erode_px", dark_erode_px, 0, 100, " px");
  Range("silhouette.region_radius_m", region_radius_m, 0.001, 10, " m");
  Range("silhouette.region_height_m", region_height_m, 0.001, 10, " m");
  Range("silhouette.colour_model_min_probability", colour_model_min_probability, 0, 1);
  Range("silhouette.open_px", open_px, 0, 50, " px");
  Range("silhouette.close_px", close_px, 0, 50, " px");
  Range("silhouette.min_blob_px", min_blob_px, 0, 1e7, " px");
  Range("silhouette.max_hole_px", max_hole_px, 0, 1e7, " px");
}

void ReconstructionOptions::Check() const {
  if (!(voxel_mm >= 0.1 && voxel_mm <= 100))
    Bad("voxel_mm must be in [0.1, 100] mm, got " + Num(voxel_mm) + (voxel_mm > 0 && voxel_mm < 0.1 ? " (metres? the option is in millimetres)" : ""));
  if (max_voxel_px != 0) Range("max_voxel_px", max_voxel_px, 0.5, 50, " px (or 0: off)");
  if (coarse_levels < 0 || coarse_levels > 8) Bad("coarse_levels must be in 0..8, got " + std::to_string(coarse_levels));
  if (!region.isEmpty() && !(region.sizes().array() > 0).all()) Bad("region must have a positive size on every axis");
  Range("ground_margin_mm", ground_margin_mm, -100, 100, " mm");
  if (min_views < 1) Bad("min_views must be at least 1, got " + std::to_string(min_views));
  Range("min_view_fraction", min_view_fraction, 0, 1);
  Range("bbox_margin_mm", bbox_margin_mm, 0, 1000, " mm");
  if (hull_veto_views < 1 || hull_veto_views > 100) Bad("hull_veto_views must be in 1..100, got " + std::to_string(hull_veto_views));
  if (hole_confirm_views < 0 || hole_confirm_views > 100)
    Bad("hole_confirm_views must be in 0..100, got " + std::to_string(hole_confirm_views));
  Range("hole_confirm_fraction", hole_confirm_fraction, 0, 1);
  if (!(threshold > 0) || !std::isfinite(threshold)) Bad("threshold must be a positive number (8-bit levels), got " + Num(threshold));
  Range("adaptive_gain", adaptive_gain, 0, 10);
  Range("threshold_brightness_ref", threshold_brightness_ref, 0, 255, " levels");
  Range("threshold_dark_floor", threshold_dark_floor, 0, 1);
  Range("max_view_angle_deg", max_view_angle_deg, 1, 90, " deg");
  Range("min_support", min_support, 0, 1);
  if (min_footprint_px < 1) Bad("min_footprint_px must be at least 1");
  if (max_iterations < 1 || max_iterations > 100000) Bad("max_iterations must be in 1..100000");
  Range("max_carved_fraction", max_carved_fraction, 0, 1);
  Range("max_carve_depth_mm", max_carve_depth_mm, 0, 10000, " mm");
  Range("close_radius_mm", close_radius_mm, 0, 1000, " mm");
  Range("min_component_fraction", min_component_fraction, 0, 1);
  Range("self_check_iou_margin", self_check_iou_margin, 0, 0.5);
  Range("self_check_max_inconsistent", self_check_max_inconsistent, 0, 1);
  Range("self_check_min_silhouette_agreement", self_check_min_silhouette_agreement, 0, 1);
  Range("self_check_runaway_depth_mm", self_check_runaway_depth_mm, 0, 1000);
  Range("self_check_max_runaway_ratio", self_check_max_runaway_ratio, 0, 10);
  Range("self_check_max_plate_gap_voxels", self_check_max_plate_gap_voxels, 0, 1000);
  if (threads < 0 || threads > 1024) Bad("threads must be in 0..1024 (0 = all cores)");
  silhouette.Check();
}

int HoleConfirmViews(int used, const ReconstructionOptions& o) {
  if (o.hole_confirm_views == 0 || used <= 0) return 0;
  const int share = static_cast<int>(std::lround(o.hole_confirm_fraction * used));
  return std::min(used, std::max(o.hole_confirm_views, share));
}

}  // namespace ngarig::planner
