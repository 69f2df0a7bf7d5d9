#pragma once
// The contract's DriveFault as the sim drive's fault injection (for the in-process SimDrive and
// for `ngarig sim drive --faults FILE` over a vcan).
#include <chrono>

#include "ngarig/sim/sim_drive.h"
#include "turntable_contract.h"

namespace ngarig::test {

// `slow_sdo_latency` must exceed the turntable's SDO timeout (300 ms by default).
inline sim::SimDriveFaults SimFaultsFor(DriveFault f,
                                        std::chrono::milliseconds slow_sdo_latency = std::chrono::milliseconds(1000)) {
  using namespace std::chrono_literals;
  sim::SimDriveFaults x;
  switch (f) {
    case DriveFault::kNone: break;
    case DriveFault::kRefuseEnable: x.refuse_enable = sim::SimDriveFaults::RefuseEnable::kStaySwitchedOn; break;
    case DriveFault::kEnableFaults:
      x.refuse_enable = sim::SimDriveFaults::RefuseEnable::kFault;
      x.refuse_enable_error_code = 0x3220;  // DC link under-voltage
      break;
    case DriveFault::kFaultMidMove:
      x.fault_at_position_counts = 5120;  // 9 deg of 204800 counts per turn
      x.fault_error_code = 0x2310;        // continuous over-current
      break;
    case DriveFault::kFollowingError: x.overload_max_velocity_counts_s = 5000; break;  // ~8.8 deg/s
    case DriveFault::kStall: x.stall_at_position_counts = 5120; break;
    case DriveFault::kRebootMidMove: x.reboot_at_setpoint = 3; break;
    case DriveFault::kHeartbeatStops: x.heartbeat_stops_at = 2000ms; break;
    case DriveFault::kSlowSdo: x.sdo_latency = slow_sdo_latency; break;
    case DriveFault::kSdoSilentAfterSetpoint3: x.sdo_silent_after_setpoint = 3; break;
    case DriveFault::kSdoAbortPositionAfterSetpoint3:
      x.sdo_abort_index = 0x6064;
      x.sdo_abort_after_setpoint = 3;
      break;
  }
  return x;
}

}  // namespace ngarig::test
