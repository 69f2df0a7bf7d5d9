#include "ngarig/planner/reconstruction_option_table.h"

#include <fmt/format.h>

#include <sstream>

namespace ngarig::planner {
namespace {

using util::FormatOptionNumber;
using util::ParseOptionBool;
using util::ParseOptionNumber;
using O = ReconstructionOptions;
using S = SilhouetteOptions;
using F = ReconstructionOptionField;

F Num(const char* key, double O::*m, const char* unit, const char* help) {
  return util::NumberOption<O>(key, util::Field(m), unit, help);
}
F Int(const char* key, int O::*m, const char* unit, const char* help) {
  return util::IntegerOption<O>(key, util::Field(m), unit, help);
}
F Bool(const char* key, bool O::*m, const char* help) { return util::BoolOption<O>(key, util::Field(m), help); }
F SilNum(const char* key, double S::*m, const char* unit, const char* help) {
  return util::NumberOption<O>(key, util::Field(&O::silhouette, m), unit, help);
}
F SilInt(const char* key, int S::*m, const char* unit, const char* help) {
  return util::IntegerOption<O>(key, util::Field(&O::silhouette, m), unit, help);
}
F SilBool(const char* key, bool S::*m, const char* help) {
  return util::BoolOption<O>(key, util::Field(&O::silhouette, m), help);
}
// A name field: its enum's name functions.
template <class E>
F Name(const char* key, E O::*m, std::vector<std::string> choices, const char* (*name)(E), E (*from)(const std::string&),
       const char* help) {
  return util::NameOption<O>(key, util::Field(m), std::move(choices), name, from, help);
}

F Region() {
  return {"region", "box", "m",
          "the box the object lies in, x0,y0,z0,x1,y1,z1 (views' frame); \"\" = found from the cameras",
          {},
          [](const O& o) {
            if (o.region.isEmpty()) return std::string();
            const auto &a = o.region.min(), &b = o.region.max();
            return fmt::format("{},{},{},{},{},{}", FormatOptionNumber(a.x()), FormatOptionNumber(a.y()), FormatOptionNumber(a.z()),
                               FormatOptionNumber(b.x()), FormatOptionNumber(b.y()), FormatOptionNumber(b.z()));
          },
          [](O& o, const std::string& t) {
            if (t.empty()) {
              o.region = Eigen::AlignedBox3d();
              return;
            }
            std::vector<double> v;
            std::stringstream in(t);
            for (std::string tok; std::getline(in, tok, ',');) v.push_back(ParseOptionNumber(tok));
            if (v.size() != 6 || !(v[3] > v[0] && v[4] > v[1] && v[5] > v[2]))
              throw InputError("give six numbers x0,y0,z0,x1,y1,z1 (metres) with x1 > x0, y1 > y0, z1 > z0");
            o.region = Eigen::AlignedBox3d(Eigen::Vector3d(v[0], v[1], v[2]), Eigen::Vector3d(v[3], v[4], v[5]));
          }};
}

std::vector<F> MakeFields() {
  std::vector<F> f;
  // volume
  f.push_back(Num("voxel_mm", &O::voxel_mm, "mm", "finest voxel edge"));
  f.push_back(Num("max_voxel_px", &O::max_voxel_px, "px",
                  "... made finer where it would be more pixels than this in the typical view (0: off)"));
  f.push_back(Int("coarse_levels", &O::coarse_levels, "levels", "coarse-to-fine levels above the finest (0: one pass)"));
  f.push_back(Region());
  f.push_back(Bool("clip_silhouettes_to_region", &O::clip_silhouettes_to_region,
                   "with a region: silhouettes cleared outside its projection"));
  f.push_back(Bool("ground_plane", &O::ground_plane, "the object stands on the plate: voxels above z = 0 only"));
  f.push_back(Num("ground_margin_mm", &O::ground_margin_mm, "mm", "the first voxel layer's bottom above the plate"));
  f.push_back(Int("min_views", &O::min_views, "views", "views a voxel must lie in to be kept (and be seen by to be tested)"));
  f.push_back(Num("min_view_fraction", &O::min_view_fraction, "fraction", "... and this fraction of the views"));
  f.push_back(Num("bbox_margin_mm", &O::bbox_margin_mm, "mm", "padding around the visual hull's box"));
  f.push_back(Int("hull_veto_views", &O::hull_veto_views, "views", "views that must see background to cut the hull"));
  f.push_back(Int("hole_confirm_views", &O::hole_confirm_views, "views",
                  "a small silhouette hole stays open when this many views see through it, at least (0 = fill every one)"));
  f.push_back(Num("hole_confirm_fraction", &O::hole_confirm_fraction, "fraction",
                  "... and this fraction of the views that see the object, rounded (0.2: 4 of 20)"));
  f.push_back(Bool("repair_silhouettes", &O::repair_silhouettes,
                   "fill silhouette pixels one view misses and the other views see as object"));
  // colouring
  f.push_back(Bool("colouring", &O::colouring, "voxel colouring (false: the visual hull only)"));
  f.push_back(Name("measure", &O::measure, {"pixels", "view-means", "robust"}, &ConsistencyMeasureName,
                   &ConsistencyMeasureFromName, "what eq. (4) is taken over: pixels (the paper), view-means, robust"));
  f.push_back(Num("threshold", &O::threshold, "levels", "colour consistency, eq. (4): dR + dG + dB, 8-bit levels"));
  f.push_back(Bool("adaptive_threshold", &O::adaptive_threshold, "the footprint's own texture raises the threshold"));
  f.push_back(Num("adaptive_gain", &O::adaptive_gain, "", "the texture term's weight (0..10)"));
  f.push_back(Num("threshold_brightness_ref", &O::threshold_brightness_ref, "levels",
                  "views seeing a voxel darker than this on average: the threshold shrinks in proportion (0: off)"));
  f.push_back(Num("threshold_dark_floor", &O::threshold_dark_floor, "fraction",
                  "... to at least this fraction of itself"));
  f.push_back(Bool("normalise_shading", &O::normalise_shading,
                   "compare brightness-normalised colours (false: raw RGB, the paper)"));
  f.push_back(Bool("exclude_highlights", &O::exclude_highlights, "views seeing a specular highlight on a voxel are left out of its test"));
  f.push_back(Num("max_view_angle_deg", &O::max_view_angle_deg, "deg", "views more oblique than this are not tested"));
  f.push_back(Num("min_support", &O::min_support, "fraction",
                  "carve only where this fraction of the surface neighbours fail too (0: the paper)"));
  f.push_back(Bool("preserve_topology", &O::preserve_topology, "carving keeps the hull's topology (false: the paper)"));
  f.push_back(Bool("silhouette_rule", &O::silhouette_rule, "carving keeps every silhouette pixel's last voxel (false: the paper)"));
  f.push_back(Int("min_footprint_px", &O::min_footprint_px, "px", "fewer visible foreground pixels: not tested"));
  f.push_back(Int("max_iterations", &O::max_iterations, "passes", "carving passes at most"));
  f.push_back(Num("max_carved_fraction", &O::max_carved_fraction, "fraction", "carving more of the hull is an error"));
  f.push_back(Num("max_carve_depth_mm", &O::max_carve_depth_mm, "mm", "never carve deeper below the hull (0: no limit)"));
  f.push_back(Num("close_radius_mm", &O::close_radius_mm, "mm", "after carving, close pits narrower than this ball (0: none)"));
  // self-check
  f.push_back(Bool("self_check", &O::self_check, "worse than the visual hull -> the hull, exit 4 \"degraded\""));
  f.push_back(Num("self_check_iou_margin", &O::self_check_iou_margin, "IoU", "reprojection IoU the result may lose against its hull"));
  f.push_back(Num("self_check_max_inconsistent", &O::self_check_max_inconsistent, "fraction",
                  "more of the final surface failing the test is degraded"));
  f.push_back(Num("self_check_min_silhouette_agreement", &O::self_check_min_silhouette_agreement, "IoU",
                  "a view's silhouette covering less of the hull's is degraded"));
  f.push_back(Num("self_check_runaway_depth_mm", &O::self_check_runaway_depth_mm, "mm",
                  "run-away carving: the pass this deep below the hull is compared with the first"));
  f.push_back(Num("self_check_max_runaway_ratio", &O::self_check_max_runaway_ratio, "fraction",
                  "... carving more than this of the first pass's there: the hull, degraded (0: off)"));
  f.push_back(Int("self_check_max_plate_gap_voxels", &O::self_check_max_plate_gap_voxels, "voxels",
                  "a hull floating higher above the plate is degraded"));
  // surface
  f.push_back(Name("surface", &O::surface, {"marching-cubes", "convex-hull"}, &SurfaceMethodName, &SurfaceMethodFromName,
                   "marching-cubes (keeps the handle's hole) | convex-hull (the paper's Delaunay)"));
  f.push_back(Bool("smooth", &O::smooth, "Taubin-smooth the marching-cubes mesh"));
  f.push_back(Num("min_component_fraction", &O::min_component_fraction, "fraction",
                  "voxel components smaller than this part of the largest are dropped"));
  f.push_back(Int("threads", &O::threads, "threads", "worker threads (0: all cores)"));
  // silhouettes
  f.push_back({"silhouette", "name", "", "auto | background | predicted | colour-model | dark | given",
               {"auto", "given", "background", "dark", "colour-model", "predicted"},
               [](const O& o) { return std::string(SilhouetteMethodName(o.silhouette.method)); },
               [](O& o, const std::string& t) { o.silhouette.method = SilhouetteMethodFromName(t); }});
  f.push_back(SilNum("silhouette_background_chi2", &S::background_chi2, "chi2",
                     "background difference: object above this many noise levels squared"));
  f.push_back(SilNum("silhouette_shadow_min_ratio", &S::shadow_min_ratio, "fraction", "a shadow darkens the background to at least this"));
  f.push_back(SilNum("silhouette_shadow_max_ratio", &S::shadow_max_ratio, "fraction", "... and to at most this"));
  f.push_back(SilBool("silhouette_background_inclusive", &S::background_inclusive, "keep shadows as object"));
  f.push_back(SilNum("silhouette_dark_threshold", &S::dark_threshold, "grey 0..1", "dark path: object brighter than this"));
  f.push_back(SilInt("silhouette_dark_dilate_px", &S::dark_dilate_px, "px", "dark path: then dilate by this radius"));
  f.push_back(SilInt("silhouette_dark_erode_px", &S::dark_erode_px, "px", "dark path: then erode by this radius"));
  f.push_back(SilNum("silhouette_region_radius_m", &S::region_radius_m, "m", "colour model: the object's cylinder radius"));
  f.push_back(SilNum("silhouette_region_height_m", &S::region_height_m, "m", "colour model: the object's cylinder height"));
  f.push_back(SilNum("silhouette_colour_model_min_probability", &S::colour_model_min_probability, "fraction",
                     "colour model: a colour rarer than this in the background is object"));
  f.push_back(SilInt("silhouette_open_px", &S::open_px, "px", "clean-up: opening radius (0: none)"));
  f.push_back(SilInt("silhouette_close_px", &S::close_px, "px", "clean-up: closing radius (0: none)"));
  f.push_back(SilInt("silhouette_min_blob_px", &S::min_blob_px, "px", "object blobs smaller than this are dropped"));
  f.push_back(SilInt("silhouette_max_hole_px", &S::max_hole_px, "px", "holes smaller than this are filled (the handle's is larger)"));
  return f;
}

}  // namespace

const std::vector<ReconstructionOptionField>& ReconstructionOptionFields() {
  static const std::vector<ReconstructionOptionField> k = MakeFields();
  return k;
}

const ReconstructionOptionField* FindReconstructionOption(const std::string& key, bool* inverted) {
  // The rig.yaml names from before the table (docs/rig-config.md), kept.
  static const std::vector<std::pair<std::string, std::string>> kOlder = {
      {"close_mm", "close_radius_mm"}, {"adaptive", "adaptive_threshold"}, {"hull_only", "colouring"},
      {"raw_shading", "normalise_shading"}, {"max_hole_px", "silhouette_max_hole_px"}};
  std::string name = key;
  if (inverted) *inverted = key == "hull_only" || key == "raw_shading";
  for (const auto& [older, now] : kOlder)
    if (key == older) name = now;
  for (const auto& f : ReconstructionOptionFields())
    if (f.key == name) return &f;
  return nullptr;
}

void SetReconstructionOption(ReconstructionOptions& o, const std::string& key, const std::string& value) {
  bool inverted = false;
  const ReconstructionOptionField* f = FindReconstructionOption(key, &inverted);
  if (!f) {
    std::string known;
    for (const auto& g : ReconstructionOptionFields()) known += (known.empty() ? "" : ", ") + g.key;
    throw InputError(fmt::format("reconstruction options: no option '{}' (known: {})", key, known));
  }
  try {
    if (inverted) f->set(o, ParseOptionBool(value) ? "false" : "true");
    else f->set(o, value);
  } catch (const InputError& e) {
    throw InputError(fmt::format("{}: {}", key, e.what()));
  }
}

}  // namespace ngarig::planner
