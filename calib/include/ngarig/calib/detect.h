#pragma once
// AprilTag detection (apriltag 3.3, wrapped; PRIVATE to this module) and chessboard detection (OpenCV),
// with corners in the project's pixel convention (docs/conventions.md: OpenCV's, pixel (0, 0) = the
// centre of the top-left pixel). docs/calibration.md explains the measured apriltag offset and the
// refinement choices.
#include <Eigen/Core>
#include <array>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "ngarig/calib/board.h"

namespace ngarig::calib {

struct DetectorOptions {
  TagFamily family = TagFamily::kTag36h11;
  double decimation = 1.0;        // apriltag quad_decimate: quad search on an image this many times smaller, 1..8
  double sigma_px = 0.0;          // apriltag quad_sigma: Gaussian blur before the quad search, px, 0..5
  int threads = 1;                // apriltag worker threads, 1..64
  bool refine_edges = true;       // apriltag refine_edges (snap edges to the gradient; only acts when decimation > 1)
  double decode_sharpening = 0.25;  // apriltag decode_sharpening, 0..1
  int max_hamming = 1;            // bit errors corrected when decoding, 0..2 (2 needs much memory for 36h11)
  // Invert the sRGB curve before detecting (a UVC webcam's frames are sRGB): without it, dark squares look
  // about 0.2 px smaller than they are (measured on the simulator, docs/calibration.md).
  bool linearise_srgb = true;
  // cv::cornerSubPix on each corner after apriltag (window `subpix_window_px`). Off by default: the tag's
  // corner is an L-shaped corner, not a saddle, and the sim ground truth shows it makes corners worse.
  bool subpix = false;
  int subpix_window_px = 3;       // half window, 1..10
  void Check() const;             // throws InputError naming the field
};

// One decoded tag. Corners in apriltag's order (board.h: 0 bottom-left, 1 bottom-right, 2 top-right,
// 3 top-left of the upright tag), OpenCV pixels.
struct TagDetection {
  int id = 0;
  std::array<Eigen::Vector2d, 4> corners_px;
  int hamming = 0;
  double decision_margin = 0;
};

// RAII over apriltag_detector_t and its family. Not thread-safe (one detector per thread).
class TagDetector {
 public:
  explicit TagDetector(const DetectorOptions& options = {});  // throws InputError / std::runtime_error
  ~TagDetector();
  TagDetector(const TagDetector&) = delete;
  TagDetector& operator=(const TagDetector&) = delete;

  // Every tag apriltag decodes in an 8-bit image (1 or 3 channels, BGR), corners in OpenCV pixels.
  // Throws InputError for an empty or wrong-type image, std::runtime_error when apriltag fails (errno).
  std::vector<TagDetection> Detect(const cv::Mat& image) const;
  // apriltag's raw corners (its own convention, no linearising, no offset, no refinement): for tests.
  std::vector<TagDetection> DetectRaw(const cv::Mat& gray) const;
  const DetectorOptions& options() const { return options_; }

  // What this build adds to apriltag 3.3's corners to reach OpenCV's convention at `decimation`
  // (measured against the simulator's ground truth: tests/calib/detect_test.cc).
  static Eigen::Vector2d ConventionOffset(double decimation);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  DetectorOptions options_;
};

// The detections of one frame kept for a layout: tags not on any board, ids seen twice, and tags with a
// corner within `border_px` of the image edge are dropped, each with a warning (also logged).
struct FrameTags {
  std::vector<TagDetection> tags;
  std::vector<std::string> warnings;
};
FrameTags FilterForLayout(const std::vector<TagDetection>& found, const BoardLayout& layout, int width_px,
                          int height_px, double border_px = 3.0);

// One image point with its known 3D position (metres): in the layout (table) frame for turntable views,
// in the board's own frame for single-target views.
struct Correspondence {
  Eigen::Vector3d point_m = Eigen::Vector3d::Zero();
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
  int board = 0;  // layout board index (chessboard: 0)
  int tag = -1;   // tag id (chessboard: -1)
};
// The correspondences of a frame's tags: points in the table frame (`in_board_frame` false) or in each
// board's frame (true).
std::vector<Correspondence> TagCorrespondences(const FrameTags& frame, const BoardLayout& layout, bool in_board_frame);

// A chessboard target: inner corners cols x rows, square edge in metres.
struct ChessboardTarget {
  int cols = 9;              // inner corners along a row, 2..100
  int rows = 6;              // inner corners along a column, 2..100
  double square_m = 0.025;   // 0 < square_m
  void Check() const;
};
// cv::findChessboardCorners + cornerSubPix (11x11 window, as OpenCV's calibration sample); nullopt when the
// board is not found. Points in the board frame (x along a row, y down the columns, z = 0).
std::optional<std::vector<Correspondence>> DetectChessboard(const cv::Mat& image, const ChessboardTarget& target);

}  // namespace ngarig::calib
