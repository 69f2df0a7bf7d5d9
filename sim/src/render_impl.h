#pragma once
// The renderer's scene, private to ngarig_sim (render.cc builds it, render_trace.cc traces it).
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <opencv2/core.hpp>
#include <vector>

#include "ngarig/calib/board.h"
#include "ngarig/sim/render.h"
#include "render_bvh.h"

namespace ngarig::sim {

// Linear-RGB colour (R, G, B).
using Rgb = Eigen::Array3f;

enum class HitKind : uint8_t { kNone, kObject, kBoard, kPlateTop, kPlateSide, kBase, kFloor, kBackdrop };

struct SurfaceHit {
  HitKind kind = HitKind::kNone;
  int index = -1;     // object: triangle; board: board index
  double t = 0;       // ray parameter (the camera-frame depth for camera rays)
  float u = 0, v = 0; // object: barycentrics
};

struct LabelTexture {
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();  // board frame, metres
  double rotation_rad = 0;
  double half_w = 0, half_h = 0;  // box half sizes, metres
  double px_per_m = 0;
  cv::Mat cover;                  // CV_8UC1 ink coverage
};

struct BoardPrim {
  calib::Board board;
  int index = 0;
  Eigen::Matrix3d R_tb;                 // table_from_board rotation
  Eigen::Vector3d t_tb;                 // and translation
  Eigen::Vector3d normal;               // table frame, the printed face's normal
  Eigen::Vector3d ex, ey;               // table frame, the board's x and y axes
  double plane_d = 0;                   // normal . t_tb
  Eigen::Vector3d sphere_c{0, 0, 0};    // table frame bounding sphere of the sheet
  double sphere_r2 = 0;
  std::vector<calib::BoardTag> tags;
  std::vector<calib::TagBitmap> bitmaps;
  struct FastTag {
    double cx, cy, c, s, inv_cell, half;  // centre, cos/sin of the rotation, cells per metre, total_width / 2
    int width;                            // total_width
    int label;                            // index into labels, -1 when none
    double lu0, lv0, lu1, lv1;            // the label's box in tag-image cells (when label >= 0)
  };
  double free_cells = 0;  // white beyond each tag image before anything else is printed, cells
  std::vector<FastTag> fast;
  std::vector<LabelTexture> labels;
  Eigen::AlignedBox2d sheet;            // grid sheet
  Eigen::Vector2d ring_radii{0, 0};     // ring sheet radii
  bool ring = false;
  double pitch = 0;                     // grid: tag_size + spacing
  double inv_pitch = 0;                 // and its reciprocal
  double grid_w = 0, grid_h = 0;        // grid: tag area size

  Eigen::Vector2d ToBoard(const Eigen::Vector3d& p_table) const {
    const Eigen::Vector3d d = p_table - t_tb;
    return {ex.dot(d), ey.dot(d)};
  }
  // The tag nearest to board point p (its image may or may not contain p); -1 if the board has none.
  inline int NearestTag(const Eigen::Vector2d& p) const;
  bool OnSheet(const Eigen::Vector2d& p) const {
    if (!ring) return sheet.contains(p);
    const double d2 = p.squaredNorm();
    return d2 >= ring_radii.x() * ring_radii.x() && d2 <= ring_radii.y() * ring_radii.y();
  }
};

// atan2 to ~1e-5 rad (a minimax polynomial on [0, 1] and octant folding)
inline double FastAtan2(double y, double x) {
  const double ax = std::abs(x), ay = std::abs(y);
  const double mx = std::max(ax, ay), mn = std::min(ax, ay);
  if (mx == 0) return 0;
  const double a = mn / mx, s = a * a;
  double r = a * (0.99997726 + s * (-0.33262347 + s * (0.19354346 + s * (-0.11643287 + s * (0.05265332 + s * -0.01172120)))));
  if (ay > ax) r = std::numbers::pi / 2 - r;
  if (x < 0) r = std::numbers::pi - r;
  return y < 0 ? -r : r;
}

// (inline: called for every camera ray that reaches a board)
inline int BoardPrim::NearestTag(const Eigen::Vector2d& p) const {
  if (tags.empty()) return -1;
  if (!ring) {
    const int c = std::clamp(static_cast<int>(std::floor((p.x() + grid_w / 2 + (pitch - board.tag_size_m) / 2) * inv_pitch)), 0,
                             board.cols - 1);
    const int r = std::clamp(
        static_cast<int>(std::floor((board.margin_m + grid_h - p.y() + (pitch - board.tag_size_m) / 2) * inv_pitch)), 0,
        board.rows - 1);
    return r * board.cols + c;
  }
  const double step = 2 * std::numbers::pi / board.count;
  const double a = (FastAtan2(p.y(), p.x()) - board.start_deg * std::numbers::pi / 180) / step;
  // std::lround (half away from zero) without the library call
  int i = static_cast<int>(a + (a >= 0 ? 0.5 : -0.5));
  while (i < 0) i += board.count;  // (a is within about one turn: no integer division)
  while (i >= board.count) i -= board.count;
  return i;
}

// Which part of a board a point lies on, for the adaptive sampler's "same surface" test.
enum class BoardInk : uint8_t { kPaper, kInk, kLabel };

class SceneImpl {
 public:
  RigConfig rig;
  planner::TriangleMesh mesh;  // table frame
  bool mesh_closed = false;    // closed, manifold, outward-oriented (back faces can be culled)
  detail::Bvh bvh;
  std::vector<std::array<Eigen::Vector3f, 3>> corner_normals;  // per face, crease-aware smooth normals
  enum class Material { kCeramic, kVertex, kTexture, kUniform, kSmooth, kPatches } material = Material::kCeramic;
  cv::Mat texture;  // CV_32FC3 linear RGB, texture images (row 0 = top)
  std::vector<Eigen::Vector3f> vertex_albedo;  // linearised vertex colours (kVertex)
  std::vector<BoardPrim> boards;
  double floor_z = 0;          // world, metres
  Eigen::Vector3d backdrop_n;  // world unit normal, facing the camera
  double backdrop_d = 0;       // backdrop plane: n . x + d = 0
  double spec_cutoff = 1;      // n.h below which the object's highlight is < 1e-4

  void Build(const RigConfig& r, planner::TriangleMesh object);

  // The exact mean albedo of the print over a pixel's footprint on board b: the quadrilateral q (board
  // frame, corners in order), integrated over the tag's cells (box filter). False when the footprint
  // reaches a label or a neighbouring tag (the caller samples instead).
  bool PrintCoverage(const BoardPrim& b, const Eigen::Vector2d q[4], Rgb& mean) const;
  // Albedo of the object at a hit.
  Rgb ObjectAlbedo(const SurfaceHit& h, const Eigen::Vector3d& p_table) const;
  Eigen::Vector3d ObjectNormal(const SurfaceHit& h) const;
  // Board appearance at board point p: albedo and the ink class.
  Rgb BoardAlbedo(const BoardPrim& b, const Eigen::Vector2d& p, BoardInk& ink, int& region) const;
};

// The procedural glaze: a deterministic mottled 3D colour pattern (linear RGB).
Rgb CeramicAlbedo(const Eigen::Vector3d& p);
// A subtle bench texture for the floor (linear RGB multiplier around 1).
float FloorPattern(const Eigen::Vector3d& p);

}  // namespace ngarig::sim
