#pragma once
// Options of the reconstruction (paper section 3: silhouettes, voxels, the colour-consistency test of
// eq. (4), coarse to fine as Fig. 11) and of the surface made from the voxels. docs/reconstruction.md.
//
// Units: lengths in metres, except the fields whose name ends in _mm (millimetres, as the CLI's
// --voxel-mm) and _px (pixels). Colour levels are 8-bit (0..255).
#include "ngarig/util/input_error.h"
#include <Eigen/Geometry>
#include <stdexcept>
#include <string>

namespace ngarig::planner {

// Bad input or a bad option (exit code 2 in the CLI).
using InputError = util::InputError;  // ngarig/util/input_error.h: the one InputError

// How the silhouettes (object masks) are made.
enum class SilhouetteMethod {
  kAuto,           // kGiven when every view carries a mask, else kBackground when every view has a
                   // background image, else kPredicted
  kGiven,          // the views' own masks (CalibratedView::mask)
  kBackground,     // difference from the empty-turntable image of the same pose, shadow-aware
  kDarkThreshold,  // the Middlebury recipe: grey level above a threshold on a dark background, then
                   // dilate and erode (dinoSparseRing/README.txt)
  kColourModel,    // a colour model of plate and background learnt from pixels whose rays miss the
                   // object's region (known geometry), then per-pixel classification
  kPredicted,      // each view's background predicted from the other views (the plate is fixed to
                   // the table frame, the room to the camera), then the background difference
};
const char* SilhouetteMethodName(SilhouetteMethod m);  // "auto", "given", "background", "dark", "colour-model", "predicted"
SilhouetteMethod SilhouetteMethodFromName(const std::string& name);  // throws InputError listing the names

struct SilhouetteOptions {
  SilhouetteMethod method = SilhouetteMethod::kAuto;
  // kBackground: a pixel is object when its colour differs from the background frame's by more than
  // the frame's own noise explains: per channel the difference (after a per-channel gain measured
  // outside the object's region) over the noise's standard deviation (measured there too, per
  // background level), squared, averaged over the channels (a chi-square per degree of freedom, 1 on
  // average for noise); object where its 3 x 3 median exceeds background_chi2 or the pixel's own value
  // 3 x background_chi2. Dark, grey and blue-ish object pixels over a similar background are found as
  // long as they differ by a few noise levels.
  double background_chi2 = 4.0;  // 0.5..1000
  // A shadow the object casts on the plate darkens the background by one factor a and keeps its
  // colour: a pixel that a * background explains within the
  // noise (the same chi-square test) is shadow, not object. Object pixels the rule takes for shadow
  // (a grey object over a grey plate) come back where the other views' hull covers them
  // (ReconstructionOptions::repair_silhouettes). background_inclusive = true keeps shadows as object
  // (the hull then has to rule them out: it cannot under an overhang, where every view sees shadow).
  double shadow_min_ratio = 0.25;  // 0..1
  // Only deep shadows are taken for shadow: a in [shadow_min_ratio, shadow_max_ratio]. A lighter
  // darkening is kept as object, since a pale object over a paler background (white glaze over the
  // white tag ring: a = 0.8 - 0.93, measured) looks the same, and a missed object pixel cuts a ray out
  // of every view's hull while a kept shadow is cut by the other views. Measured in the simulated rig:
  // the key light's shadow a = 0.40 - 0.48 (penumbra up to 0.76).
  double shadow_max_ratio = 0.75;  // shadow_min_ratio..1
  bool background_inclusive = false;
  // kDarkThreshold (the Middlebury recipe): grey level (Matlab's rgb2gray) above this, 0..1.
  double dark_threshold = 0.19;
  int dark_dilate_px = 10;  // then dilate by this radius, pixels (disc)
  int dark_erode_px = 7;    // then erode by this radius, pixels (disc)
  // kColourModel: the object lies in the cylinder of this radius and height about the table's z axis;
  // pixels whose ray misses it train the background colour model (metres).
  double region_radius_m = 0.22;
  double region_height_m = 0.35;
  double colour_model_min_probability = 0.02;  // a colour seen less often than this in the background
                                               // (fraction of the densest bin) is object
  // Clean-up (every method except kDarkThreshold, which has its own): opening then closing with
  // discs of these radii, pixels (0 = none).
  int open_px = 1;
  int close_px = 1;
  int min_blob_px = 150;  // object blobs smaller than this are dropped, pixels
  // Holes smaller than this are filled, pixels; larger ones stay. A hole in one view's mask drills a
  // tunnel through the whole hull, so misclassified patches must go; the handle's hole only has to
  // stay open in the views that see it widest (~1000 px at 0.72 m), since any one view carves it.
  // 200 measured on the simulated teapot (colour model: genus 5-10 -> 2, p90 4.8-5.9 -> 2.9 mm).
  int max_hole_px = 200;

  void Check() const;  // throws InputError naming the field
};

// What eq. (4)'s standard deviations are taken over.
enum class ConsistencyMeasure {
  kPixels,     // the paper: every pixel of the voxel's footprint in every view that sees it (K pixels)
  kViewMeans,  // each view's footprint mean colour (K views): texture inside one footprint does not count,
               // only disagreement between the views
  kRobust,     // as kViewMeans over the 75 % of the views closest to the median colour (a highlight or a
               // texture edge seen by a few views does not count)
};
const char* ConsistencyMeasureName(ConsistencyMeasure m);                 // "pixels", "view-means", "robust"
ConsistencyMeasure ConsistencyMeasureFromName(const std::string& name);   // throws InputError

// How the voxels become a triangle mesh.
enum class SurfaceMethod {
  kMarchingCubes,  // marching cubes on the occupancy, then Taubin smoothing: closed, 2-manifold, keeps holes
  kConvexHull,     // the paper's Delaunay step: the convex hull of the surface voxels (fills the handle)
};
const char* SurfaceMethodName(SurfaceMethod m);                // "marching-cubes", "convex-hull"
SurfaceMethod SurfaceMethodFromName(const std::string& name);  // throws InputError

struct ReconstructionOptions {
  // ---- volume -------------------------------------------------------------------------------
  double voxel_mm = 2.0;            // finest voxel edge, millimetres (the paper's; see max_voxel_px)
  // The voxel edge is made finer than voxel_mm where voxel_mm would project to more than this many
  // pixels in the typical view (the median over the views, at the point the cameras look at: the
  // region's centre when a region is given): a small object seen close by a long lens (the Middlebury
  // dino: 2 mm is 10 px there) is then reconstructed at its images' resolution, not at a size chosen
  // for another rig. Never finer than voxel_mm / 10. 0 = off (always voxel_mm). The edge used is
  // ReconstructionResult::voxel_mm, in quality.json and the log. Range 0 or [0.5, 50] px.
  double max_voxel_px = 3.0;
  int coarse_levels = 3;            // coarse-to-fine levels above the finest (each doubles the edge);
                                    // 0 = the plain single-resolution pass over the whole region
  // The region searched for the object, metres, in the views' frame (table or world). Empty (the
  // default): found from the cameras, the cube around the point nearest every optical axis that every
  // view sees, clipped to z >= ground margin when ground_plane is set.
  Eigen::AlignedBox3d region;
  // With a region given: every silhouette is cleared outside the region's projection (RegionMask),
  // since no pixel there can show the object (a lit backdrop beside it, a person walking past).
  bool clip_silhouettes_to_region = true;
  bool ground_plane = true;         // the object stands on the plate: voxels only above z = 0 + margin
  double ground_margin_mm = 0.0;    // height of the first voxel layer's bottom above z = 0, millimetres
  int min_views = 2;                // a voxel must lie in at least this many views' images to be kept, and
                                    // be visible in at least this many to be colour-tested
  double min_view_fraction = 0.5;   // ... and in the images of at least this fraction of the views (a voxel
                                    // that few views can see is a ghost of the others' silhouettes)
  double bbox_margin_mm = 4.0;      // padding around the visual hull's bounding box, millimetres
  // Views that must see a voxel as background to remove it from the hull: 1 = the plain visual hull
  // (any one silhouette can cut; the default); 2 = a pixel one view misses (an object colour that happens
  // to match the background behind it there) does not cut a cone out of the object, while everything
  // two views rule out goes. The silhouettes are then made consistent with the hull (each view's mask
  // gets what the hull covers well inside its projection).
  int hull_veto_views = 1;
  // Before the hull: fill the pixels one view's silhouette misses although every other view sees
  // object on their rays (the hull with one more veto view covers them deeply) and that lie inside
  // that view's outline (the convex hull of its blobs). A hole several views see (a handle's) stays.
  // (Measured: a repair hull needing 4 of 20 views to carve fills more of a flat patch the views facing
  // it miss, but closes the mug's handle and costs the teapot 0.04 of mask IoU: 2 it is.)
  bool repair_silhouettes = true;
  // The silhouettes' holes smaller than silhouette.max_hole_px are filled (a speck one view misses
  // drills a tunnel through the whole hull), except where at least this many views see background on
  // the rays through the hole (the hull of the masks with the holes open, needing this many views to
  // carve, leaves it uncovered): a bolt hole several views look through stays open. Only where the
  // silhouettes compare with a measured background (kBackground, kDarkThreshold): a predicted
  // background takes a highlight that stays in place while the table turns for the room. 0 = fill
  // every small hole. Range 0..100 views. How many views: hole_confirm_fraction of the views that see
  // the object, rounded, and at least hole_confirm_views (HoleConfirmViews): a hole seen through over
  // the same arc of the turntable keeps the same verdict on 12, 20 or 36 views (measured: 4 of 12
  // views closes the mug's handle and the bracket's bolt holes, 2 of 20 opens false holes on a glossy
  // teapot).
  int hole_confirm_views = 2;
  double hole_confirm_fraction = 0.2;  // 4 of 20 views (the count chosen on the default rig); 0..1

  // ---- voxel colouring (eq. (4)) -------------------------------------------------------------
  bool colouring = true;            // false: the visual hull only
  // Defaults chosen on the simulated teapot (docs/reconstruction.md has the sweep): the paper's own
  // measure (kPixels) fails on every texture edge and carving then tunnels into the object.
  ConsistencyMeasure measure = ConsistencyMeasure::kViewMeans;
  double threshold = 15.0;          // eq. (4): dR + dG + dB (std. dev. sum, 8-bit levels) below this is consistent
  bool adaptive_threshold = false;  // scale the threshold with the footprint's texture (Slabaugh et al.):
                                    // consistent when dR+dG+dB < threshold + adaptive_gain * mean per-view std
  double adaptive_gain = 1.0;       // the texture term's weight, 0..10
  // Under fixed lights a part of the object lit at a grazing angle, or in shadow, is darker in every
  // view, and the contrast of its texture in the encoded image shrinks with its brightness (an sRGB
  // level v of albedo rho under light E: dv ~ v drho / rho), so a fixed threshold passes free space
  // there that it would carve in the light. Where a voxel's views see it darker than
  // threshold_brightness_ref on average (8-bit levels), the threshold shrinks in proportion, to at
  // least threshold_dark_floor of itself. 0 = off (the threshold everywhere).
  double threshold_brightness_ref = 0;
  double threshold_dark_floor = 0.5;  // 0..1
  // Compare brightness-normalised colours (each pixel scaled to the footprint's mean brightness per
  // view) instead of raw RGB: on a turntable the light does not turn with the object, so a surface
  // point's shading changes from view to view. false = the paper's test on raw RGB.
  bool normalise_shading = true;
  // Leave views that see a specular highlight on the voxel (its colour brighter than the views'
  // median by about the same amount in every channel; at most a quarter of the views) out of the
  // test: the light stays with the room while the object turns, so a highlight is on a surface point
  // in some views only, and carving then digs pits into true, glossy surface. Measured on the suite
  // (glaze, 2 mm): sphere observed p90 6.92 -> 0.96 mm (hull 1.04), dumbbell 4.30 -> 1.00 (hull 1.04),
  // teapot 2.94 -> 2.87; mug 7.59 -> 8.35 and torus/patches 7.18 -> 8.05 worse; the rest within 0.3 mm.
  bool exclude_highlights = true;
  double max_view_angle_deg = 75;   // views seeing the surface more obliquely than this (from the voxels'
                                    // normal) colour the voxel but are not tested (90 = every view): at
                                    // grazing angles a footprint smears the texture and carving tunnels in
  // An inconsistent voxel is carved only when at least this fraction of its tested 26-neighbours on
  // the surface are inconsistent too (0 = the paper: carve every inconsistent voxel). Lone failures on
  // the true surface (texture edges seen with parallax, highlights) then stay, and cannot open a hole
  // that carving would deepen pass after pass. Default 0.5.
  double min_support = 0.5;
  // Carve only voxels whose removal keeps the solid's topology (simple voxels, IsSimpleVoxel), one at
  // a time: the visual hull's components, tunnels (the handle's hole, which the silhouettes show) and
  // cavities stay as they are, and voxel colouring refines the shape only. Lone failures of the test
  // then cannot dig a tunnel through a thin wall or under a spout. A non-simple inconsistent voxel
  // stays until carving its neighbours makes it simple. false = the paper (every inconsistent voxel goes).
  bool preserve_topology = true;
  // Silhouette consistency as a hard rule (issue #16): carving never removes the last solid voxel on
  // the ray of a silhouette pixel (any view), so the result reprojects onto every silhouette as its
  // visual hull does. false = the paper (carving may cut through a silhouette).
  bool silhouette_rule = true;
  int min_footprint_px = 2;         // fewer visible foreground pixels in all views together: not tested
  int max_iterations = 60;          // carving passes (item buffers rebuilt after each)
  double max_carved_fraction = 0.85;  // carving more of the visual hull than this is an error (threshold too low)
  double max_carve_depth_mm = 0.0;  // never carve deeper than this below the visual hull (0 = no limit)
  // After carving, a morphological closing with a ball of this radius (millimetres), kept inside the
  // visual hull, fills the pits and tunnels narrower than the ball that lone failures of the test dig
  // (texture edges, highlights); concavities wider than the ball stay. 0 = none.
  double close_radius_mm = 4.0;

  // ---- self-check (issue #16) ------------------------------------------------------------------
  // After colouring, the result is compared with its own visual hull (SelfCheck in reconstruction.h):
  // more components, another genus, a worse fit to the silhouettes (reprojection IoU mean lower by more
  // than self_check_iou_margin, or min by more than twice it), more than self_check_max_inconsistent of
  // the final surface failing the test, or carving beyond max_carved_fraction: the result is the hull,
  // and the reconstruction is degraded. false: keep the coloured result whatever it is (and warn).
  bool self_check = true;
  double self_check_iou_margin = 0.005;       // 0..0.5
  double self_check_max_inconsistent = 0.30;  // 0..1
  // A view whose silhouette covers less than this IoU of what the hull of all views covers there
  // makes the reconstruction degraded (SelfCheck::silhouettes_disagree). The background path's masks
  // include the shadow band the hull then rules out: 0.81 - 0.90 measured on good suite cases.
  double self_check_min_silhouette_agreement = 0.70;  // 0..1
  // With ground_plane: a visual hull whose lowest voxel lies more than this many voxels above the
  // plate does not stand on it (SelfCheck::floats_above_plate): degraded.
  int self_check_max_plate_gap_voxels = 3;  // 0..1000
  // Run-away carving (SelfCheck::runaway_carving): carving that removes a hull's excess thins out
  // pass by pass as it nears the surface (the excess tapers); carving that digs a pit where a view's
  // silhouette missed the object finds no consistent surface below and goes on as strongly, or more
  // (the pit's walls fail too). When the pass that reaches self_check_runaway_depth_mm below the
  // hull (that depth over voxel_mm passes) still carves more than self_check_max_runaway_ratio of
  // what the first pass carved, the result is the hull (degraded). Measured on issue #16's suite (2 mm,
  // 20 mm): every case it catches is worse than its hull (sphere, cone, torus, bottle, dumbbell with
  // patches: ratio 0.73 - 1.59); the largest ratio of a case better than its hull: 0.63 (mug glaze,
  // a cavity dug layer by layer); teapot glaze 0.19. 0 turns it off.
  double self_check_runaway_depth_mm = 20;   // 0..1000
  double self_check_max_runaway_ratio = 0.7; // 0 (off)..10

  // ---- surface ------------------------------------------------------------------------------
  SurfaceMethod surface = SurfaceMethod::kMarchingCubes;
  bool smooth = true;               // Taubin-smooth the marching-cubes mesh (10 pairs; the topology stays the voxels')
  double min_component_fraction = 0.05;  // 26-connected voxel components smaller than this fraction of the
                                         // largest are dropped (floating voxels)

  int threads = 0;                  // worker threads (0 = all cores)
  SilhouetteOptions silhouette;

  double voxel_m() const { return voxel_mm * 1e-3; }
  // Throws InputError naming the option.
  void Check() const;
};

// The views that must see through a small silhouette hole to keep it open when `used` views see the
// object: max(hole_confirm_views, round(hole_confirm_fraction x used)), at most `used`; 0 when
// hole_confirm_views is 0 (every small hole filled).
int HoleConfirmViews(int used, const ReconstructionOptions& o);

}  // namespace ngarig::planner
