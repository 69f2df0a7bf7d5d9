#pragma once
// A V4L2 camera through cv::VideoCapture (CAP_V4L2): device path or index, resolution, MJPG/YUYV, manual
// exposure, gain and white balance locked where the device supports it. Each property is read back after
// it is set; one that does not stick is logged as a warning naming it and listed in Settings().warnings.
// Stale frames are flushed after every move (grab until a frame exposed after the settle time, or N grabs),
// using the V4L2 buffer timestamps (CLOCK_MONOTONIC, the clock of fw::SteadyClock).
#include <memory>
#include <optional>
#include <string>

#include "ngarig/acquisition/camera.h"
#include "ngarig/firmware_iface/clock.h"

namespace ngarig::acq {

struct V4l2CameraOptions {
  std::string device = "/dev/video0";  // a device path or an index ("0")
  int width_px = 1280;                 // requested frame width (16..8192)
  int height_px = 720;                 // requested frame height (16..8192)
  std::string fourcc = "MJPG";         // "MJPG" or "YUYV"
  std::optional<double> exposure;      // manual exposure, V4L2 units (100 us); unset: leave auto exposure on
  std::optional<double> gain;          // manual gain, device units; unset: leave as is
  std::optional<double> white_balance_k;  // manual white balance, kelvin (2000..10000); unset: auto
  int buffer_size = 1;                 // driver buffers requested (1..32); fewer means fewer stale frames
  bool require_locked = false;         // true: a setting that does not stick is an error, not a warning

  // Throws InputError naming the field.
  void Check() const;
  // The device as cv::VideoCapture takes it: an index for "0".."63", else the path.
  std::optional<int> Index() const;
};

class V4l2Camera final : public Camera {
 public:
  // `clock` stamps frames whose driver timestamp is missing; it must be a SteadyClock for Flush to compare
  // driver timestamps (CLOCK_MONOTONIC) with the settle time.
  V4l2Camera(V4l2CameraOptions options, const fw::Clock& clock);
  ~V4l2Camera() override;

  void Open() override;
  bool IsOpen() const override;
  void Flush(std::chrono::nanoseconds not_before, int max_grabs) override;
  Frame Capture() override;
  void Close() override;
  CameraSettings Settings() const override { return settings_; }

 private:
  struct Impl;
  V4l2CameraOptions options_;
  const fw::Clock& clock_;
  std::unique_ptr<Impl> impl_;
  CameraSettings settings_;
  int64_t sequence_ = 0;
};

}  // namespace ngarig::acq
