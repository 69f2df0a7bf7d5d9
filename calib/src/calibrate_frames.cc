// Detection over the frames + CalibrateTurntable.
#include "ngarig/calib/calibrate_frames.h"

#include <spdlog/spdlog.h>

#include <chrono>

namespace ngarig::calib {

FramesCalibration CalibrateTurntableFrames(const std::vector<TurntableFrame>& frames, const BoardLayout& layout,
                                           const DetectorOptions& detector, const CalibrationOptions& options,
                                           double border_px) {
  options.Check();
  if (frames.empty()) throw InputError("calibration: no frames");
  const cv::Size size = frames[0].image.size();
  FramesCalibration out;
  const auto t0 = std::chrono::steady_clock::now();
  const TagDetector det(detector);
  std::vector<TurntableView> views;
  for (const auto& f : frames) {
    if (f.image.size() != size)
      throw InputError("calibration: frame " + std::to_string(f.index) + " is " + std::to_string(f.image.cols) + "x" +
                       std::to_string(f.image.rows) + ", the first is " + std::to_string(size.width) + "x" +
                       std::to_string(size.height));
    FrameTags ft = FilterForLayout(det.Detect(f.image), layout, size.width, size.height, border_px);
    for (const auto& w : ft.warnings) spdlog::warn("calibrate: view {}: {}", f.index, w);
    views.push_back({f.index, f.commanded_deg, f.background, ft.tags});
    out.detections.push_back(std::move(ft));
  }
  const auto t1 = std::chrono::steady_clock::now();
  out.calibration = CalibrateTurntable(layout, size.width, size.height, views, options);
  const auto t2 = std::chrono::steady_clock::now();
  out.detect_s = std::chrono::duration<double>(t1 - t0).count();
  out.solve_s = std::chrono::duration<double>(t2 - t1).count();
  return out;
}

}  // namespace ngarig::calib
