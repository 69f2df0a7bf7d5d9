#include "ngarig/acquisition/frame_checks.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "ngarig/acquisition/errors.h"

namespace ngarig::acq {

void FrameCheckOptions::Check() const {
  auto bad = [](const std::string& what) { throw InputError("frame check options: " + what); };
  auto in = [](double v, double lo, double hi) { return v >= lo && v <= hi; };
  if (!in(black_mean_max, 0, 255)) bad(fmt::format("black_mean_max must be in 0..255, got {}", black_mean_max));
  if (!in(black_p99_max, 0, 255)) bad(fmt::format("black_p99_max must be in 0..255, got {}", black_p99_max));
  if (!in(saturated_level, 1, 255)) bad(fmt::format("saturated_level must be in 1..255, got {}", saturated_level));
  if (!(saturated_fraction_max > 0) || saturated_fraction_max > 1)
    bad(fmt::format("saturated_fraction_max must be in (0, 1], got {}", saturated_fraction_max));
  if (!(blur_ratio_min >= 0) || blur_ratio_min >= 1)
    bad(fmt::format("blur_ratio_min must be in [0, 1), got {}", blur_ratio_min));
  if (blur_min_history < 1 || blur_min_history > 1000)
    bad(fmt::format("blur_min_history must be in 1..1000, got {}", blur_min_history));
}

FrameStats MeasureFrame(const cv::Mat& image, double saturated_level) {
  FrameStats s;
  if (image.empty()) return s;
  cv::Mat gray;
  if (image.channels() == 3)
    cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  else if (image.channels() == 4)
    cv::cvtColor(image, gray, cv::COLOR_BGRA2GRAY);
  else
    gray = image;
  if (gray.depth() != CV_8U) gray.convertTo(gray, CV_8U);
  std::array<uint64_t, 256> hist{};
  for (int r = 0; r < gray.rows; ++r) {
    const uint8_t* p = gray.ptr<uint8_t>(r);
    for (int c = 0; c < gray.cols; ++c) ++hist[p[c]];
  }
  const double n = static_cast<double>(gray.total());
  double sum = 0;
  for (int v = 0; v < 256; ++v) sum += static_cast<double>(v) * static_cast<double>(hist[v]);
  s.mean_gray = sum / n;
  uint64_t acc = 0;
  const auto p99_count = static_cast<uint64_t>(std::ceil(0.99 * n));
  for (int v = 0; v < 256; ++v) {
    acc += hist[v];
    if (acc >= p99_count) {
      s.p99_gray = v;
      break;
    }
  }
  cv::Mat lap;
  cv::Laplacian(gray, lap, CV_64F);
  cv::Scalar mean, sd;
  cv::meanStdDev(lap, mean, sd);
  s.sharpness = sd[0] * sd[0];
  uint64_t sat = 0;
  for (int v = std::clamp(static_cast<int>(std::ceil(saturated_level)), 0, 255); v < 256; ++v) sat += hist[v];
  s.saturated_fraction = static_cast<double>(sat) / n;
  return s;
}

FrameChecker::FrameChecker(FrameCheckOptions options, cv::Size expected) : options_(options), expected_(expected) {
  options_.Check();
}

std::optional<FrameProblem> FrameChecker::Check(const cv::Mat& image, const FrameStats& stats) const {
  if (image.empty()) return FrameProblem{"size", "the frame is empty"};
  if (image.type() != CV_8UC3)
    return FrameProblem{"size", fmt::format("the frame is not 8-bit BGR (OpenCV type {}, channels {})", image.type(),
                                            image.channels())};
  if (expected_.width > 0 && image.size() != expected_)
    return FrameProblem{"size", fmt::format("{}x{} px, expected {}x{}", image.cols, image.rows, expected_.width,
                                            expected_.height)};
  if (!options_.enabled) return std::nullopt;
  if (stats.mean_gray <= options_.black_mean_max && stats.p99_gray <= options_.black_p99_max)
    return FrameProblem{"black", fmt::format("gray mean {:.1f} <= {:.1f} and 99th percentile {:.0f} <= {:.0f}",
                                             stats.mean_gray, options_.black_mean_max, stats.p99_gray,
                                             options_.black_p99_max)};
  const double sat = stats.saturated_fraction;
  if (sat > options_.saturated_fraction_max)
    return FrameProblem{"saturated", fmt::format("{:.1f} % of pixels at or above {:.0f}, limit {:.1f} %", 100 * sat,
                                                 options_.saturated_level, 100 * options_.saturated_fraction_max)};
  if (options_.frozen && !previous_.empty() && previous_.size() == image.size() && previous_.type() == image.type() &&
      cv::norm(previous_, image, cv::NORM_INF) == 0)
    return FrameProblem{"frozen", "bit-identical to the previous accepted frame (the camera delivered a stale frame)"};
  if (auto median = MedianSharpness(); median && options_.blur_ratio_min > 0 &&
                                       stats.sharpness < options_.blur_ratio_min * *median)
    return FrameProblem{"blurred", fmt::format("Laplacian variance {:.1f} < {:.2f} x running median {:.1f}",
                                               stats.sharpness, options_.blur_ratio_min, *median)};
  return std::nullopt;
}

void FrameChecker::Accept(const cv::Mat& image, double sharpness) {
  if (expected_.width <= 0) expected_ = image.size();
  previous_ = image.clone();
  history_.push_back(sharpness);
}

std::optional<double> FrameChecker::MedianSharpness() const {
  if (static_cast<int>(history_.size()) < options_.blur_min_history) return std::nullopt;
  std::vector<double> h = history_;
  const size_t mid = h.size() / 2;
  std::nth_element(h.begin(), h.begin() + static_cast<std::ptrdiff_t>(mid), h.end());
  double m = h[mid];
  if (h.size() % 2 == 0) {
    const double lo = *std::max_element(h.begin(), h.begin() + static_cast<std::ptrdiff_t>(mid));
    m = 0.5 * (m + lo);
  }
  return m;
}

}  // namespace ngarig::acq
