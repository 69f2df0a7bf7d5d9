#pragma once
// An in-process turntable for unit tests: a trapezoidal motion profile on an injected clock, with fault
// injection by configuration (a drive fault at move k, a hang, a reboot that loses the position).
#include <optional>

#include "ngarig/acquisition/rotary_stage.h"
#include "ngarig/firmware_iface/clock.h"

namespace ngarig::acq {

struct FakeStageOptions {
  double max_speed_deg_s = 60.0;   // cruise speed, deg/s (> 0)
  double accel_deg_s2 = 240.0;     // acceleration and deceleration, deg/s^2 (> 0)
  double home_time_s = 1.5;        // time a homing run takes, seconds (>= 0)
  double start_deg = 0.0;          // the position at construction, degrees
  bool position_lost = false;      // starts as after a reboot: PositionLost() until Home()
  int fault_at_move = -1;          // the n-th MoveToDeg (0-based) faults half way (WaitSettled throws)
  int reject_at_move = -1;         // the n-th MoveToDeg is refused at once (MoveToDeg throws)
  int hang_at_move = -1;           // the n-th move never reaches its target
  int reboot_at_move = -1;         // the drive reboots during the n-th move: WaitSettled throws, position lost
  bool fail_connect = false;       // Connect() throws (drive not on the bus)
  void Check() const;              // throws InputError
};

class FakeStage final : public RotaryStage {
 public:
  FakeStage(FakeStageOptions options, const fw::Clock& clock, Sleeper sleep);

  std::string Describe() const override { return "fake stage"; }
  void Connect() override;
  void Home() override;
  void MoveToDeg(double target_deg) override;
  bool WaitSettled(std::chrono::nanoseconds timeout) override;
  void Stop() noexcept override;
  double PositionDeg() override;
  bool PositionLost() override { return lost_; }

  int moves() const { return moves_; }
  int stops() const { return stops_; }
  int homings() const { return homings_; }
  bool moving();
  // Total time spent in motion (commanded moves and homing), on the clock.
  std::chrono::nanoseconds motion_time() const { return motion_time_; }

 private:
  double ProfileAt(std::chrono::nanoseconds t) const;
  std::chrono::nanoseconds MoveDuration(double distance_deg) const;

  FakeStageOptions options_;
  const fw::Clock& clock_;
  Sleeper sleep_;
  double from_deg_ = 0;
  double target_deg_ = 0;
  std::chrono::nanoseconds start_{0};
  std::chrono::nanoseconds duration_{0};
  bool connected_ = false;
  bool lost_ = false;
  bool stopped_ = false;
  double stopped_at_deg_ = 0;
  bool faulted_ = false;
  int moves_ = 0;
  int stops_ = 0;
  int homings_ = 0;
  int current_move_ = -1;
  std::chrono::nanoseconds motion_time_{0};
};

}  // namespace ngarig::acq
