#include "ngarig/sim/sim_camera_adapter.h"

#include "ngarig/acquisition/errors.h"

namespace ngarig::sim {

SimCameraAdapter::SimCameraAdapter(std::shared_ptr<const Scene> scene, std::function<double()> actual_deg,
                                   const fw::Clock& clock, SimCameraOptions options)
    : scene_(std::move(scene)), actual_deg_(std::move(actual_deg)), clock_(clock), options_(options) {
  if (!scene_) throw acq::InputError("sim camera: a scene is required");
  if (!actual_deg_) throw acq::InputError("sim camera: the actual-angle callback is required");
  try {
    options_.Check();
  } catch (const std::invalid_argument& e) {
    throw acq::InputError(e.what());
  }
}

void SimCameraAdapter::BeginView(const acq::ViewContext& view) {
  view_ = view;
  attempt_ = 0;
}

uint64_t SimCameraAdapter::SeedFor(const acq::ViewContext& view, int attempt) const {
  return scene_->rig().seed + static_cast<uint64_t>(view.index) +
         (view.pass == acq::Pass::kBackground ? 100000u : 0u) + 1000003ull * static_cast<uint64_t>(attempt);
}

acq::Frame SimCameraAdapter::Capture() {
  if (!open_) throw acq::CameraError("the simulated camera is not open", "call Open() first");
  SimCameraOptions o = options_;
  o.seed = SeedFor(view_, attempt_++);
  // A SimCamera per capture: its first capture uses exactly o.seed.
  last_ = std::make_unique<SimCamera>(scene_, SimCamera::Constant(actual_deg_), o);
  acq::Frame f;
  f.image = last_->Capture();
  f.timestamp = clock_.Now();
  f.sequence = sequence_++;
  f.settings = Settings();
  return f;
}

std::optional<double> SimCameraAdapter::last_angle_deg() const {
  if (!last_) return std::nullopt;
  return last_->last().mean_angle_deg;
}

ViewTruth SimCameraAdapter::LastTruth() const {
  if (!last_) throw acq::InputError("sim camera: no frame captured yet");
  return last_->LastTruth();
}

acq::CameraSettings SimCameraAdapter::Settings() const {
  const RigConfig& rig = scene_->rig();
  acq::CameraSettings s;
  s.backend = "sim";
  s.device = "sim";
  s.width_px = rig.camera.width_px;
  s.height_px = rig.camera.height_px;
  s.exposure = rig.sensor.exposure;
  s.exposure_locked = true;
  s.white_balance_locked = true;
  return s;
}

}  // namespace ngarig::sim
