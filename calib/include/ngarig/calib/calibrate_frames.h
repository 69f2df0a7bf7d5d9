#pragma once
// The whole turntable calibration from frames: detect the tags in every frame, keep those of the layout,
// calibrate (calibrate.h). What `ngarig calibrate` and `ngarig run` call (through app/src/calibrate_stage.h).
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "ngarig/calib/calibrate.h"
#include "ngarig/calib/detect.h"

namespace ngarig::calib {

struct TurntableFrame {
  int index = 0;               // the view's index in the session
  double commanded_deg = 0;    // the turntable angle commanded for it
  bool background = false;     // a frame of the background pass (the empty turntable), same camera
  cv::Mat image;               // 8-bit, 1 or 3 channels
  // The frame was JPEG-compressed (an MJPG camera's frames, .jpg files; `ngarig calibrate` reads it from
  // the file): with CalibrationOptions::signed_edges_on_jpeg the refit pass counts its tags' edge gradient
  // with its sign (EdgeGradient::kSigned).
  bool jpeg = false;
};

struct FramesCalibration {
  TurntableCalibration calibration;
  std::vector<FrameTags> detections;  // per frame, after FilterForLayout (with its warnings)
  double detect_s = 0;                // wall time of the detection, seconds
  double solve_s = 0;                 // wall time of CalibrateTurntable, seconds (both passes)
  double first_pass_rms_px = 0;       // options.refit_with_camera: the first pass's RMS
};

// All frames must have the same size. Throws InputError (bad input, too few usable views).
FramesCalibration CalibrateTurntableFrames(const std::vector<TurntableFrame>& frames, const BoardLayout& layout,
                                           const DetectorOptions& detector = {}, const CalibrationOptions& options = {},
                                           double border_px = 3.0);

}  // namespace ngarig::calib
