// Detection over the frames + CalibrateTurntable.
#include "ngarig/calib/calibrate_frames.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <future>
#include <opencv2/imgproc.hpp>
#include <thread>
#include <vector>

namespace ngarig::calib {

FramesCalibration CalibrateTurntableFrames(const std::vector<TurntableFrame>& frames, const BoardLayout& layout,
                                           const DetectorOptions& detector, const CalibrationOptions& options,
                                           double border_px) {
  options.Check();
  if (frames.empty()) throw InputError("calibration: no frames");
  const cv::Size size = frames[0].image.size();
  FramesCalibration out;
  const auto t0 = std::chrono::steady_clock::now();
  for (const auto& f : frames)
    if (f.image.size() != size)
      throw InputError("calibration: frame " + std::to_string(f.index) + " is " + std::to_string(f.image.cols) + "x" +
                       std::to_string(f.image.rows) + ", the first is " + std::to_string(size.width) + "x" +
                       std::to_string(size.height));
  // The frames are independent: one detector per worker (an apriltag detector is not re-entrant), frame
  // k to worker k mod n; results in frame order, so the outcome does not depend on the worker count.
  std::vector<FrameTags> found(frames.size());
  const std::size_t workers =
      std::clamp<std::size_t>(options.threads > 0 ? static_cast<std::size_t>(options.threads)
                                                            : std::max(1u, std::thread::hardware_concurrency()),
                              1, std::min<std::size_t>(8, frames.size()));
  auto work = [&](std::size_t w) {
    const TagDetector det(detector);
    for (std::size_t k = w; k < frames.size(); k += workers)
      found[k] = FilterForLayout(det.Detect(frames[k].image), layout, size.width, size.height, border_px);
  };
  {
    std::vector<std::future<void>> jobs;
    for (std::size_t w = 1; w < workers; ++w) jobs.push_back(std::async(std::launch::async, work, w));
    work(0);
    for (auto& j : jobs) j.get();  // rethrows a worker's exception
  }
  std::vector<TurntableView> views;
  for (std::size_t k = 0; k < frames.size(); ++k) {
    const auto& f = frames[k];
    for (const auto& w : found[k].warnings)
      spdlog::warn("calibrate: {}view {}: {}", f.background ? "background " : "", f.index, w);
    views.push_back({f.index, f.commanded_deg, f.background, found[k].tags});
    out.detections.push_back(std::move(found[k]));
  }
  const auto t1 = std::chrono::steady_clock::now();
  if (options.refit_with_camera) {
    // First pass without the cross-validation; then every kept tag's edges refitted as straight lines in
    // the undistorted image of the first pass's camera (a tag's edges are curved in a distorted image,
    // and a straight-line fit there biases its corners), and the calibration run again.
    CalibrationOptions first = options;
    first.cross_validate = false;  // the first pass only has to give the refit a camera
    const TurntableCalibration c1 = CalibrateTurntable(layout, size.width, size.height, views, first);
    out.first_pass_rms_px = c1.rms_px;
    auto refit = [&](std::size_t w) {
      for (std::size_t k = w; k < frames.size(); k += workers) {
        const cv::Mat lin = detector.image == DetectImage::kRaw ? cv::Mat() : LinearisedGray(frames[k].image);
        cv::Mat gray;
        if (detector.image == DetectImage::kRaw) {
          if (frames[k].image.channels() == 3) cv::cvtColor(frames[k].image, gray, cv::COLOR_BGR2GRAY);
          else gray = frames[k].image;
        }
        for (auto& t : views[k].tags) {
          auto c = t.corners_px;
          if (RefineQuadEdges(detector.image == DetectImage::kRaw ? gray : lin, c, std::clamp(0.05 * t.MinEdgePx(), 1.0, 2.0),
                              &c1.camera)) {
            t.corners_px = c;
            t.edges_refitted = true;
          }
        }
      }
    };
    std::vector<std::future<void>> jobs;
    for (std::size_t w = 1; w < workers; ++w) jobs.push_back(std::async(std::launch::async, refit, w));
    refit(0);
    for (auto& j : jobs) j.get();
    // the detections' record follows (same tags, same order as the kept verdicts)
    for (std::size_t k = 0; k < frames.size(); ++k) {
      auto& d = out.detections[k];
      d.tags = views[k].tags;
      std::size_t i = 0;
      for (auto& v : d.verdicts)
        if (v.kept && i < d.tags.size()) v.tag = d.tags[i++];
    }
  }
  out.calibration = CalibrateTurntable(layout, size.width, size.height, views, options);
  const auto t2 = std::chrono::steady_clock::now();
  out.detect_s = std::chrono::duration<double>(t1 - t0).count();
  out.solve_s = std::chrono::duration<double>(t2 - t1).count();
  return out;
}

}  // namespace ngarig::calib
