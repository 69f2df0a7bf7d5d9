#pragma once
// The simulated camera (sim::SimCamera, render_camera.h) as an acq::Camera: every capture renders the rig
// with the turntable at the sim drive's ACTUAL angle at capture time (a callback: the drive's shaft
// angle, its ground truth), so a frame taken before the table settled shows it where it really is.
// Deterministic per view: the sensor noise seed depends on the pass, the view and the attempt only
// (view k: rig seed + k, background + 100000, each retry at the same view + 1000003), the scheme of
// `ngarig sim render` sessions — so a resumed scan reproduces an uninterrupted one byte for byte.
#include <functional>
#include <memory>
#include <optional>

#include "ngarig/acquisition/camera.h"
#include "ngarig/firmware_iface/clock.h"
#include "ngarig/sim/render.h"
#include "ngarig/sim/render_camera.h"

namespace ngarig::sim {

class SimCameraAdapter final : public acq::Camera {
 public:
  // `actual_deg`: the turntable's physical angle now (SimDrive::ShaftDeg, SimDriveRunner's snapshot);
  // `clock` stamps the frames. `options.seed` is ignored (the seed comes from the scene's rig and the
  // view); `options.object` is the initial SetObjectPresent.
  SimCameraAdapter(std::shared_ptr<const Scene> scene, std::function<double()> actual_deg, const fw::Clock& clock,
                   SimCameraOptions options = {});

  void Open() override { open_ = true; }
  bool IsOpen() const override { return open_; }
  void BeginView(const acq::ViewContext& view) override;
  acq::Frame Capture() override;
  void Close() override { open_ = false; }
  acq::CameraSettings Settings() const override;

  // With no object the empty turntable is rendered (the background pass); the CLI places it between passes.
  void SetObjectPresent(bool present) { options_.object = present; }
  bool object_present() const { return options_.object; }
  // The angle the last frame shows, and its ground truth (pose, board corners).
  std::optional<double> last_angle_deg() const;
  ViewTruth LastTruth() const;
  // The seed capture `attempt` of `view` uses.
  uint64_t SeedFor(const acq::ViewContext& view, int attempt) const;

 private:
  std::shared_ptr<const Scene> scene_;
  std::function<double()> actual_deg_;
  const fw::Clock& clock_;
  SimCameraOptions options_;
  acq::ViewContext view_{};
  int attempt_ = 0;
  int64_t sequence_ = 0;
  bool open_ = false;
  std::unique_ptr<SimCamera> last_;  // the camera of the last capture (its info and truth)
};

}  // namespace ngarig::sim
