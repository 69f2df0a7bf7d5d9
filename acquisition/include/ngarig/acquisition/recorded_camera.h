#pragma once
// Replays a recorded session's frames by view index (the CI path, and re-running later stages on the same
// data): BeginView picks the view, Capture returns its image bit for bit (8-bit BGR files are returned as
// stored; gray files are expanded to BGR, alpha is dropped).
#include <filesystem>
#include <optional>

#include "ngarig/acquisition/camera.h"
#include "ngarig/acquisition/session.h"
#include "ngarig/firmware_iface/clock.h"

namespace ngarig::acq {

class RecordedCamera final : public Camera {
 public:
  RecordedCamera(std::filesystem::path session_dir, const fw::Clock& clock);

  // Loads the session strictly (InputError on a malformed one).
  void Open() override;
  bool IsOpen() const override { return session_.has_value(); }
  void BeginView(const ViewContext& view) override { view_ = view; }
  // Throws CameraError when the session has no good view for the announced pass and index.
  Frame Capture() override;
  void Close() override { session_.reset(); }
  CameraSettings Settings() const override { return settings_; }

  const Session& session() const { return *session_; }

 private:
  std::filesystem::path dir_;
  const fw::Clock& clock_;
  std::optional<Session> session_;
  CameraSettings settings_;
  ViewContext view_{};
  int64_t sequence_ = 0;
};

}  // namespace ngarig::acq
