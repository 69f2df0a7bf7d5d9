#pragma once
// Calibration (docs/calibration.md):
//  - CalibrateTurntable: the scan's own frames. Intrinsics initialised from every (view, board) plane
//    (cv::calibrateCamera), a pose per view (solvePnP on all visible boards), the rotation axis from the
//    camera centres' circle, then one joint least-squares refinement (Ceres) of intrinsics + distortion +
//    the camera's pose relative to the axis + the axis in the layout frame + each view's turntable angle,
//    minimising reprojection error. Output in the table frame of docs/conventions.md.
//  - CalibrateIntrinsics: a hand-held sequence (AprilTag boards or a chessboard): intrinsics + a free pose
//    per view.
// Both report RMS, per-view errors, the parameters' standard deviations and a cross-validation figure.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "ngarig/calib/board.h"
#include "ngarig/calib/camera.h"
#include "ngarig/calib/detect.h"

namespace ngarig::calib {

struct CalibrationOptions {
  bool fix_aspect = false;        // fx = fy (OpenCV's CALIB_FIX_ASPECT_RATIO with ratio 1)
  // k3 = 0 (default): boards on a turntable rarely reach the image corners, where k3 acts; free, it wanders
  // (sim: 0.6 px of distortion error in the corners with k3 free, < 0.1 px fixed). Free it for wide lenses.
  bool fix_k3 = true;
  bool fix_tangential = false;    // p1 = p2 = 0
  double huber_px = 2.0;          // Huber loss scale on each corner's residual, px (0 = plain least squares), 0..100
  int max_iterations = 100;       // of the joint refinement, 1..10000
  // Tags seen more obliquely than this (angle between the tag's normal and the ray from the camera, from the
  // initial pose) are left out of the refinement: their corners are the least accurate (sim: RMS 0.08 px
  // within 70 deg, 0.2 px beyond). 90 keeps every tag facing the camera. deg, 10..90.
  double max_view_angle_deg = 70;
  // After a first refinement, a tag with a corner farther than max(outlier_px, 5 x RMS) from the model (a tag
  // partly hidden by the object, whose hidden corner apriltag guessed) is dropped and the refinement re-run.
  // 0 = keep every tag. px, 0..100.
  double outlier_px = 1.0;
  int min_views = 3;              // fewer usable views is an error, 1..1000 (the axis needs 3)
  int min_tags_per_view = 2;      // a view with fewer usable tags is excluded, 1..1000
  double missed_step_deg = 0.2;   // a step (view k - view k-1) off the commanded one by more is flagged, deg
  bool cross_validate = true;     // also calibrate each half of the views (even / odd) and compare
  // CalibrateTurntableFrames: calibrate, refit every tag's edges as straight lines through the first
  // pass's distortion (RefineQuadEdges with the camera), calibrate again. Under strong distortion a tag's
  // edges are curved in the image and a straight fit biases its corners (sim: wide_low's distortion
  // effect 0.38 px with one pass).
  bool refit_with_camera = true;
  // The refit pass on frames that were JPEG-compressed (TurntableFrame::jpeg) counts the edges' gradient
  // with its sign (EdgeGradient::kSigned). JPEG's ringing moves the rising-only centroid outward; counting
  // it helps some rigs and hurts others (sim, JPEG 75, 3 seeds, distortion effect over the whole image:
  // default 0.28 -> 0.11 px, tele_high 0.30 -> 0.09, but wide_low 0.16 -> 0.32 and strong 0.10 -> 0.23:
  // tags seen obliquely have a narrow border), so it is off by default (docs/calibration.md).
  bool signed_edges_on_jpeg = false;
  // CalibrateTurntableFrames' frame checks (warnings naming the view): more than this fraction of the
  // pixels saturated (>= 250); the steepest edges (98th percentile of the gradient) less steep than this
  // fraction of the median frame's (blur). 0..1.
  double warn_saturated_fraction = 0.05;
  // CalibrateTurntableFrames: a tag with more than this fraction of its box's pixels saturated is rejected
  // (clipped whites move its edges). 0..1.
  double max_saturated_tag_fraction = 0.1;
  double warn_sharpness_fraction = 0.5;
  // Board poses on the plate. The layout file's poses are held by default; `check_boards` solves once more
  // with every board's pose free (6 dof each; boards[0] is held: it defines the table frame's x), for the
  // boards seen in at least `refine_boards_min_views` views. A board found farther than board_shift_mm or
  // board_rotation_deg from its layout pose gets a warning, and the calibration then uses the refined
  // poses. `refine_boards` always uses them. Why not always: with the poses right, freeing them costs
  // accuracy (sim: fx's sigma doubles, the distortion's effect at the image corners rises from 0.14 to
  // 0.25 px on the wide rig); with a board off its pose, holding it biases everything (docs/calibration.md).
  bool refine_boards = false;
  bool check_boards = true;
  int refine_boards_min_views = 3;  // 1..1000
  double board_shift_mm = 0.5;      // > 0 (sim: refined boards that stand right move up to 0.17 mm)
  double board_rotation_deg = 0.2;  // > 0 (sim: up to 0.03 deg)
  // With both passes (background views): each pass is also solved alone and the two cameras compared;
  // when they differ by more than this (the camera moved between the passes) the background pass is
  // left out, with a warning. mm, deg (> 0).
  double moved_camera_mm = 1.0;
  double moved_camera_deg = 0.1;
  // Threads for the per-frame tag detection (CalibrateTurntableFrames) and the cross-validation's two
  // solves; 0: one per core. The results do not depend on it. 0..64.
  int threads = 0;
  // Warn (degenerate geometry) when fx's standard deviation exceeds this fraction of fx, or cx/cy's
  // exceeds `warn_sigma_c_px`.
  double warn_sigma_f_rel = 0.002;
  double warn_sigma_c_px = 2.0;
  void Check() const;  // throws InputError naming the field
};

// Standard deviations of the intrinsics, same units as CameraIntrinsics.
struct IntrinsicsSigma {
  double fx_px = 0, fy_px = 0, cx_px = 0, cy_px = 0, k1 = 0, k2 = 0, p1 = 0, p2 = 0, k3 = 0;
};

// The residuals of one view, for the pictures.
struct ViewResiduals {
  std::vector<Eigen::Vector2d> observed_px;
  std::vector<Eigen::Vector2d> reprojected_px;
  std::vector<int> tag;  // per corner
};

// Two calibrations from disjoint halves of the views, compared over the image: each pixel of a 32 x 24
// grid unprojected with one and projected with the other.
struct CrossValidation {
  bool done = false;
  int views_a = 0, views_b = 0;
  double rms_px = 0, max_px = 0;
  std::string note;  // why it was not done
};

struct TurntableView {
  int index = 0;                  // the view's index in the session (within its pass)
  double commanded_deg = 0;
  // A view of the background pass (the empty turntable, swept again with the same camera): the boards
  // are seen again with fresh noise, so these views add corners to the same camera and axis. Steps are
  // checked within each pass.
  bool background = false;
  std::vector<TagDetection> tags; // filtered (FilterForLayout)
};

struct TurntableViewResult {
  int index = 0;
  bool background = false;        // of the background pass (TurntableView::background)
  bool used = false;
  std::string excluded;           // why a view was not used
  int tags = 0, corners = 0;
  double commanded_deg = 0;
  double angle_deg = 0;           // estimated turntable angle (the first used view is fixed at its commanded one)
  double angle_sigma_deg = 0;
  double angle_error_deg = 0;     // angle_deg - commanded_deg
  double step_error_deg = 0;      // (angle - previous used view's angle) - (commanded - previous commanded)
  bool missed_step = false;       // |step_error_deg| > missed_step_deg
  double rms_px = 0;
  double max_px = 0;
  Eigen::Isometry3d table_from_camera = Eigen::Isometry3d::Identity();
  Eigen::Vector3d position_sigma_m = Eigen::Vector3d::Zero();  // camera centre in the table frame, 1 sigma
  ViewResiduals residuals;
  // Tags of this view's input that the refinement left out, with why (seen too obliquely, an outlier).
  std::map<int, std::string> tags_left_out;
};

struct TurntableCalibration {
  CameraIntrinsics camera;
  IntrinsicsSigma sigma;
  double rms_px = 0;
  int views_used = 0;
  int corners = 0;
  // The table frame in the layout's frame (the layout's frame is where the boards' poses are given): the
  // axis, and the conventional table frame built on it (docs/conventions.md).
  Eigen::Isometry3d layout_from_table = Eigen::Isometry3d::Identity();
  Eigen::Vector3d axis_in_layout = Eigen::Vector3d::UnitZ();  // unit
  double axis_sigma_deg = 0;      // 1-sigma angle of the axis direction
  // The camera, fixed in the world (world = the table frame at turntable angle 0):
  // table_from_camera(a) = Rz(-a) * world_from_camera.
  Eigen::Isometry3d world_from_camera = Eigen::Isometry3d::Identity();
  std::vector<TurntableViewResult> views;  // every input view, in input order
  CrossValidation cross_validation;
  std::vector<std::string> warnings;
  int iterations = 0;
  int outlier_tags = 0;             // (view, tag) pairs dropped as outliers
  // Per layout board: its pose as the layout file gives it and as refined (table frame of the layout,
  // i.e. layout_from_board), and how far apart they are.
  struct BoardResult {
    std::string name;
    bool refined = false;
    int views = 0;                    // views in which the board's tags were used
    Eigen::Isometry3d layout_from_board_nominal = Eigen::Isometry3d::Identity();
    Eigen::Isometry3d layout_from_board = Eigen::Isometry3d::Identity();
    double shift_mm = 0, rotation_deg = 0;  // refined vs nominal (the board's centre, its orientation)
  };
  std::vector<BoardResult> boards;
  bool boards_refined = false;      // the result uses refined board poses (refine_boards, or the check found one off)
  // check_boards: the boards' poses as the check found them (empty when it did not run)
  std::vector<BoardResult> board_check;
  // With both passes: the object pass's camera against the background pass's, each solved alone.
  struct PassComparison {
    bool done = false;
    double shift_mm = 0, rotation_deg = 0;
    bool moved = false;               // beyond moved_camera_mm / moved_camera_deg: background left out
  } passes;
  CameraIntrinsics initial_camera;  // after the per-board initialisation (before the joint refinement)
};

// Throws InputError naming how many usable views were found when fewer than options.min_views.
TurntableCalibration CalibrateTurntable(const BoardLayout& layout, int width_px, int height_px,
                                        const std::vector<TurntableView>& views, const CalibrationOptions& options = {});

// ------------------------------------------------------------------------- intrinsics (hand-held)

struct IntrinsicsView {
  std::string name;                       // file name, for messages
  std::vector<Correspondence> points;     // board frame points (for several boards: layout frame)
  bool planar_per_board = true;           // points of one board share z = 0 in `point_m` (board frame)
};

struct IntrinsicsViewResult {
  std::string name;
  bool used = false;
  std::string excluded;
  int corners = 0;
  double rms_px = 0, max_px = 0;
  Eigen::Isometry3d camera_from_target = Eigen::Isometry3d::Identity();
  ViewResiduals residuals;
};

struct IntrinsicsCalibration {
  CameraIntrinsics camera;
  IntrinsicsSigma sigma;
  double rms_px = 0;
  int views_used = 0;
  int corners = 0;
  std::vector<IntrinsicsViewResult> views;
  CrossValidation cross_validation;
  std::vector<std::string> warnings;
};

// Each view: points of a rigid target (one chessboard, or a whole layout of boards in the layout frame).
// For the initialisation every view's points must include at least one planar group (same `board`, z = 0
// in the board frame) when `board_frame_points` gives them; `board_frame_points[v]` may be empty when
// view v's points are already planar (z = 0).
IntrinsicsCalibration CalibrateIntrinsics(int width_px, int height_px, const std::vector<IntrinsicsView>& views,
                                          const CalibrationOptions& options = {},
                                          const std::vector<std::vector<Correspondence>>& board_frame_points = {});

// The largest and RMS pixel difference over a 32 x 24 grid of the image between two cameras (each pixel
// unprojected by `a`, projected by `b`).
std::pair<double, double> ProjectionDifference(const CameraIntrinsics& a, const CameraIntrinsics& b);
// The distortion's effect only: each grid pixel's ideal ray under `truth`'s K, distorted by `truth` and by
// `estimate`'s coefficients (both with truth's K): largest difference in px.
double DistortionDifference(const CameraIntrinsics& truth, const CameraIntrinsics& estimate);

}  // namespace ngarig::calib
