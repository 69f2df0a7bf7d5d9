#pragma once
// Writing a reconstruction to disk (docs/reconstruction.md):
//   DIR/masks/<view>.png          the silhouettes (255 = object), original image geometry
//   DIR/voxels.ply                surface voxel centres with colours (point cloud)
//   DIR/mesh.ply                  the mesh (table frame, metres, vertex colours), binary PLY
//   DIR/quality.json              mesh quality (Euler characteristic, genus, boundary edges,
//                                 components, closed/manifold), per-view reprojection IoU, timings
//   DIR/pictures/mesh_views.png   the mesh from three viewpoints (flat shaded)
//   DIR/pictures/masks.png        masks over frames (green: silhouette; red: mesh reprojected)
#include <filesystem>
#include <string>
#include <vector>

#include "ngarig/planner/calibrated_view.h"
#include "ngarig/planner/reconstruction.h"
#include "ngarig/planner/reconstruction_eval.h"

namespace ngarig::planner {

struct OutputOptions {
  bool masks = true;
  bool voxels = true;
  bool pictures = true;
};

// The quality report as JSON text (quality.json). `evaluation` is included when given.
std::string QualityJson(const ReconstructionResult& result, const ReconstructionOptions& options,
                        const Evaluation* evaluation = nullptr);

void WriteReconstruction(const std::filesystem::path& dir, const ReconstructionResult& result,
                         const std::vector<CalibratedView>& views, const ReconstructionOptions& options,
                         const OutputOptions& output = {}, const Evaluation* evaluation = nullptr);

}  // namespace ngarig::planner
