#include "ngarig/acquisition/turntable_stage.h"

#include <fmt/format.h>

#include "ngarig/firmware_iface/canopen_error.h"

namespace ngarig::acq {

TurntableStage::TurntableStage(fw::Turntable& turntable, std::string description)
    : turntable_(turntable), description_(std::move(description)) {}

std::string TurntableStage::Describe() const {
  if (!description_.empty()) return description_;
  return fmt::format("CiA 402 drive, node {}, {} counts per table turn", turntable_.options().node_id,
                     turntable_.options().CountsPerRev());
}

template <class F>
void TurntableStage::Watch(F f) {
  try {
    f();
  } catch (const fw::NodeRebootError&) {
    rebooted_ = true;
    throw;
  }
}

void TurntableStage::Connect() {
  Watch([&] { turntable_.Connect(); });
}

void TurntableStage::Home() {
  Watch([&] { turntable_.Home(); });
  rebooted_ = false;
}

void TurntableStage::MoveToDeg(double target_deg) {
  Watch([&] { turntable_.MoveToDeg(target_deg); });
}

bool TurntableStage::WaitSettled(std::chrono::nanoseconds timeout) {
  Watch([&] { turntable_.WaitSettled(timeout); });
  return true;
}

bool TurntableStage::PositionLost() { return rebooted_; }

}  // namespace ngarig::acq
