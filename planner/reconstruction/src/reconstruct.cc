#include <chrono>
#include <cmath>
#include <spdlog/spdlog.h>

#include "ngarig/planner/mesh_preview.h"
#include "ngarig/planner/reconstruction.h"
#include "ngarig/planner/silhouette.h"
#include "ngarig/planner/voxel_surface.h"
#include "parallel.h"

namespace ngarig::planner {
namespace {

double Since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

ReconstructionResult Reconstruct(const std::vector<CalibratedView>& views, const ReconstructionOptions& o) {
  o.Check();
  if (views.empty()) throw InputError("reconstruction: no views given");
  for (const auto& v : views) v.Check();
  ReconstructionResult r;
  const auto start = std::chrono::steady_clock::now();
  auto t = start;

  r.silhouette_method = ResolveSilhouetteMethod(views, o.silhouette.method);
  SilhouetteOptions so = o.silhouette;
  so.method = r.silhouette_method;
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
  r.timings.silhouettes = Since(t);
  spdlog::info("silhouettes ({}): {} views in {:.3f} s", SilhouetteMethodName(r.silhouette_method), views.size(),
               r.timings.silhouettes);

  t = std::chrono::steady_clock::now();
  const ViewSet set(views, r.masks, o.threads);
  r.timings.prepare = Since(t);

  t = std::chrono::steady_clock::now();
  r.voxels = VisualHull(set, o, &r.hull);
  r.removed_component_voxels = RemoveSmallComponents(r.voxels, o.min_component_fraction, &r.voxel_components);
  const int pad = std::max(2 + static_cast<int>(std::ceil(o.bbox_margin_mm / o.voxel_mm)),
                           3 + static_cast<int>(std::ceil(o.close_radius_mm / o.voxel_mm)));
  CropToSolid(r.voxels, pad);
  r.timings.hull = Since(t);
  spdlog::info("visual hull: {} voxels of {} mm in a {}x{}x{} grid ({} cells tested, {} projections) in {:.3f} s",
               r.hull.voxels, o.voxel_mm, r.voxels.dims.x(), r.voxels.dims.y(), r.voxels.dims.z(), r.hull.cells_tested,
               r.hull.projections, r.timings.hull);

  t = std::chrono::steady_clock::now();
  if (o.colouring) {
    const std::vector<uint8_t> hull = r.voxels.occupied;
    r.colouring = ColourVoxels(r.voxels, set, o);
    r.closed_voxels = CloseWithin(r.voxels, hull, o.close_radius_mm / o.voxel_mm, o.preserve_topology);
    spdlog::info("voxel colouring: {} passes, {} voxels carved ({} refilled by the closing), {} surface voxels, mean "
                 "deviation {:.1f}, {:.3f} s",
                 r.colouring.iterations, r.colouring.carved, r.closed_voxels, r.colouring.surface_voxels,
                 r.colouring.mean_deviation, Since(t));
  }
  int components = 0;
  r.removed_component_voxels += RemoveSmallComponents(r.voxels, o.min_component_fraction, &components);
  r.voxel_components = std::max(r.voxel_components, components);
  CropToSolid(r.voxels, pad);
  r.cavity_voxels_filled = FillCavities(r.voxels);
  if (r.voxels.Count() == 0) throw ReconstructionError("no voxel is left after clean-up");
  // Colour the surface as it is now (clean-up and carving expose voxels never painted).
  PaintVoxels(r.voxels, set, o);
  r.timings.colouring = Since(t);

  t = std::chrono::steady_clock::now();
  r.mesh = VoxelSurface(r.voxels, o);
  r.topology = AnalyzeTopology(r.mesh);
  r.views.resize(views.size());
  ParallelFor(o.threads, static_cast<int>(views.size()), [&](int i) {
    const auto k = static_cast<std::size_t>(i);
    ViewReport& vr = r.views[k];
    vr.name = views[k].name;
    vr.used_for_hull = set.UsedForHull(i);
    vr.mask_pixels = static_cast<std::size_t>(cv::countNonZero(r.masks[k]));
    vr.reprojection_iou = MaskIoU(RenderMask(r.mesh, views[k].camera, views[k].table_from_camera), r.masks[k]);
  });
  double sum = 0, mn = 1;
  int used = 0;
  for (const auto& vr : r.views)
    if (vr.used_for_hull) {
      sum += vr.reprojection_iou;
      mn = std::min(mn, vr.reprojection_iou);
      ++used;
    }
  r.mean_reprojection_iou = used ? sum / used : 0;
  r.min_reprojection_iou = used ? mn : 0;
  r.timings.surface = Since(t);
  r.timings.total = Since(start);
  spdlog::info("mesh: {} vertices, {} faces, {} components, genus {}, {} boundary edges; reprojection IoU mean {:.4f} "
               "min {:.4f}; total {:.3f} s",
               r.topology.vertices, r.topology.faces, r.topology.components, r.topology.genus,
               r.topology.boundary_edges, r.mean_reprojection_iou, r.min_reprojection_iou, r.timings.total);
  return r;
}

}  // namespace ngarig::planner
