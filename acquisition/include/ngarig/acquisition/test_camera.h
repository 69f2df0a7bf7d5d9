#pragma once
// A deterministic camera for tests, with fault injection by configuration. It draws a textured "turntable"
// seen from the side with coloured markers placed by the scene angle (a callback: the stage's actual
// position at capture time), so the frame of a view depends only on where the turntable really is.
// Frames are bit-identical for identical angles (rounded to 0.001 deg).
#include <functional>
#include <string>
#include <vector>

#include "ngarig/acquisition/camera.h"
#include "ngarig/firmware_iface/clock.h"

namespace ngarig::acq {

struct CameraFault {
  enum class Kind { kBlack, kSaturated, kFrozen, kBlurred, kWrongSize, kUnplugged };
  Kind kind = Kind::kBlack;
  int at_view = 0;   // the (object-pass) view index where it starts
  int count = 1;     // captures affected at that view (-1: every capture from there on; kUnplugged: always -1)
  // Text form: "black@5", "frozen@3x2" (2 captures), "blurred@4x-1", "unplugged@7".
  static CameraFault Parse(const std::string& text);  // throws InputError
};
const char* CameraFaultName(CameraFault::Kind k);

struct TestCameraOptions {
  int width_px = 320;     // frame width (16..8192)
  int height_px = 240;    // frame height (16..8192)
  uint32_t texture_seed = 1;  // the plate's texture
  std::vector<CameraFault> faults;
  bool fail_open = false;     // Open() fails as with a missing device
  bool object_present = true; // the object stands on the plate (see SetObjectPresent)
  void Check() const;
};

class TestCamera final : public Camera {
 public:
  // `scene_angle_deg` returns the turntable's actual angle at capture time; `clock` stamps frames.
  TestCamera(TestCameraOptions options, std::function<double()> scene_angle_deg, const fw::Clock& clock);

  void Open() override;
  bool IsOpen() const override { return open_; }
  void BeginView(const ViewContext& view) override;
  void Flush(std::chrono::nanoseconds not_before, int max_grabs) override;
  Frame Capture() override;
  void Close() override { open_ = false; }
  CameraSettings Settings() const override;

  // The frame the camera shows at `angle_deg` with no fault (what a good capture returns).
  cv::Mat Render(double angle_deg) const;
  int captures() const { return captures_; }
  int flushes() const { return flushes_; }
  // Puts an object on the plate (a grey block in the middle) or takes it away (the background pass).
  void SetObjectPresent(bool present) { object_present_ = present; }
  // Plugs an unplugged camera back in (the faults stay configured but are not re-armed).
  void Replug() { unplugged_ = false; faults_.clear(); }

 private:
  TestCameraOptions options_;
  std::vector<CameraFault> faults_;
  std::function<double()> angle_;
  const fw::Clock& clock_;
  cv::Mat texture_;
  cv::Mat last_;
  ViewContext view_{};
  bool in_object_view_ = false;
  int captures_at_view_ = 0;
  int captures_ = 0;
  int flushes_ = 0;
  bool open_ = false;
  bool unplugged_ = false;
  bool object_present_ = true;
};

}  // namespace ngarig::acq
