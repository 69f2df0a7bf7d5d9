#pragma once
// sim::SimCamera: the simulated camera as a plain class. Each Capture() renders the rig with the turntable
// where it ACTUALLY is during the exposure (a callback, typically the sim drive's shaft angle), so a frame
// captured before the drive settled shows the table at the wrong angle, and a table still turning during
// the exposure is motion-blurred (the exposure is split into sub-frames rendered at their own angles and
// averaged in linear light before the sensor adds its noise). Deterministic: capture k uses seed + k.
// The acquisition adapter (sim_camera_adapter.h, issue #5) wraps the renderer for acq::Camera.
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include "ngarig/sim/render.h"

namespace ngarig::sim {

struct SimCameraOptions {
  double exposure_ms = 20.0;  // exposure time, 0..10000 ms
  int motion_subframes = 8;   // sub-frames over the exposure when the angle changes during it, 1..256
                              // (1: one render at the exposure's middle; no blur)
  uint64_t seed = 1;          // sensor noise seed of the first capture (capture k uses seed + k)
  bool object = true;         // false: the empty turntable (background frames)

  void Check() const;  // throws std::invalid_argument naming the field
};

class SimCamera {
 public:
  // The turntable's actual angle (degrees) `since_start` into the exposure (0 .. exposure_ms).
  using AngleAt = std::function<double(std::chrono::duration<double> since_start)>;
  // A callback without time: the angle is taken as constant over the exposure.
  static AngleAt Constant(std::function<double()> angle_now);

  SimCamera(std::shared_ptr<const Scene> scene, AngleAt angle_at, SimCameraOptions options = {});

  // Renders one 8-bit BGR frame. Throws std::invalid_argument if the callback returns a non-finite angle.
  cv::Mat Capture();

  struct CaptureInfo {
    int64_t sequence = -1;            // 0, 1, ... (-1 before the first capture)
    uint64_t seed = 0;                // the sensor noise seed used
    std::vector<double> angles_deg;   // the angle of each sub-frame rendered
    double mean_angle_deg = 0;        // their mean: the angle the frame "shows"
    bool blurred = false;             // more than one distinct angle was rendered
    cv::Mat coverage;                 // object coverage (CV_32FC1), averaged over the sub-frames
  };
  const CaptureInfo& last() const { return last_; }
  // Ground truth at the last capture's mean angle.
  ViewTruth LastTruth() const { return renderer_.Truth(last_.mean_angle_deg); }
  const Renderer& renderer() const { return renderer_; }
  const SimCameraOptions& options() const { return options_; }

 private:
  Renderer renderer_;
  AngleAt angle_at_;
  SimCameraOptions options_;
  int64_t sequence_ = 0;
  CaptureInfo last_;
};

}  // namespace ngarig::sim
