// Detection over the frames + CalibrateTurntable.
#include "ngarig/calib/calibrate_frames.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <Eigen/Geometry>
#include <map>
#include <set>
#include <opencv2/imgproc.hpp>
#include <thread>
#include <vector>
#include <tbb/enumerable_thread_specific.h>
#include <memory>
#include "ngarig/util/parallel.h"

namespace ngarig::calib {
namespace {

// f(k) for every frame k on TBB, at most `workers` at once (each writes frame k's results only: the outcome
// does not depend on the worker count).
template <typename F>
void ForFrames(std::size_t count, std::size_t workers, F f) {
  util::ParallelFor(static_cast<int>(workers), static_cast<int>(count), [&](int k) { f(static_cast<std::size_t>(k)); });
}

// Tags whose surroundings are clipped (over-exposed: white at the sensor's limit) have biased edges:
// rejected when more than `max_fraction` of the pixels in their box (enlarged by a quarter) are >= 250.
void RejectClippedTags(const cv::Mat& image, FrameTags& ft, double max_fraction) {
  cv::Mat g;
  if (image.channels() == 3) cv::cvtColor(image, g, cv::COLOR_BGR2GRAY);
  else g = image;
  int rejected = 0;
  for (auto& v : ft.verdicts) {
    if (!v.kept) continue;
    Eigen::AlignedBox2d box;
    for (const auto& c : v.tag.corners_px) box.extend(c);
    const Eigen::Vector2d grow = 0.125 * box.sizes();
    const cv::Rect r = cv::Rect(cv::Point(static_cast<int>(box.min().x() - grow.x()), static_cast<int>(box.min().y() - grow.y())),
                                cv::Point(static_cast<int>(box.max().x() + grow.x()) + 1, static_cast<int>(box.max().y() + grow.y()) + 1)) &
                       cv::Rect(0, 0, g.cols, g.rows);
    if (r.area() <= 0) continue;
    const double f = static_cast<double>(cv::countNonZero(g(r) >= 250)) / r.area();
    if (f <= max_fraction) continue;
    v.kept = false;
    v.reason = fmt::format("over-exposed: {:.0f} % of the pixels around it are saturated (max_saturated_tag_fraction {}): "
                           "clipped edges bias its corners",
                           100 * f, max_fraction);
    ++rejected;
  }
  if (rejected == 0) return;
  ft.tags.clear();
  for (const auto& v : ft.verdicts)
    if (v.kept) ft.tags.push_back(v.tag);
  ft.warnings.push_back(fmt::format("{} tag(s) dropped: over-exposed (saturated around them)", rejected));
}

}  // namespace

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
  {
    tbb::enumerable_thread_specific<std::unique_ptr<TagDetector>> detectors;  // one per worker thread
    ForFrames(frames.size(), workers, [&](std::size_t k) {
      auto& det = detectors.local();
      if (!det) det = std::make_unique<TagDetector>(detector);
      found[k] = FilterForLayout(det->Detect(frames[k].image), layout, size.width, size.height, border_px);
      RejectClippedTags(frames[k].image, found[k], options.max_saturated_tag_fraction);
    });
  }
  // Frame quality, against the sequence (a sweep's frames are alike): over-exposure (saturated pixels) and
  // blur (the mean gradient magnitude against the median frame's). A warning names the view; its tags
  // still count when the detector and the calibration's checks accept them.
  std::vector<std::string> quality;  // "view 3: ...", added to the calibration's warnings
  {
    std::vector<double> sharp(frames.size(), 0), sat(frames.size(), 0);
    ForFrames(frames.size(), workers, [&](std::size_t k) {
      cv::Mat g;
      if (frames[k].image.channels() == 3) cv::cvtColor(frames[k].image, g, cv::COLOR_BGR2GRAY);
      else g = frames[k].image;
      cv::Mat gx, gy, mag;
      cv::Sobel(g, gx, CV_32F, 1, 0);
      cv::Sobel(g, gy, CV_32F, 0, 1);
      cv::magnitude(gx, gy, mag);
      // the strongest gradients (the top 2 %: the tags' edges where there are tags) say how sharp it is
      cv::Mat flat = mag.reshape(1, 1).clone();
      const int n = flat.cols;
      std::nth_element(flat.ptr<float>(), flat.ptr<float>() + static_cast<long>(n * 0.98), flat.ptr<float>() + n);
      sharp[k] = flat.at<float>(static_cast<int>(n * 0.98));
      sat[k] = static_cast<double>(cv::countNonZero(g >= 250)) / static_cast<double>(g.total());
    });
    std::vector<double> sorted = sharp;
    std::nth_element(sorted.begin(), sorted.begin() + static_cast<long>(sorted.size() / 2), sorted.end());
    const double median = sorted[sorted.size() / 2];
    for (std::size_t k = 0; k < frames.size(); ++k) {
      const std::string name = fmt::format("{}view {}", frames[k].background ? "background " : "", frames[k].index);
      std::vector<std::string> w;
      if (sat[k] > options.warn_saturated_fraction)
        w.push_back(fmt::format("{:.0f} % of the pixels are saturated: over-exposed? (warn_saturated_fraction {})",
                                100 * sat[k], options.warn_saturated_fraction));
      if (median > 0 && sharp[k] < options.warn_sharpness_fraction * median)
        w.push_back(fmt::format("looks blurred: its steepest edges are {:.0f} % as steep as the median frame's "
                                "(warn_sharpness_fraction {})",
                                100 * sharp[k] / median, options.warn_sharpness_fraction));
      for (const auto& m : w) {
        found[k].warnings.push_back(m);
        quality.push_back(name + ": " + m);
      }
    }
  }
  // Covered boards: with a background pass (the empty turntable at the same angles), the tags its view k
  // shows that object view k does not were hidden by the object (or the object frame is damaged). A
  // warning names them when they are at least a fifth of the background view's tags (2 at least): the
  // object hiding a tag or two is normal.
  {
    std::map<int, std::size_t> bg_at;  // index -> frame
    for (std::size_t k = 0; k < frames.size(); ++k)
      if (frames[k].background) bg_at[frames[k].index] = k;
    for (std::size_t k = 0; k < frames.size(); ++k) {
      if (frames[k].background) continue;
      const auto it = bg_at.find(frames[k].index);
      if (it == bg_at.end()) continue;
      std::set<int> here;
      for (const auto& t : found[k].tags) here.insert(t.id);
      std::vector<int> missing;
      for (const auto& t : found[it->second].tags)
        if (!here.count(t.id)) missing.push_back(t.id);
      const std::size_t seen = found[it->second].tags.size();
      if (missing.size() < 2 || 5 * missing.size() < seen) continue;
      std::string list;
      for (int id : missing) list += (list.empty() ? "" : ", ") + std::to_string(id);
      const std::string m = fmt::format("{} of the {} tags the background pass sees at this angle are missing ({}): "
                                        "covered by the object, or the frame too dark, bright or blurred to decode?",
                                        missing.size(), seen, list);
      found[k].warnings.push_back(m);
      quality.push_back(fmt::format("view {}: {}", frames[k].index, m));
    }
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
    ForFrames(frames.size(), workers, [&](std::size_t k) {
      const cv::Mat lin = detector.image == DetectImage::kRaw ? cv::Mat() : LinearisedGray(frames[k].image);
      cv::Mat gray;
      if (detector.image == DetectImage::kRaw) {
        if (frames[k].image.channels() == 3) cv::cvtColor(frames[k].image, gray, cv::COLOR_BGR2GRAY);
        else gray = frames[k].image;
      }
      for (auto& t : views[k].tags) {
        auto c = t.corners_px;
        if (RefineQuadEdges(detector.image == DetectImage::kRaw ? gray : lin, c, std::clamp(0.05 * t.MinEdgePx(), 1.0, 2.0),
                            &c1.camera,
                            frames[k].jpeg && options.signed_edges_on_jpeg ? EdgeGradient::kSigned : EdgeGradient::kRising)) {
          t.corners_px = c;
          t.edges_refitted = true;
        }
      }
    });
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
  // A view whose tags were all found and then rejected (over-exposed, on no board, at the border) says so,
  // not "no board tag found".
  for (std::size_t k = 0; k < frames.size() && k < out.calibration.views.size(); ++k) {
    auto& r = out.calibration.views[k];
    const auto& verdicts = out.detections[k].verdicts;
    if (r.excluded != "no board tag found" || verdicts.empty()) continue;
    std::map<std::string, int> why;
    for (const auto& v : verdicts)
      if (!v.kept) ++why[v.reason.substr(0, v.reason.find(':'))];
    std::string list;
    for (const auto& [w, n] : why) list += fmt::format("{}{} {}", list.empty() ? "" : ", ", n, w);
    const std::string name = fmt::format("{}view {}", r.background ? "background " : "", r.index);
    const std::string before = name + " excluded: " + r.excluded;
    r.excluded = fmt::format("no usable board tag: {} found, all rejected ({})", verdicts.size(), list);
    spdlog::warn("calibrate: {} excluded: {}", name, r.excluded);
    for (auto& w : out.calibration.warnings)
      if (w == before) w = name + " excluded: " + r.excluded;
  }
  out.calibration.warnings.insert(out.calibration.warnings.begin(), quality.begin(), quality.end());
  const auto t2 = std::chrono::steady_clock::now();
  out.detect_s = std::chrono::duration<double>(t1 - t0).count();
  out.solve_s = std::chrono::duration<double>(t2 - t1).count();
  return out;
}

}  // namespace ngarig::calib
