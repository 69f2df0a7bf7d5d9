#include "ngarig/planner/reconstruction_io.h"
#include "ngarig/util/image_write.h"
#include "ngarig/util/atomic_write.h"
#include "ngarig/util/option_json.h"

#include <algorithm>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "ngarig/planner/mesh_io.h"
#include "ngarig/planner/mesh_preview.h"
#include "ngarig/planner/reconstruction_option_table.h"
#include "ngarig/planner/voxel_surface.h"
#include "parallel.h"

namespace ngarig::planner {
namespace {

namespace fs = std::filesystem;

nlohmann::json TopologyJson(const MeshTopology& t, const TriangleMesh& m) {
  return {{"vertices", t.vertices},
          {"edges", t.edges},
          {"faces", t.faces},
          {"euler_characteristic", t.euler},
          {"genus", t.genus},
          {"components", t.components},
          {"boundary_edges", t.boundary_edges},
          {"nonmanifold_edges", t.nonmanifold_edges},
          {"nonmanifold_vertices", t.nonmanifold_vertices},
          {"misoriented_edges", t.misoriented_edges},
          {"closed", t.closed},
          {"manifold", t.manifold},
          {"oriented", t.oriented},
          {"watertight_2_manifold", t.closed && t.manifold && t.oriented},
          {"volume_m3", t.closed ? SignedVolume(m) : 0.0},
          {"area_m2", SurfaceArea(m)}};
}

void WriteImage(const fs::path& path, const cv::Mat& img) { util::WriteImage(path, img); }

}  // namespace

std::string QualityJson(const ReconstructionResult& r, const ReconstructionOptions& o, const Evaluation* ev) {
  nlohmann::json j;
  j["mesh"] = TopologyJson(r.topology, r.mesh);
  const Eigen::AlignedBox3d b = BoundingBox(r.mesh);
  j["mesh"]["bbox_m"] = {{"min", {b.min().x(), b.min().y(), b.min().z()}}, {"max", {b.max().x(), b.max().y(), b.max().z()}}};
  // Every option, from the option table (issue #17: declared once), typed as its kind; then the
  // figures the run decided: voxel_mm is the edge used (voxel_mm_asked the option's value) and
  // silhouette the method used (silhouette_asked the option's, e.g. auto).
  nlohmann::json options = nlohmann::json::object();
  util::AddOptionsJson(ReconstructionOptionFields(), o, options);
  options["voxel_mm_asked"] = o.voxel_mm;
  options["voxel_mm"] = r.voxel_mm > 0 ? r.voxel_mm : o.voxel_mm;
  options["silhouette_asked"] = options.value("silhouette", std::string());
  options["silhouette"] = SilhouetteMethodName(r.silhouette_method);
  j["options"] = std::move(options);
  j["voxels"] = {{"grid", {r.voxels.dims.x(), r.voxels.dims.y(), r.voxels.dims.z()}},
                 {"grid_voxels", r.voxels.size()},
                 {"hull_voxels", r.hull.voxels},
                 {"carved", r.colouring.carved},
                 {"kept_for_topology", r.colouring.kept_for_topology},
                 {"refilled_by_closing", r.closed_voxels},
                 {"final_voxels", r.voxels.Count()},
                 {"components_26", r.voxel_components},
                 {"removed_small_component_voxels", r.removed_component_voxels},
                 {"cavity_voxels_filled", r.cavity_voxels_filled},
                 {"colouring_passes", r.colouring.iterations},
                 {"carved_per_pass", r.colouring.carved_per_pass},
                 {"surface_voxels", r.colouring.surface_voxels},
                 {"mean_colour_deviation", r.colouring.mean_deviation},
                 {"hull_cells_tested", r.hull.cells_tested},
                 {"hull_projections", r.hull.projections},
                 {"region_m", {{"min", {r.hull.region.min().x(), r.hull.region.min().y(), r.hull.region.min().z()}},
                               {"max", {r.hull.region.max().x(), r.hull.region.max().y(), r.hull.region.max().z()}}}}};
  nlohmann::json views = nlohmann::json::array();
  for (const auto& v : r.views)
    views.push_back({{"name", v.name}, {"used_for_hull", v.used_for_hull}, {"mask_pixels", v.mask_pixels},
                     {"reprojection_iou", v.reprojection_iou}});
  j["views"] = views;
  j["silhouette_holes"] = {{"pixels_filled", r.hole_pixels_filled},
                           {"pixels_reopened", r.hole_pixels_reopened},
                           {"confirm_views", r.hole_confirm_views}};
  j["reprojection_iou"] = {{"mean", r.mean_reprojection_iou}, {"min", r.min_reprojection_iou}};
  // The self-check (issue #16): the coloured result against its own visual hull. status "degraded"
  // means the mesh is the visual hull because colouring made it worse; `reason` says how.
  {
    const SelfCheck& sc = r.self_check;
    j["status"] = sc.degraded() ? "degraded" : "ok";
    j["self_check"] = {{"colouring_run", sc.colouring_run},
                       {"fell_back_to_hull", sc.fell_back},
                       {"reason", sc.reason},
                       {"hull", {{"reprojection_iou_mean", sc.hull_iou_mean},
                                 {"reprojection_iou_min", sc.hull_iou_min},
                                 {"components", sc.hull_components},
                                 {"genus", sc.hull_genus},
                                 {"volume_m3", sc.hull_volume_m3}}},
                       {"coloured", {{"reprojection_iou_mean", sc.coloured_iou_mean},
                                     {"reprojection_iou_min", sc.coloured_iou_min},
                                     {"components", sc.coloured_components},
                                     {"genus", sc.coloured_genus},
                                     {"volume_m3", sc.coloured_volume_m3}}},
                       {"inconsistent_fraction", sc.inconsistent_fraction},
                       {"silhouettes_disagree", sc.silhouettes_disagree},
                       {"floats_above_plate", sc.floats_above_plate},
                       {"hull_above_plate_mm", sc.hull_above_plate_mm},
                       {"several_pieces", sc.several_pieces},
                       {"extra_tunnel", sc.extra_tunnel},
                       {"max_silhouette_holes", sc.max_silhouette_holes},
                       {"unseen_tunnels", sc.unseen_tunnels},
                       {"runaway_carving", sc.runaway_carving},
                       {"runaway_ratio", sc.runaway_ratio},
                       {"runaway_pass", sc.runaway_pass},
                       {"silhouette_agreement", {{"min", sc.silhouette_agreement_min},
                                                 {"mean", sc.silhouette_agreement_mean},
                                                 {"least_agreeing_view", sc.least_agreeing_view}}}};
  }
  j["timings_s"] = {{"silhouettes", r.timings.silhouettes}, {"prepare", r.timings.prepare}, {"hull", r.timings.hull},
                    {"colouring", r.timings.colouring},     {"surface", r.timings.surface}, {"total", r.timings.total}};
  if (ev && ev->against_mesh)
    j["against_truth"] = {{"accuracy_p50_m", ev->accuracy_p50_m},   {"accuracy_p90_m", ev->accuracy_p90_m},
                          {"accuracy_max_m", ev->accuracy_max_m},   {"completeness", ev->completeness},
                          {"completeness_p90_m", ev->completeness_p90_m}, {"volume_iou", ev->volume_iou},
                          {"volume_m3", ev->volume_m3},             {"truth_volume_m3", ev->truth_volume_m3}};
  if (ev && ev->against_mesh) {
    // Issue #7's targets for the simulated teapot (20 views, 2 mm voxels).
    nlohmann::json targets = {{"accuracy_p90_le_2mm", ev->accuracy_p90_m <= 0.002},
                              {"completeness_2mm_ge_95pct", ev->completeness >= 0.95},
                              {"volume_iou_ge_0_9", ev->volume_iou >= 0.9}};
    if (ev->silhouette_views > 0) targets["silhouette_iou_ge_0_98"] = ev->silhouette_iou_min >= 0.98;
    j["against_truth"]["targets"] = targets;
    if (ev->observed_measured)
      j["against_truth"]["observed"] = {
          {"min_views", ev->observed_min_views},
          {"fraction_of_truth", ev->observed_fraction},
          {"accuracy_p50_m", ev->observed_accuracy_p50_m},
          {"accuracy_p90_m", ev->observed_accuracy_p90_m},
          {"completeness", ev->observed_completeness},
          {"completeness_p90_m", ev->observed_completeness_p90_m},
          {"targets", {{"accuracy_p90_le_2mm", ev->observed_accuracy_p90_m <= 0.002},
                       {"completeness_2mm_ge_95pct", ev->observed_completeness >= 0.95}}}};
  }
  if (ev && ev->silhouette_views > 0)
    j["silhouettes_against_truth"] = {{"views", ev->silhouette_views},
                                      {"iou_mean", ev->silhouette_iou_mean},
                                      {"iou_min", ev->silhouette_iou_min}};
  return j.dump(2) + "\n";
}

void WriteReconstruction(const fs::path& dir, const ReconstructionResult& r, const std::vector<CalibratedView>& views,
                         const ReconstructionOptions& o, const OutputOptions& out, const Evaluation* ev) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw InputError(dir.string() + ": cannot create the output folder: " + ec.message());
  // Files and pictures side by side: each task writes only its own file (the PNG encodes and the
  // mesh renders are a fifth of a recorded session's reconstruction when done one at a time).
  std::vector<std::function<void()>> tasks;
  if (out.masks) {
    fs::create_directories(dir / "masks");
    for (std::size_t i = 0; i < r.masks.size() && i < views.size(); ++i)
      tasks.emplace_back([&, i] { WriteImage(dir / "masks" / (views[i].name + ".png"), r.masks[i]); });
  }
  if (out.voxels) tasks.emplace_back([&] { SaveVoxelsPly(r.voxels, dir / "voxels.ply"); });
  tasks.emplace_back([&] { SaveMesh(r.mesh, dir / "mesh.ply"); });
  nlohmann::json quality = nlohmann::json::parse(QualityJson(r, o, ev));
  nlohmann::json hull_topology;  // written by the convex-hull task only
  if (out.pictures) {
    fs::create_directories(dir / "pictures");
    tasks.emplace_back([&] {
      WriteImage(dir / "pictures" / "mesh_views.png",
                 RenderThreeViews(r.mesh, 420, std::string("ngarig reconstruction: ") + SurfaceMethodName(o.surface) +
                                                   ", genus " + std::to_string(r.topology.genus) + ", " +
                                                   std::to_string(r.topology.components) + " component(s)"));
    });
    if (o.surface == SurfaceMethod::kMarchingCubes) {
      // The paper's triangulation of the same voxels, for comparison (it fills every hole).
      tasks.emplace_back([&] {
        try {
          ReconstructionOptions ho = o;
          ho.surface = SurfaceMethod::kConvexHull;
          const TriangleMesh hull = VoxelSurface(r.voxels, ho);
          const MeshTopology ht = AnalyzeTopology(hull);
          hull_topology = TopologyJson(ht, hull);
          WriteImage(dir / "pictures" / "convex_hull_views.png",
                     RenderThreeViews(hull, 420, "the paper's Delaunay / convex hull of the same voxels: genus " +
                                                     std::to_string(ht.genus)));
        } catch (const std::exception& e) {
          spdlog::warn("convex hull comparison skipped: {}", e.what());
        }
      });
    }
    tasks.emplace_back([&] {
      std::vector<cv::Mat> tiles;
      const std::size_t n = views.size();
      const std::size_t want = std::min<std::size_t>(n, 6);
      for (std::size_t k = 0; k < want; ++k) {
        const std::size_t i = k * n / want;
        cv::Mat overlay =
            MaskOverlay(views[i].image, r.masks[i], RenderMask(r.mesh, views[i].camera, views[i].table_from_camera));
        cv::putText(overlay, views[i].name + " IoU " + cv::format("%.3f", r.views[i].reprojection_iou), cv::Point(8, 22),
                    cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(255, 255, 255), 2, cv::LINE_AA);
        tiles.push_back(overlay);
      }
      WriteImage(dir / "pictures" / "masks.png", Montage(tiles, 3, 420));
    });
  }
  ParallelFor(o.threads, static_cast<int>(tasks.size()), [&](int k) { tasks[static_cast<std::size_t>(k)](); });
  if (!hull_topology.is_null()) quality["convex_hull_comparison"] = hull_topology;
  // Written whole or not at all: a reader never sees half a quality report.
  util::WriteFileAtomic(dir / "quality.json", quality.dump(2) + "\n");
}

}  // namespace ngarig::planner
