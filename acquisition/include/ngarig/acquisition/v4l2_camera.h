#pragma once
// A V4L2 camera on the kernel's interface (memory-mapped streaming I/O): device path or index, resolution,
// the pixel format asked for (MJPG/YUYV) or else the best the device offers (MJPG, YUYV, UYVY, BGR3, RGB3,
// GREY), manual exposure, gain and white balance locked where the device supports it. Each property is
// read back after it is set; one that does not stick is logged as a warning naming it and listed in
// Settings().warnings. Stale frames are flushed after every move (grab until a frame exposed after the
// settle time, or N grabs), using the V4L2 buffer timestamps (CLOCK_MONOTONIC, the clock of
// fw::SteadyClock). A buffer the driver flags V4L2_BUF_FLAG_ERROR is a CameraError (the scan stops,
// exit 3, and resumes) unless flagged_frames_tolerated allows dropping it and taking the next; a
// frame that does not decode is dropped and replaced (more than 3 in a row: CameraError); a failing
// ioctl, a vanished device (ENODEV), a streaming error (EIO) or no frame within frame_timeout_ms is a
// CameraError naming the device, the call and the fault.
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
  int frame_timeout_ms = 2000;         // longest wait for one frame (50..60000 ms) before the camera counts as stalled
  int flagged_frames_tolerated = 0;    // buffers flagged V4L2_BUF_FLAG_ERROR in a row dropped with a warning (0..100);
                                       // one more is an error. 0: the first one stops the scan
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
  bool fresh_ = false;  // Flush dequeued a frame new enough: Capture takes it
};

}  // namespace ngarig::acq
