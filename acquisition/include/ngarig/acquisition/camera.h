#pragma once
// The camera of a scan: open, capture one 8-bit BGR frame with its timestamp and settings, close.
// Backends: V4L2 through cv::VideoCapture (v4l2_camera.h), a recorded session's frames (recorded_camera.h),
// a test camera with fault injection (test_camera.h), and the simulated camera (sim/sim_camera_adapter.h).
#include <chrono>
#include <cstdint>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

namespace ngarig::acq {

// Which pass of a scan a view belongs to: the empty turntable (background) or the object.
enum class Pass { kBackground, kObject };
const char* PassName(Pass p);  // "background", "object"

// The settings a camera runs with, as read back from the device where it can tell.
struct CameraSettings {
  std::string backend;   // "v4l2", "recorded", "sim", "test", "external"
  std::string device;    // "/dev/video0", a session folder, "sim", ...
  int width_px = 0;
  int height_px = 0;
  std::string fourcc;                     // "MJPG", "YUYV" (V4L2 only)
  std::optional<double> fps;              // frames per second reported by the device
  std::optional<double> exposure;         // device units (V4L2 exposure_absolute: 100 us)
  std::optional<double> gain;             // device units
  std::optional<double> white_balance_k;  // colour temperature, kelvin
  bool exposure_locked = false;           // manual exposure took effect
  bool white_balance_locked = false;      // manual white balance took effect
  std::vector<std::string> warnings;      // properties that did not stick, and other caveats
};

// One captured frame.
struct Frame {
  cv::Mat image;                       // 8-bit BGR (CV_8UC3)
  std::chrono::nanoseconds timestamp;  // when it was exposed, on the scan's clock (fw::Clock)
  int64_t sequence = 0;                // the camera's frame counter
  CameraSettings settings;
};

// What the scan is about to capture (recorded cameras pick their frame by it; others may ignore it).
struct ViewContext {
  Pass pass = Pass::kObject;
  int index = 0;
  double commanded_deg = 0;
};

class Camera {
 public:
  virtual ~Camera() = default;
  Camera() = default;
  Camera(const Camera&) = delete;
  Camera& operator=(const Camera&) = delete;

  // Opens the device and applies the settings; throws CameraError naming the device and what to check.
  virtual void Open() = 0;
  virtual bool IsOpen() const = 0;
  // Announces the next view (before Flush and Capture).
  virtual void BeginView(const ViewContext& /*view*/) {}
  // Drops stale frames after a move: grabs until a frame exposed at or after `not_before` (on the scan's
  // clock) arrives, or `max_grabs` frames were dropped. Backends without a buffer do nothing.
  virtual void Flush(std::chrono::nanoseconds /*not_before*/, int /*max_grabs*/) {}
  // Captures one frame; throws CameraError when the device fails or is gone.
  virtual Frame Capture() = 0;
  virtual void Close() = 0;
  virtual CameraSettings Settings() const = 0;
};

}  // namespace ngarig::acq
