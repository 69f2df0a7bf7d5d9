// Experiment tool (issue #16, not installed): dumps one suite case for offline analysis — the frames,
// background frames and true masks as PNG, the cameras as JSON, and the colour-consistency samples of
// shells around the truth: the truth voxelised at the voxel size, dilated by d = 0..4 voxels; for each
// shell's surface voxels (d = 0: the true surface; d >= 1: empty space d voxels out) what every view
// that sees it saw (footprint pixels, mean and sd per channel, cosine to the camera), with visibility
// from that shell's own item buffers and the true masks. This is how the consistency test was chosen
// (docs/reconstruction.md, "Choosing the photo-consistency test").
//
//   ngarig_suite_dump OBJECT MATERIAL OUT_DIR [VOXEL_MM]
// OUT_DIR/samples.f32: rows of 12 float32: d, distance_vox, voxel, view, pixels, mB, mG, mR, sB, sG, sR, cos.
#include <fmt/format.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "ngarig/eval/reconstruction_suite.h"
#include "ngarig/planner/reconstruction.h"
#include "ngarig/planner/reconstruction_eval.h"
#include "ngarig/planner/silhouette.h"
#include "ngarig/planner/voxel_grid.h"

using namespace ngarig;
namespace fs = std::filesystem;

int main(int argc, char** argv) {
  if (argc < 4) {
    std::cerr << "usage: ngarig_suite_dump OBJECT MATERIAL OUT_DIR [VOXEL_MM] [YCB_DIR]\n";
    return 2;
  }
  const std::string object = argv[1], material = argv[2];
  const fs::path out = argv[3];
  const double voxel = (argc > 4 ? std::stod(argv[4]) : 2.0) * 1e-3;
  eval::SuiteOptions o;
  if (argc > 5) o.ycb_dir = argv[5];
  const eval::BackgroundPass bg(o.rig);
  const eval::RenderedCase rc = eval::RenderCase(object, material, o, bg);
  eval::WriteCaseInputs(rc, out);
  fs::create_directories(out / "raw_masks");
  {
    // The silhouette step's own masks (before the hull), for comparison with the true ones.
    const std::vector<cv::Mat> raw = planner::ComputeSilhouettes(rc.views, o.reconstruction.silhouette, 0);
    for (std::size_t i = 0; i < raw.size(); ++i)
      cv::imwrite((out / "raw_masks" / (rc.views[i].name + ".png")).string(), raw[i]);
  }
  // Shells around the truth.
  const Eigen::AlignedBox3d b = planner::BoundingBox(rc.object.mesh);
  const int pad = 8;
  const Eigen::Vector3d first = b.min() - Eigen::Vector3d::Constant((pad - 0.5) * voxel);
  const Eigen::Vector3i n = ((b.sizes() / voxel).array().ceil().cast<int>() + 2 * pad).matrix();
  planner::VoxelGrid truth(first, voxel, n);
  truth.occupied = planner::VoxeliseMesh(rc.object.mesh, first, voxel, n);
  for (int z = 0; z < n.z(); ++z)  // nothing below the plate
    if (first.z() + z * voxel < 0)
      for (int y = 0; y < n.y(); ++y)
        for (int x = 0; x < n.x(); ++x) truth.occupied[truth.Index(x, y, z)] = 0;
  const std::vector<float> d2 = planner::SquaredDistanceTransform(truth.occupied, n);
  planner::ReconstructionOptions ro;
  ro.voxel_mm = voxel * 1e3;
  std::vector<planner::CalibratedView> views = rc.views;
  for (std::size_t i = 0; i < views.size(); ++i) views[i].mask = rc.true_masks[i];
  const planner::ViewSet set(views, rc.true_masks, 0);
  std::FILE* f = std::fopen((out / "samples.f32").c_str(), "wb");
  std::size_t rows = 0;
  for (int d = 0; d <= 4; ++d) {
    planner::VoxelGrid g = truth;
    for (std::size_t i = 0; i < g.size(); ++i)
      g.occupied[i] = d2[i] <= static_cast<float>(d * d) + 1e-3f ? 1 : 0;
    for (int z = 0; z < n.z(); ++z)
      if (first.z() + z * voxel < 0)
        for (int y = 0; y < n.y(); ++y)
          for (int x = 0; x < n.x(); ++x) g.occupied[g.Index(x, y, z)] = 0;
    g.colour.assign(g.size(), 0);
    const auto stats = planner::MeasureConsistency(g, set, ro, true);
    for (const auto& s : stats)
      for (const auto& vs : s.samples) {
        const float row[12] = {static_cast<float>(d), std::sqrt(d2[s.voxel]), static_cast<float>(s.voxel),
                               static_cast<float>(vs.view), static_cast<float>(vs.pixels), vs.mean[0], vs.mean[1],
                               vs.mean[2], vs.sd[0], vs.sd[1], vs.sd[2], vs.cos_view};
        std::fwrite(row, sizeof row, 1, f);
        ++rows;
      }
    std::cerr << fmt::format("shell d={}: {} surface voxels\n", d, stats.size());
  }
  std::fclose(f);
  std::cerr << fmt::format("{} rows -> {}\n", rows, (out / "samples.f32").string());
  return 0;
}
