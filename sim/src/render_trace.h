#pragma once
// Tracing and sampling, private to ngarig_sim.
#include <Eigen/Core>
#include <array>
#include <cmath>
#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "render_impl.h"

namespace ngarig::sim {

// Where the shadow casters that stand above the plate (the object and the boards that are not lying flat)
// project along the light, on a grid in a plane perpendicular to it (table frame). A point at or above
// the plate's top whose projection lands on an empty cell cannot be in their shadow, so it needs no
// shadow ray. Cells are marked conservatively (bounding boxes grown by one cell).
struct ShadowGrid {
  bool valid = false;
  Eigen::Vector3d u, w;  // unit axes of the plane (perpendicular to the light), table frame
  double u0 = 0, w0 = 0, inv_cell = 1;
  int nu = 0, nw = 0;
  std::vector<uint8_t> occ;
  // false: certainly not shadowed by the grid's casters
  bool Maybe(const Eigen::Vector3d& p_t) const {
    if (!valid) return true;
    const int i = static_cast<int>(std::floor((u.dot(p_t) - u0) * inv_cell));
    const int j = static_cast<int>(std::floor((w.dot(p_t) - w0) * inv_cell));
    if (i < 0 || j < 0 || i >= nu || j >= nw) return false;
    return occ[static_cast<std::size_t>(j) * nu + i] != 0;
  }
};

struct ViewGeom {
  Eigen::Matrix3d R_wc;  // world_from_camera rotation
  Eigen::Vector3d c_w;   // camera centre, world
  Eigen::Vector3d c_t;   // camera centre, table
  Eigen::Matrix3d R_tw;  // table_from_world (a rotation about z: the frames share their origin)
  Eigen::Vector3d l_w;   // towards the light, world
  Eigen::Vector3d l_t;   // towards the light, table
  Eigen::Matrix3d R_tc;  // table_from_camera rotation
  bool with_object = true;
  // per board, for rays from the camera centre: sphere centre - camera and normal . (origin - camera)
  std::vector<Eigen::Vector3d> board_oc;
  std::vector<double> board_num;
  ShadowGrid shadow_grid;
};

// A ray in both frames (world and table share their origin; the table is turned about z).
struct Ray {
  Eigen::Vector3d o_w, d_w, o_t, d_t;
};
ViewGeom MakeView(const SceneImpl& s, double turntable_deg, bool with_object);

// Surface keys: two pixel corners with the same key see the same smooth surface (same primitive,
// same ink class, same side of a shadow edge).
inline constexpr uint32_t kKeyNone = 0, kKeyObject = 1, kKeyBoard = 2, kKeyPlate = 3, kKeyPlateSide = 4, kKeyBase = 5,
                          kKeyFloor = 6, kKeyBackdrop = 7;
inline constexpr uint32_t kKeyKindMask = 0xf;
inline constexpr uint32_t kKeyShadow = 1u << 4;
inline constexpr uint32_t kKeyForce = 1u << 16;  // always supersample (printed text)

struct Sample {
  Rgb rgb{0, 0, 0};
  uint32_t key = 0;
  float t = 0;
  uint8_t obj = 0;    // the ray hit the object
  int prim = -1;      // the object triangle it hit
  int16_t board = -1; // the front of this board (then bx, by, light are set)
  double bx = 0, by = 0;  // board-frame point, metres
  float light = 0;    // the irradiance factor there (ambient + direct), the same over a flat board
};

// Undistorted normalised coordinates at the pixel corners: lattice point (i, j) is image position
// (i - 0.5, j - 0.5) (OpenCV pixel centres at integers), computed with CameraIntrinsics::Undistort.
// Rays inside a pixel interpolate bilinearly (error ~1e-4 px for webcam-like distortion).
struct UndistortTable {
  explicit UndistortTable(const calib::CameraIntrinsics& c);
  int width, height;
  std::vector<Eigen::Vector2d> xy;
  Eigen::Vector3d Ray(int i, int j) const {
    const Eigen::Vector2d& p = xy[static_cast<std::size_t>(j) * (width + 1) + i];
    return {p.x(), p.y(), 1.0};
  }
  // Pixel (x, y), fraction (fx, fy) in [0, 1) from its top-left corner.
  Eigen::Vector3d RayAt(int x, int y, double fx, double fy) const {
    const std::size_t w = static_cast<std::size_t>(width + 1);
    const Eigen::Vector2d& a = xy[static_cast<std::size_t>(y) * w + x];
    const Eigen::Vector2d& b = xy[static_cast<std::size_t>(y) * w + x + 1];
    const Eigen::Vector2d& c = xy[static_cast<std::size_t>(y + 1) * w + x];
    const Eigen::Vector2d& d = xy[static_cast<std::size_t>(y + 1) * w + x + 1];
    const Eigen::Vector2d p = (a * (1 - fx) + b * fx) * (1 - fy) + (c * (1 - fx) + d * fx) * fy;
    return {p.x(), p.y(), 1.0};
  }
};

// Closest surface along o + t d, t in (tmin, tmax). from_camera: the ray starts at the camera centre
// (uses the view's precomputed board terms).
// hint: an object triangle a nearby ray hit (tried first to tighten the search), or -1.
// sure: the object's front triangle along this ray according to the rasterised depth buffer (-1: none);
// if the ray really hits it, that is taken as the object's hit without searching the BVH.
SurfaceHit Trace(const SceneImpl& s, const ViewGeom& v, const Ray& r, double tmin, double tmax, bool from_camera,
                 int hint = -1, bool maybe_object = true, int sure = -1);
// Whether anything that casts shadows (object, boards, plate, base) blocks o + t d for t in (0, tmax).
bool Occluded(const SceneImpl& s, const ViewGeom& v, const Ray& r, double tmax);
// Radiance along the camera ray d_cam (camera frame, z = 1).
// maybe_object = false: the ray is known to miss the object (ObjectScreenMask), skip it.
Sample Shade(const SceneImpl& s, const ViewGeom& v, const Eigen::Vector3d& d_cam, int hint = -1, bool maybe_object = true,
             int sure = -1);

// The object rasterised at the pixel-corner lattice ((W+1) x (H+1)) of one view.
struct ObjectRaster {
  // Conservative: 0 where no camera ray through a point within 1.5 px of the lattice point can hit the
  // object (bounding boxes of the projected triangles, edges sampled for the distortion's curvature, grown
  // by 1.5 px).
  std::vector<uint8_t> maybe;
  // Per lattice point: >= 0 the triangle in front according to a depth buffer (inside it by >= 0.02 px,
  // no other triangle within 0.5 % of its depth, no edge of a nearer one within 0.05 px): the ray is
  // traced against it alone first. -2: no triangle within 0.05 px, the ray misses the object. -1: trace.
  std::vector<int32_t> sure;
  bool empty() const { return maybe.empty(); }
};
// Fills `out` (its buffers are reused: fresh pages are expensive). Leaves it empty when the object is
// absent or something lies at or behind the camera.
void RasteriseObject(const SceneImpl& s, const ViewGeom& v, const calib::CameraIntrinsics& K, ObjectRaster& out);
// The whole image (rows split over quality.threads threads).
void RenderImage(const SceneImpl& s, const ViewGeom& v, const UndistortTable& ut, cv::Mat& radiance, cv::Mat& coverage);

}  // namespace ngarig::sim
