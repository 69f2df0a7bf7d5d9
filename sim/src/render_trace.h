#pragma once
// Tracing and sampling, private to ngarig_sim.
#include <Eigen/Core>
#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include "render_impl.h"

namespace ngarig::sim {

// Where the shadow casters that stand above the plate (the object and the boards that are not lying flat)
// project along the light, on a grid in a plane perpendicular to it (table frame), one bit per kind of
// caster. A point whose projection lands on a cell without a caster's bit cannot be in that caster's
// shadow, so its shadow ray need not test it (and a point at or above the plate's top on an empty cell
// needs no shadow ray at all). Cells are marked conservatively: the object's triangles by their bounding
// boxes, the standing boards by their projected outlines, both grown by one cell.
//
// kLow marks where the casters at or below the plate's top project (the plate and its base, by a capsule
// around their axis, and the boards lying flat on the plate): a point below the plate's top whose cell
// lacks it needs no test against them.
//
// With up to kMaxStanding standing boards, each also has its own bit (kFirstStanding << k for the board
// standing[k]), so that a shadow ray tests only the boards it may meet.
struct ShadowGrid {
  static constexpr uint8_t kObject = 1, kBoards = 2, kLow = 4, kFirstStanding = 8;
  static constexpr int kMaxStanding = 5;
  bool valid = false;
  std::vector<int> standing;  // board indices of the per-board bits; empty: no per-board bits
  // The boards (bit i: board i) that casters (a Casters() value with kBoards) says may shadow a point.
  uint32_t BoardMask(uint8_t casters) const {
    if (!valid || standing.empty()) return ~0u;
    uint32_t m = 0;
    for (std::size_t k = 0; k < standing.size(); ++k)
      if (casters & (kFirstStanding << k)) m |= 1u << standing[k];
    return m;
  }
  Eigen::Vector3d u, w;  // unit axes of the plane (perpendicular to the light), table frame
  double u0 = 0, w0 = 0, inv_cell = 1;
  int nu = 0, nw = 0;
  std::vector<uint8_t> occ;
  // The casters (kObject | kBoards | kLow bits) that may shadow table point p_t; all when the grid is not valid.
  uint8_t Casters(const Eigen::Vector3d& p_t) const {
    if (!valid) return kObject | kBoards | kLow;
    const int i = static_cast<int>(std::floor((u.dot(p_t) - u0) * inv_cell));
    const int j = static_cast<int>(std::floor((w.dot(p_t) - w0) * inv_cell));
    if (i < 0 || j < 0 || i >= nu || j >= nw) return 0;
    return occ[static_cast<std::size_t>(j) * nu + i];
  }
};

// Triangles projected onto a plane (coordinates x, y) with a value that is affine over each projected
// triangle and larger for what is nearer (the depth towards the light; 1/z for the camera), binned into
// square tiles: exact visibility queries without traversing the BVH. A query point is decided only when
// every triangle lies clearly (by kMargin in position, relatively for values) inside or outside of it,
// otherwise it is left to the BVH; the margins are far above the BVH's float round-off.
struct TriTiles {
  static constexpr double kMargin = 2e-6;  // plane units (metres for the light, normalised image coordinates)
  struct Corner {
    double x, y, value;
  };
  struct Tri {
    double nx[3], ny[3], c[3];  // edge k: nx x + ny y + c >= 0 inside, in plane units
    double a, b, d;             // value = a x + b y + d
    double vmax;                // the largest value at its corners
    int32_t prim;               // the object's triangle
    bool flat;                  // (nearly) edge-on: no usable edges, always undecided near it
  };
  bool valid = false;
  double x0 = 0, y0 = 0, inv_tile = 1;
  int cols = 0, rows = 0;  // tiles
  std::vector<Tri> tris;
  std::vector<int32_t> first;  // per tile (row-major), into items (cols * rows + 1 entries)
  std::vector<int32_t> items;  // indices into tris
  // Rebuilds from triangles (three corners each) and their object triangle indices (buffers reused).
  void Build(const std::vector<std::array<Corner, 3>>& corners, const std::vector<int32_t>& prims);
  // Whether a triangle covers (x, y) with a value above `value` (by kMargin): 1 certainly, 0 certainly
  // not, -1 undecided.
  int Above(double x, double y, double value) const;
  // The triangle with the largest value at (x, y): its prim when certain (inside by kMargin, every other
  // one near it smaller by a relative 1e-5), -2 when certainly none covers it, -1 undecided.
  int Top(double x, double y) const;

 private:
  std::vector<std::array<double, 4>> boxes_;  // scratch
};

// The object seen from the light (the shadow test) and from the camera (supersampling rays), per view.
// Closed meshes keep only the triangles facing the viewpoint: a ray from the light side that reaches the
// solid enters it through one of those first, and a ray into the solid leaves it through one (so a ray
// towards the light is blocked iff one of them blocks it).
struct ObjectTiles {
  TriTiles light;  // plane perpendicular to the light (axes lu, lw, table frame), value: depth along l
  Eigen::Vector3d lu, lw, l;
  TriTiles camera;  // undistorted normalised image coordinates (x / z, y / z), value: 1 / z
  // The light side: whether the object blocks the ray from table point p_t towards the light.
  int Blocked(const Eigen::Vector3d& p_t) const {
    return light.valid ? light.Above(lu.dot(p_t), lw.dot(p_t), l.dot(p_t)) : -1;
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
  // per board, a box (x0, y0, x1, y1) in normalised camera coordinates (x / z, y / z) holding the
  // projection of its sheet (conservative, by its outline's corners); infinite when some corner lies
  // at or behind the camera. A camera ray outside it cannot hit the board.
  std::vector<std::array<double, 4>> board_box;
  // the same for the plate and its base (by their bounding box)
  std::array<double, 4> plate_box{-1e300, -1e300, 1e300, 1e300};
  // The shadow grid and the object's tiles, never null. Their buffers are reused by the thread's next
  // view once no view holds them any more (fresh pages cost more than building them).
  struct Buffers {
    ShadowGrid shadow_grid;
    ObjectTiles tiles;
  };
  std::shared_ptr<const Buffers> buffers;
  const ShadowGrid& shadow_grid() const { return buffers->shadow_grid; }
  const ObjectTiles& tiles() const { return buffers->tiles; }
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
// cam_xy: for a camera ray (from_camera), its direction's normalised camera coordinates (x / z, y / z)
// when known (z > 0), used to skip the boards whose screen box it misses; nullptr: unknown.
SurfaceHit Trace(const SceneImpl& s, const ViewGeom& v, const Ray& r, double tmin, double tmax, bool from_camera,
                 int hint = -1, bool maybe_object = true, int sure = -1, const double* cam_xy = nullptr);
// Whether anything that casts shadows (object, boards, plate, base) blocks o + t d for t in (0, tmax).
// object / boards / plate = false: the caller knows that the object / the boards / the plate and its base
// cannot block it (ShadowGrid).
// board_mask: of the boards, test only those with their bit set (bit i: board i; boards from 32 on always).
bool Occluded(const SceneImpl& s, const ViewGeom& v, const Ray& r, double tmax, bool object = true, bool boards = true,
              bool plate = true, uint32_t board_mask = ~0u);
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
