#pragma once
// Checks a frame must pass before the scan accepts it: not black, not saturated, not frozen (bit-identical
// to the previous accepted frame), not blurred (variance of the Laplacian against the running median of the
// pass's accepted frames), the expected size. A frame that fails is retried (ScanOptions::capture_retries).
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

namespace ngarig::acq {

struct FrameCheckOptions {
  bool enabled = true;                 // false accepts every frame (the size check stays on)
  double black_mean_max = 8.0;         // gray mean at or below this ...            (0..255)
  double black_p99_max = 24.0;         // ... and 99th gray percentile at or below this: black (0..255)
  double saturated_level = 250.0;      // a gray value at or above this counts as saturated (1..255)
  double saturated_fraction_max = 0.5; // more than this fraction of saturated pixels: saturated (0..1]
  bool frozen = true;                  // reject a frame bit-identical to the previous accepted one
  double blur_ratio_min = 0.3;         // Laplacian variance below ratio x running median: blurred (0..1)
  int blur_min_history = 3;            // accepted frames needed before the blur check applies (1..1000)

  // Throws InputError naming the field and the accepted range.
  void Check() const;
};

// What a failed check found. `check` is one of "black", "saturated", "frozen", "blurred", "size".
struct FrameProblem {
  std::string check;
  std::string detail;  // the measured value against the limit
};

struct FrameStats {
  double mean_gray = 0;
  double p99_gray = 0;
  double saturated_fraction = 0;
  double sharpness = 0;  // variance of the Laplacian of the gray image
};

// Measures a frame (8-bit BGR or gray); `saturated_level` as FrameCheckOptions::saturated_level.
FrameStats MeasureFrame(const cv::Mat& image, double saturated_level = 250.0);

class FrameChecker {
 public:
  // `expected` is the frame size every frame must have (0 x 0: take the first frame's).
  FrameChecker(FrameCheckOptions options, cv::Size expected);

  // Checks `image` (with its MeasureFrame(image, options.saturated_level)) against the options and the
  // history; does not change the history.
  std::optional<FrameProblem> Check(const cv::Mat& image, const FrameStats& stats) const;
  // Records an accepted frame: it becomes the "previous" frame and its sharpness joins the history.
  void Accept(const cv::Mat& image, double sharpness);
  // Seeds the history from a previous run (resume): sharpness of the accepted views in order.
  void SeedSharpness(double sharpness) { history_.push_back(sharpness); }
  void SeedPrevious(const cv::Mat& image) { previous_ = image.clone(); }
  // Starts a new pass (background vs object): the blur history restarts; the previous frame is kept.
  void NewPass() { history_.clear(); }

  // The running median of accepted frames' sharpness (nullopt with fewer than blur_min_history).
  std::optional<double> MedianSharpness() const;
  cv::Size expected() const { return expected_; }

 private:
  FrameCheckOptions options_;
  cv::Size expected_;
  cv::Mat previous_;
  std::vector<double> history_;
};

}  // namespace ngarig::acq
