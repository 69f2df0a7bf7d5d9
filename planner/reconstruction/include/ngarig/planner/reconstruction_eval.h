#pragma once
// Comparing a reconstruction with the truth (the simulator's mesh, a scanned model): accuracy
// (distances from the reconstruction to the truth), completeness (the truth within a tolerance of
// the reconstruction) and volume IoU, as the multi-view stereo benchmarks define them (Seitz et al.
// 2006). Distances are point-to-surface, from points sampled uniformly on each mesh.
//
// Given the cameras, the same figures are also measured on the *observed* surface only, as the DTU
// benchmark does with its observability masks (Aanaes et al. 2016): a truth point is observed when
// at least observed_min_views cameras see it (in the image, the surface facing the camera, nothing of
// the truth in between). Parts of an object no camera sees (the underside of a teapot's bulge from
// cameras above the plate) are not evidence against the reconstruction; they are reported as the
// unobserved fraction, never silently dropped.
#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

#include "ngarig/calib/camera.h"
#include "ngarig/planner/mesh.h"

namespace ngarig::planner {

struct EvaluationOptions {
  int samples = 50000;            // points sampled on each mesh
  double tolerance_m = 0.002;     // completeness: truth points within this of the reconstruction
  double volume_voxel_m = 0.001;  // grid step of the volume IoU, metres
  uint64_t seed = 7;              // sampling seed
  int observed_min_views = 2;     // observed surface: a truth point seen by at least this many cameras
};

// A camera the scene was seen from (the views' cameras), for the observed-surface figures.
struct ObservingCamera {
  calib::CameraIntrinsics camera;
  Eigen::Isometry3d table_from_camera = Eigen::Isometry3d::Identity();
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
  // The observed surface (EvaluateAgainstTruth with cameras): the fraction of the truth's area seen by
  // observed_min_views cameras, completeness over those truth points, and accuracy over the
  // reconstruction's points whose nearest truth point is observed.
  bool observed_measured = false;
  int observed_min_views = 0;
  double observed_fraction = 0;
  double observed_accuracy_p50_m = 0, observed_accuracy_p90_m = 0;
  double observed_completeness = 0, observed_completeness_p90_m = 0;
};

// Both meshes closed and in the same frame. Throws InputError for an empty mesh.
Evaluation EvaluateAgainstTruth(const TriangleMesh& reconstruction, const TriangleMesh& truth,
                                const EvaluationOptions& options = {});

// As above, and the observed-surface figures for these cameras (none: as above).
Evaluation EvaluateAgainstTruth(const TriangleMesh& reconstruction, const TriangleMesh& truth,
                                const std::vector<ObservingCamera>& cameras, const EvaluationOptions& options = {});

// For each point on the truth's surface with its outward normal: how many of the cameras see it (it
// projects into the image in front of the camera, the normal faces the camera, and the segment to the
// camera's centre does not cross the truth).
std::vector<int> CamerasSeeing(const std::vector<Eigen::Vector3d>& points, const std::vector<Eigen::Vector3d>& normals,
                               const TriangleMesh& truth, const std::vector<ObservingCamera>& cameras);

// The truth mesh coloured by its distance to the reconstruction (green within tolerance_m, through
// yellow to red at 3 x tolerance_m and beyond) and blue-grey where fewer than observed_min_views
// cameras see it: the picture of where a reconstruction misses.
TriangleMesh TruthErrorMap(const TriangleMesh& reconstruction, const TriangleMesh& truth,
                           const std::vector<ObservingCamera>& cameras, const EvaluationOptions& options = {});

// Unsigned distance from each point to the mesh's surface, metres.
std::vector<double> DistancesToMesh(const std::vector<Eigen::Vector3d>& points, const TriangleMesh& mesh);
// Inside flags of a closed mesh at the centres of a grid (x fastest), by ray parity along z.
std::vector<uint8_t> VoxeliseMesh(const TriangleMesh& mesh, const Eigen::Vector3d& first_centre, double step,
                                  const Eigen::Vector3i& dims);

// Points sampled uniformly on the surface (area-weighted), deterministic for a seed.
std::vector<Eigen::Vector3d> SampleSurface(const TriangleMesh& mesh, int count, uint64_t seed);

}  // namespace ngarig::planner
