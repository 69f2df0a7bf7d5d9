#pragma once
// The turntable as the scan controller sees it. Implementations: the adapter over fw::Turntable
// (turntable_stage.h, CiA 402 over CAN, real or simulated drive) and the test double FakeStage
// (tests/doubles/include/ngarig/acquisition/fake_stage.h, in-process,
// with fault injection) for unit tests. Angles in degrees, absolute in the drive's frame.
#include <chrono>
#include <functional>
#include <string>

namespace ngarig::acq {

// How waits pass time: real sleep at the edge, ManualClock::Advance in tests (instant).
using Sleeper = std::function<void(std::chrono::nanoseconds)>;

class RotaryStage {
 public:
  virtual ~RotaryStage() = default;
  RotaryStage() = default;
  RotaryStage(const RotaryStage&) = delete;
  RotaryStage& operator=(const RotaryStage&) = delete;

  virtual std::string Describe() const = 0;
  // Brings the drive up (for a CAN drive: NMT start, enable operation). Throws fw::HardwareError.
  virtual void Connect() = 0;
  // Runs the homing procedure; afterwards the position is 0 at home and PositionLost() is false.
  virtual void Home() = 0;
  // Starts an absolute move to `target_deg`; returns once the drive accepted it. Throws fw::HardwareError.
  virtual void MoveToDeg(double target_deg) = 0;
  // Waits up to `timeout` for "target reached"; true when reached, false when the time ran out first.
  // Throws fw::HardwareError on a drive fault, a lost heartbeat or a lost position.
  virtual bool WaitSettled(std::chrono::nanoseconds timeout) = 0;
  // Quick stop (never throws; safe to call on any path, also when not connected).
  virtual void Stop() noexcept = 0;
  // The position the drive reports, degrees.
  virtual double PositionDeg() = 0;
  // True when the drive lost its position (rebooted, never homed since power-up): re-home before use.
  virtual bool PositionLost() = 0;
};

}  // namespace ngarig::acq
