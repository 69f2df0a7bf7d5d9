#pragma once
// Comparing a reconstruction with the truth (the simulator's mesh, a scanned model): accuracy
// (distances from the reconstruction to the truth), completeness (the truth within a tolerance of
// the reconstruction) and volume IoU, as the multi-view stereo benchmarks define them (Seitz et al.
// 2006). Distances are point-to-surface, from points sampled uniformly on each mesh.
#include <cstdint>
#include <vector>

#include "ngarig/planner/mesh.h"

namespace ngarig::planner {

struct EvaluationOptions {
  int samples = 50000;            // points sampled on each mesh
  double tolerance_m = 0.002;     // completeness: truth points within this of the reconstruction
  double volume_voxel_m = 0.001;  // grid step of the volume IoU, metres
  uint64_t seed = 7;              // sampling seed
};

struct Evaluation {
  bool against_mesh = false;  // the figures below were measured (EvaluateAgainstTruth)
  double accuracy_p50_m = 0, accuracy_p90_m = 0, accuracy_max_m = 0;  // reconstruction -> truth
  double completeness = 0;                                           // fraction of truth points within tolerance
  double completeness_p90_m = 0;                                     // 90th pct truth -> reconstruction
  double volume_iou = 0;
  double volume_m3 = 0, truth_volume_m3 = 0;
  // The silhouettes against true masks (a simulated session's ground_truth/masks), when measured:
  // IoU over the views (negative = not measured).
  double silhouette_iou_mean = -1, silhouette_iou_min = -1;
  int silhouette_views = 0;
};

// Both meshes closed and in the same frame. Throws InputError for an empty mesh.
Evaluation EvaluateAgainstTruth(const TriangleMesh& reconstruction, const TriangleMesh& truth,
                                const EvaluationOptions& options = {});

// Unsigned distance from each point to the mesh's surface, metres.
std::vector<double> DistancesToMesh(const std::vector<Eigen::Vector3d>& points, const TriangleMesh& mesh);
// Inside flags of a closed mesh at the centres of a grid (x fastest), by ray parity along z.
std::vector<uint8_t> VoxeliseMesh(const TriangleMesh& mesh, const Eigen::Vector3d& first_centre, double step,
                                  const Eigen::Vector3i& dims);

// Points sampled uniformly on the surface (area-weighted), deterministic for a seed.
std::vector<Eigen::Vector3d> SampleSurface(const TriangleMesh& mesh, int count, uint64_t seed);

}  // namespace ngarig::planner
