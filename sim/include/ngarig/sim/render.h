#pragma once
// The rig renderer: ray casting through the camera model (calib::CameraIntrinsics: distortion included,
// OpenCV's pixel convention) into the scene of the rig (object mesh over a BVH, the turntable plate with
// its AprilTag boards, the fixed base, the floor and a backdrop), lit by ambient + one directional light
// with cast shadows, Lambertian + mild Blinn-Phong. Pixels where anything changes (edges, texture and
// shadow boundaries) are supersampled (samples x samples stratified jittered rays, box filter), others
// take the mean of their four corner rays. The sensor adds blur, shot and read noise (seeded, counter-
// based: identical bytes for the same seed) and the sRGB curve, to an 8-bit BGR image.
//
// Ground truth comes from the same rays: the object's coverage per pixel (mask = coverage >= 0.5),
// table_from_camera, the board corners' true image positions (Project) and their visibility.
// docs/sim-rig.md.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include "ngarig/planner/mesh.h"
#include "ngarig/sim/rig.h"

namespace ngarig::sim {

class SceneImpl;

// What one render produced, before the sensor.
struct LinearFrame {
  cv::Mat radiance;   // CV_32FC3, linear RGB (B, G, R channel order, as OpenCV), relative units
  cv::Mat coverage;   // CV_32FC1, fraction of each pixel covered by the object, 0..1
};

// A board corner's truth in one view.
struct TagTruth {
  int id = 0;
  int board = 0;                                  // index into the layout's boards
  std::array<Eigen::Vector2d, 4> corners_px;      // Project() of the corners (apriltag order), OpenCV pixels
  std::array<Eigen::Vector3d, 4> corners_table;   // metres, table frame
  std::array<bool, 4> corner_visible{};           // in the image, facing the camera, not occluded
  bool facing = false;                            // the printed face looks towards the camera
  bool in_image = false;                          // the whole tag image (quiet zone included) lies on the image
  bool unoccluded = false;                        // no sample of the tag image is hidden (object, boards, plate)
  bool fully_visible = false;                     // facing && in_image && unoccluded
  double min_side_px = 0;                         // shortest projected edge of the tag square
  double cell_px = 0;                             // min_side_px / width_at_border: one cell's size
  double view_angle_deg = 0;                      // between the face normal and the ray to the tag centre
  double shadowed_fraction = 0;                   // of the tag image's samples in the key light's shadow
  // fully_visible, large enough (cell_px >= kDetectableCellPx), not too oblique (view_angle_deg <=
  // kDetectableViewDeg) and evenly lit (no shadow edge across it: shadowed_fraction 0 or 1): the tags a
  // detector is expected to find (docs/sim-rig.md).
  bool detectable = false;
};
inline constexpr double kDetectableCellPx = 2.0;
inline constexpr double kDetectableViewDeg = 75.0;

struct ViewTruth {
  double turntable_deg = 0;
  Eigen::Isometry3d table_from_camera = Eigen::Isometry3d::Identity();
  std::vector<TagTruth> tags;  // every tag of the layout, in AllTags() order
};

// The scene of a rig: immutable once built, shareable between renderers and threads.
class Scene {
 public:
  // Builds the object (the teapot or the mesh file of rig.object), the boards' textures and the BVH.
  // Throws InputError for a bad rig or mesh.
  explicit Scene(const RigConfig& rig);
  // With an explicit object mesh in the table frame (metres); an empty mesh renders the empty turntable.
  Scene(const RigConfig& rig, planner::TriangleMesh object_in_table);
  ~Scene();
  Scene(const Scene&) = delete;
  Scene& operator=(const Scene&) = delete;

  const RigConfig& rig() const;
  // The object in the table frame, metres (what the ground truth reports).
  const planner::TriangleMesh& object() const;
  const SceneImpl& impl() const { return *impl_; }

 private:
  std::unique_ptr<SceneImpl> impl_;
};

class Renderer {
 public:
  explicit Renderer(std::shared_ptr<const Scene> scene);
  ~Renderer();

  // Noise-free linear radiance and object coverage with the turntable at `turntable_deg`.
  LinearFrame RenderLinear(double turntable_deg) const;
  // The same into `out`, reusing its buffers when they have the right size (no allocation).
  void RenderLinear(double turntable_deg, LinearFrame& out) const;
  // The same without the object (the empty turntable, for background frames).
  LinearFrame RenderBackground(double turntable_deg) const;
  // The sensor: blur, noise (seeded), exposure, sRGB, 8-bit BGR.
  cv::Mat Expose(const cv::Mat& radiance, uint64_t seed) const;
  // RenderLinear + Expose.
  cv::Mat Render(double turntable_deg, uint64_t seed) const;
  // The object mask of a frame: 255 where coverage >= 0.5, else 0 (CV_8UC1).
  static cv::Mat Mask(const cv::Mat& coverage);
  // Ground truth of a view: pose and board corners.
  ViewTruth Truth(double turntable_deg) const;

  const Scene& scene() const { return *scene_; }

 private:
  std::shared_ptr<const Scene> scene_;
  struct Cache;
  std::unique_ptr<Cache> cache_;  // undistortion table of the camera
};

}  // namespace ngarig::sim
