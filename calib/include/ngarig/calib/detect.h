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

// The image apriltag decodes. apriltag thresholds each tile at its (min + max) / 2 and decodes bits at the
// midpoint of the black and white levels, so the tone curve decides what it reads:
//  - kLinearised: the sRGB curve inverted first. On the simulator (blur in linear light, as in a lens) its
//    corners are the most accurate (0.08 px RMS against 0.22 px raw); on real photos processed in sRGB
//    (downsampled, sharpened, small or low-contrast tags) it loses tags: apriltag's golden photos 21 of 47.
//  - kRaw: the grey image as it is: 46 of 47 on the golden photos, but it misses obliquely seen tags that
//    the linearised image reads (9 more real tags in one golden photo, confirmed by OpenCV's aruco).
//  - kBoth (default): both, merged per physical tag (same id, centres within half the tag's edge). A tag
//    decoded in both takes the linearised corners when the two agree within `max_variant_difference_px`;
//    when they do not, it is marked inconsistent and FilterForLayout rejects it. docs/calibration.md.
enum class DetectImage { kBoth, kLinearised, kRaw };
std::string DetectImageName(DetectImage image);            // "both", "linearised", "raw"
DetectImage DetectImageFromName(const std::string& name);  // throws InputError listing the names

struct DetectorOptions {
  TagFamily family = TagFamily::kTag36h11;
  double decimation = 1.0;        // apriltag quad_decimate: quad search on an image this many times smaller, 1..8
  double sigma_px = 0.0;          // apriltag quad_sigma: Gaussian blur before the quad search, px, 0..5
  int threads = 1;                // apriltag worker threads, 1..64
  bool refine_edges = true;       // apriltag refine_edges (snap edges to the gradient; only acts when decimation > 1)
  double decode_sharpening = 0.25;  // apriltag decode_sharpening, 0..1
  int max_hamming = 1;            // bit errors corrected when decoding, 0..2 (2 needs much memory for 36h11)
  DetectImage image = DetectImage::kBoth;  // which image apriltag decodes (see DetectImage)
  // Refit every tag's corners on the linearised image (the raw one under kRaw) with RefineQuadEdges:
  // straight edges through the gradient's centroid. Sim: 0.034 px RMS against apriltag's 0.077 px.
  bool refit_edges = true;
  // kBoth: a tag decoded in both images whose corners differ by more than this (after the convention
  // offset) is inconsistent: rejected. px, 0.1..50.
  double max_variant_difference_px = 2.0;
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
  // Which image decoded it: kBoth (corners, hamming and margin from the linearised image), kLinearised
  // or kRaw (only that one).
  DetectImage found_in = DetectImage::kRaw;
  double variant_difference_px = 0;  // kBoth: the largest corner difference between the two decodings
  bool inconsistent = false;         // kBoth and variant_difference_px > max_variant_difference_px
  // Its corners were refitted by RefineQuadEdges (refit_edges; always for a raw-only tag under kBoth,
  // whose raw corners carry the sRGB curve's bias); false: apriltag's corners.
  bool edges_refitted = false;
  Eigen::Vector2d Centre() const { return (corners_px[0] + corners_px[1] + corners_px[2] + corners_px[3]) / 4; }
  double MinEdgePx() const;          // the shortest of the quad's four edges
};

// RAII over apriltag_detector_t and its family. Not thread-safe (one detector per thread).
class TagDetector {
 public:
  explicit TagDetector(const DetectorOptions& options = {});  // throws InputError / std::runtime_error
  ~TagDetector();
  TagDetector(const TagDetector&) = delete;
  TagDetector& operator=(const TagDetector&) = delete;

  // Every tag apriltag decodes in an 8-bit image (1 or 3 channels, BGR) seen as options().image says,
  // corners in OpenCV pixels; with kBoth, one entry per physical tag (repeated ids stay). Throws InputError for an empty or wrong-type image, std::runtime_error when apriltag fails (errno).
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

// The verdict on one detection of a frame (FilterForLayout): kept, or rejected and why.
struct TagVerdict {
  TagDetection tag;
  int board = -1;       // layout board index; -1: on no board
  bool kept = false;
  std::string reason;   // why it was rejected (empty when kept)
};

// Refits a quad's corners (OpenCV pixels) on `gray`: each edge, straight in the undistorted image (through
// `camera`; nullptr: straight in the image), is searched along its normal within `reach_px` for the
// centroid of the gradient, a line is fitted to each edge in undistorted coordinates and the corners are
// where the lines meet. False (corners unchanged) when an edge shows too little gradient or a corner would
// move more than `reach_px`. With the camera, a tag's curved edges under strong distortion no longer bias
// its corners (apriltag fits straight lines in the image).
// gradient: how the gradient across an edge is counted (see EdgeGradient).
enum class EdgeGradient {
  kRising,  // only where it rises across the edge (apriltag's refine_edges): a clean image's edge profile
  kSigned,  // with its sign, outward from the peak until a strong opposite gradient (below a quarter of the
            // peak: the next edge): a JPEG frame's ringing, a dip beside each edge, counts against it
            // there, where counting only the rise moves the edge outward (default rig: 0.010 px at quality
            // 90, 0.029 px at 75)
};
bool RefineQuadEdges(const cv::Mat& gray, std::array<Eigen::Vector2d, 4>& corners, double reach_px,
                     const CameraIntrinsics* camera = nullptr, EdgeGradient gradient = EdgeGradient::kRising);

// The linearised grey image of an 8-bit frame (1 or 3 channels): what DetectImage::kLinearised decodes.
cv::Mat LinearisedGray(const cv::Mat& image);

// The detections of one frame kept for a layout. Rejected, each with a warning: tags on no board, tags
// whose two decodings disagree (DetectImage::kBoth), tags with a corner within `border_px` of the image
// edge, and repeated ids: of the copies of an id, the one that fits its board's other tags (a homography
// from 2+ other tags of that board, within a quarter of the tag's edge) is kept and the others rejected;
// when none or several fit, every copy is rejected.
struct FrameTags {
  std::vector<TagDetection> tags;      // kept
  std::vector<std::string> warnings;
  std::vector<TagVerdict> verdicts;    // every detection, in the detector's order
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
