#pragma once
// A tiny ray caster for tests and benchmarks of the reconstruction: solids given as signed distance
// functions (spheres, boxes, tori, unions), each with a procedural 3D texture, lit Lambertian by a
// light fixed to the scene, seen by cameras in a ring, optionally on a plate (z = 0) in front of a
// plain background. Exact masks come with the images (the object hit at the pixel centre). It does
// not stand in for the rig simulator (sim/): it exists so the reconstruction can be tested without it.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

#include "ngarig/calib/camera.h"
#include "ngarig/planner/calibrated_view.h"
#include "ngarig/planner/mesh.h"

namespace ngarig::planner {

struct SyntheticSolid {
  enum class Kind { kSphere, kBox, kTorus } kind = Kind::kSphere;
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();  // metres
  Eigen::Vector3d size = Eigen::Vector3d(0.05, 0.05, 0.05);  // sphere: radius in x; box: half sizes;
                                                             // torus (axis z): x = major radius, y = tube radius
  Eigen::Vector3d colour_a = Eigen::Vector3d(0.8, 0.3, 0.2);  // linear RGB of the texture's two colours
  Eigen::Vector3d colour_b = Eigen::Vector3d(0.2, 0.6, 0.9);
  double texture_m = 0.02;   // scale of the 3D texture, metres (0 = plain colour_a)
  bool checker = false;      // false: smooth blobs mixing the two colours; true: a sharp 3D checker of
                             // cells texture_m wide (hard for colour consistency at every cell edge)
};

struct SyntheticScene {
  std::vector<SyntheticSolid> solids;
  bool plate = true;                                       // a plate at z = 0 (the table)
  double plate_radius_m = 0.3;
  Eigen::Vector3d plate_colour = Eigen::Vector3d(0.06, 0.06, 0.07);
  Eigen::Vector3d background = Eigen::Vector3d(0.02, 0.05, 0.15);  // linear RGB where rays hit nothing
  Eigen::Vector3d light_dir = Eigen::Vector3d(0.3, -0.5, 0.8);     // towards the light, scene frame
  double ambient = 0.35;
  double noise = 0.0;  // Gaussian noise, 8-bit levels
  uint64_t seed = 1;

  // Signed distance to the union of the solids (negative inside), metres.
  double Distance(const Eigen::Vector3d& p) const;
  // The closed truth mesh: marching cubes on the distance at `step` metres.
  TriangleMesh TruthMesh(double step = 0.001) const;
};

struct RingOptions {
  int views = 20;
  double distance_m = 0.6;
  double elevation_deg = 35;
  Eigen::Vector3d target = Eigen::Vector3d(0, 0, 0.05);
  calib::CameraIntrinsics camera;  // default 640 x 480, f = 600
  bool backgrounds = true;         // also render the empty scene (for SilhouetteMethod::kBackground)
  bool masks = true;               // store the exact masks in CalibratedView::mask
};

// Cameras on a ring about the z axis looking at `target` (view k at azimuth k * 360 / views deg).
std::vector<Eigen::Isometry3d> RingPoses(const RingOptions& options);
// Renders the views (8-bit BGR, sRGB). Distortion of `camera` is honoured (rays via Unproject).
std::vector<CalibratedView> RenderRing(const SyntheticScene& scene, const RingOptions& options);
CalibratedView RenderView(const SyntheticScene& scene, const calib::CameraIntrinsics& camera,
                          const Eigen::Isometry3d& table_from_camera, bool background, bool mask);

}  // namespace ngarig::planner
