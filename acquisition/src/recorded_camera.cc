#include "ngarig/acquisition/recorded_camera.h"

#include <fmt/format.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "ngarig/acquisition/errors.h"
#include "ngarig/util/image_read.h"

namespace ngarig::acq {

RecordedCamera::RecordedCamera(std::filesystem::path session_dir, const fw::Clock& clock)
    : dir_(std::move(session_dir)), clock_(clock) {}

void RecordedCamera::Open() {
  session_ = LoadSession(dir_);
  settings_ = session_->camera;
  settings_.backend = "recorded";
  settings_.device = dir_.string();
}

Frame RecordedCamera::Capture() {
  if (!session_) throw CameraError("recorded camera " + dir_.string() + " is not open", "call Open() first");
  const ViewRecord* v = session_->Find(view_.pass, view_.index);
  if (!v || v->status != ViewStatus::kOk)
    throw CameraError(fmt::format("recorded session {} has no good {} view {}", dir_.string(), PassName(view_.pass),
                                  view_.index),
                      "replay a complete session, or scan with as many steps as it has");
  const auto path = ConfinedPath(dir_, v->file, "file");
  const cv::Mat m = util::ReadImage(path.string(), cv::IMREAD_UNCHANGED);
  if (m.empty()) throw CameraError(fmt::format("recorded frame {} cannot be read", path.string()), "check the file");
  if (m.depth() != CV_8U)
    throw CameraError(fmt::format("recorded frame {} is not 8-bit", path.string()), "convert it to 8-bit PNG");
  Frame f;
  if (m.channels() == 1)
    cv::cvtColor(m, f.image, cv::COLOR_GRAY2BGR);
  else if (m.channels() == 4)
    cv::cvtColor(m, f.image, cv::COLOR_BGRA2BGR);
  else
    f.image = m;
  f.timestamp = clock_.Now();
  f.sequence = sequence_++;
  f.settings = settings_;
  return f;
}

}  // namespace ngarig::acq
