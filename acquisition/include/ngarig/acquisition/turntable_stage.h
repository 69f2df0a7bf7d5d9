#pragma once
// The real turntable as a RotaryStage: an adapter over fw::Turntable (CiA 402 profile position over
// CANopen, on SocketCAN or the simulated drive on a virtual bus). The turntable blocks in its own loop
// (with its idle hook) and stops the motor on every error path itself; SIGINT/SIGTERM reach it through
// fw::StopOnSignal. Position loss: a reboot seen by the turntable (fw::NodeRebootError) since the last
// Home(). (Connect() forgets fw::Turntable's "homed" flag, so that flag cannot tell.) Across processes
// the scan controller compares the drive's position with the one the session recorded (last_drive_deg):
// a rebooted drive counts from 0 again.
#include <string>

#include "ngarig/acquisition/rotary_stage.h"
#include "ngarig/firmware_iface/turntable.h"

namespace ngarig::acq {

class TurntableStage final : public RotaryStage {
 public:
  // `turntable` must outlive the stage; `description` is written to session.json (rig.drive).
  explicit TurntableStage(fw::Turntable& turntable, std::string description = {});

  std::string Describe() const override;
  void Connect() override;
  void Home() override;
  void MoveToDeg(double target_deg) override;
  // Blocks in fw::Turntable::WaitSettled(timeout); a timeout throws there (fw::MotionTimeoutError).
  bool WaitSettled(std::chrono::nanoseconds timeout) override;
  void Stop() noexcept override { turntable_.Stop(); }
  double PositionDeg() override { return turntable_.PositionDeg(); }
  bool PositionLost() override;

  fw::Turntable& turntable() { return turntable_; }

 private:
  template <class F>
  void Watch(F f);
  fw::Turntable& turntable_;
  std::string description_;
  bool rebooted_ = false;
};

}  // namespace ngarig::acq
