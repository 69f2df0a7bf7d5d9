#pragma once
// The contract of fw::Turntable against a CiA 402 drive, as one value-parameterized suite.
// A backend's test file includes this header and instantiates the suite with a factory that
// makes a rig (a bus to the drive, a clock, an idle hook) with a given injected fault:
//
//   INSTANTIATE_TEST_SUITE_P(SimDrive, TurntableContract, ::testing::Values(MyBackend()),
//                            ngarig::test::TurntableBackendName);
//
// Instantiated for the in-process sim::SimDrive on a VirtualBus with a ManualClock (idle =
// advance 1 ms and pump the drive: deterministic and instant; tests/firmware_iface/
// turntable_sim_test.cc). The same suite runs over a vcan against `ngarig sim drive --can
// vcan0` as a separate process: that backend uses a SocketCanBus, SteadyClock and the default
// idle (an empty function), passes faults to the process (e.g. as SimDriveFaults JSON), and
// returns no ground truth (the checks that need it are skipped).
//
// Every test checks that the turntable ends in a defined state with a clear typed error, never
// hangs (every wait is bounded by the options' timeouts, in the rig's clock), and leaves the
// motor halted.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <functional>
#include <memory>
#include <optional>
#include <ostream>
#include <string>

#include "ngarig/firmware_iface/canopen_error.h"
#include "ngarig/firmware_iface/cia402.h"
#include "ngarig/firmware_iface/turntable.h"

namespace ngarig::test {

// Faults a backend may inject (a backend that cannot returns nullptr from make: skipped).
enum class DriveFault {
  kNone,
  kRefuseEnable,      // "Enable operation" ignored: the drive stays in Switched on
  kEnableFaults,      // "Enable operation" sends an EMCY and faults, on every attempt
  kFaultMidMove,      // fault (EMCY 0x2310) while the table crosses 9 deg during the first move
  kFollowingError,    // overloaded motor: a fast move lags and ends in a following error
  kStall,             // the shaft stops dead at 9 deg during the first move
  kRebootMidMove,     // the drive reboots when the 3rd set-point is accepted
  kHeartbeatStops,    // the heartbeat producer stops for good 2 s after power-on
  kSlowSdo,           // every SDO response comes 1 s after its request (> the 300 ms timeout)
};

inline const char* ToString(DriveFault f) {
  switch (f) {
    case DriveFault::kNone: return "none";
    case DriveFault::kRefuseEnable: return "refuse_enable";
    case DriveFault::kEnableFaults: return "enable_faults";
    case DriveFault::kFaultMidMove: return "fault_mid_move";
    case DriveFault::kFollowingError: return "following_error";
    case DriveFault::kStall: return "stall";
    case DriveFault::kRebootMidMove: return "reboot_mid_move";
    case DriveFault::kHeartbeatStops: return "heartbeat_stops";
    case DriveFault::kSlowSdo: return "slow_sdo";
  }
  return "?";
}

// What the turntable talks to.
class TurntableRig {
 public:
  virtual ~TurntableRig() = default;
  virtual fw::CanBus& bus() = 0;
  virtual const fw::Clock& clock() = 0;
  // The Turntable's idle hook; an empty function = the Turntable's default (real time).
  virtual std::function<void()> idle() = 0;
  // Lets time pass outside any Turntable call (pumps the drive, or sleeps in real time).
  virtual void Advance(std::chrono::milliseconds d) = 0;
  // Ground truth, when the backend can see the drive (nullopt otherwise).
  virtual std::optional<double> TruePositionCounts() { return std::nullopt; }
  // The power stage is off (not Operation enabled / Quick stop active / Fault reaction active)
  // and the shaft stands still.
  virtual std::optional<bool> MotorHalted() { return std::nullopt; }
};

struct TurntableBackend {
  std::string name;  // the instantiation's test-name suffix
  // Empty when the backend can run here; otherwise why not (the test is skipped with it).
  std::function<std::string()> unavailable = [] { return std::string(); };
  // A rig with the drive powered and the fault armed; nullptr when the backend cannot inject it.
  std::function<std::unique_ptr<TurntableRig>(DriveFault)> make;
  // The turntable options for this backend (node id, counts per rev matching the drive).
  fw::TurntableOptions options;
};

// gtest prints a parameter with this (instead of its bytes).
inline void PrintTo(const TurntableBackend& b, std::ostream* os) { *os << b.name; }

inline std::string TurntableBackendName(const ::testing::TestParamInfo<TurntableBackend>& info) {
  return info.param.name;
}

class TurntableContract : public ::testing::TestWithParam<TurntableBackend> {
 protected:
  // Makes the rig and the turntable; returns false (and the test skips) when not possible.
  bool Make(DriveFault fault, const fw::TurntableOptions* opts = nullptr) {
    const auto& b = GetParam();
    if (const std::string why = b.unavailable(); !why.empty()) {
      skip_ = "backend " + b.name + " unavailable: " + why;
      return false;
    }
    rig_ = b.make(fault);
    if (!rig_) {
      skip_ = std::string("backend ") + b.name + " cannot inject fault " + ToString(fault);
      return false;
    }
    tt_ = std::make_unique<fw::Turntable>(rig_->bus(), rig_->clock(), opts ? *opts : b.options, rig_->idle());
    return true;
  }
  fw::Turntable& tt() { return *tt_; }
  TurntableRig& rig() { return *rig_; }
  int64_t Window() const {
    const auto& o = tt_->options();
    return std::max<int64_t>(1, std::llround(o.position_window_deg * static_cast<double>(o.CountsPerRev()) / 360.0));
  }
  // The motor is halted and the turntable in a defined state after an error.
  void ExpectHaltedAfterError(fw::TurntableState expected = fw::TurntableState::kFault) {
    EXPECT_EQ(tt().state(), expected) << fw::ToString(tt().state());
    EXPECT_FALSE(tt().Status().last_error.empty());
    rig().Advance(std::chrono::milliseconds(500));  // let a fault reaction ramp end
    if (auto halted = rig().MotorHalted()) {
      EXPECT_TRUE(*halted) << "the motor still runs";
    }
    // Motion is refused until Connect() again.
    EXPECT_THROW(tt().MoveToDeg(18), fw::DriveStateError);
  }
  // Connect, home, and move until the error (at most `moves` moves of 18 deg). The error may
  // come during Connect or Home already (a backend that starts slowly).
  template <class E>
  void ExpectErrorWhileMoving(int moves, const char* what) {
    bool thrown = false;
    try {
      tt().Connect();
      tt().Home();
      for (int k = 1; k <= moves; ++k) tt().MoveToDegAndWait(18.0 * k);
    } catch (const E& e) {
      thrown = true;
      EXPECT_FALSE(e.hint().empty());
    }
    EXPECT_TRUE(thrown) << "no " << what << " within " << moves << " moves";
  }
  void SetUp() override {}
  void MaybeSkip() {
    if (!skip_.empty()) GTEST_SKIP() << skip_;
  }
  std::string skip_;
  std::unique_ptr<TurntableRig> rig_;
  std::unique_ptr<fw::Turntable> tt_;
};

// Makes the rig or skips the test (GTEST_SKIP must run in the test body).
#define NGARIG_TT_MAKE(fault, opts) \
  if (!Make(fault, opts)) {         \
    MaybeSkip();                    \
    return;                         \
  }

TEST_P(TurntableContract, ConnectReportsAnEnabledDriveAtRest) {
  NGARIG_TT_MAKE(DriveFault::kNone, nullptr);
  EXPECT_EQ(tt().state(), fw::TurntableState::kDisconnected);
  tt().Connect();
  const auto s = tt().Status();
  EXPECT_EQ(s.state, fw::TurntableState::kReady);
  EXPECT_EQ(s.nmt, fw::NmtState::kOperational);
  EXPECT_TRUE(s.heartbeat_alive);
  EXPECT_TRUE(s.drive_status_valid);
  EXPECT_EQ(s.drive_state, fw::DriveState::kOperationEnabled);
  EXPECT_TRUE(s.pdo_mode) << s.fallback_reason;
  EXPECT_TRUE(s.last_error.empty());
  EXPECT_NE(s.Describe().find("Operation enabled"), std::string::npos);
}

// The scan motion: home, then 20 absolute moves of 18 deg, each reaching its exact target
// (k x counts_per_rev / 20, never an accumulated rounding) within the position window.
TEST_P(TurntableContract, HomeAndTwentyAbsoluteMovesOf18Degrees) {
  NGARIG_TT_MAKE(DriveFault::kNone, nullptr);
  tt().Connect();
  tt().Home();
  EXPECT_TRUE(tt().Status().homed);
  EXPECT_NEAR(tt().PositionCounts(), 0, Window());
  const int64_t cpr = tt().options().CountsPerRev();
  for (int k = 1; k <= 20; ++k) {
    const double deg = 18.0 * k;
    tt().MoveToDeg(deg);
    tt().WaitSettled();
    ASSERT_EQ(tt().state(), fw::TurntableState::kReady);
    const int64_t exact = std::llround(static_cast<double>(k) * static_cast<double>(cpr) / 20.0);
    ASSERT_EQ(tt().Status().target_counts, exact) << "step " << k;
    ASSERT_EQ(tt().TargetCounts(deg), exact);
    EXPECT_LE(std::llabs(tt().PositionCounts() - exact), Window()) << "step " << k;
    EXPECT_NEAR(tt().PositionDeg(), deg, tt().options().position_window_deg + 1e-9) << "step " << k;
    if (auto truth = rig().TruePositionCounts()) {
      EXPECT_LE(std::abs(*truth - static_cast<double>(exact)), static_cast<double>(Window()) + 0.5) << "step " << k;
    }
  }
  EXPECT_EQ(tt().TargetCounts(360.0), cpr);
  tt().Stop();
  EXPECT_EQ(tt().state(), fw::TurntableState::kStopped);
  if (auto halted = rig().MotorHalted()) {
    EXPECT_TRUE(*halted);
  }
}

TEST_P(TurntableContract, StopHaltsAMoveAndConnectRecovers) {
  NGARIG_TT_MAKE(DriveFault::kNone, nullptr);
  tt().Connect();
  tt().MoveToDeg(180);  // returns once the set-point is acknowledged
  EXPECT_EQ(tt().state(), fw::TurntableState::kMoving);
  tt().Stop();
  EXPECT_EQ(tt().state(), fw::TurntableState::kStopped);
  rig().Advance(std::chrono::milliseconds(100));
  if (auto halted = rig().MotorHalted()) {
    EXPECT_TRUE(*halted);
  }
  if (auto truth = rig().TruePositionCounts()) {
    EXPECT_LT(*truth, 0.5 * tt().TargetCounts(180));
  }
  EXPECT_THROW(tt().MoveToDeg(18), fw::DriveStateError);
  tt().Connect();
  EXPECT_EQ(tt().state(), fw::TurntableState::kReady);
  tt().MoveToDegAndWait(18);
  EXPECT_LE(std::llabs(tt().PositionCounts() - tt().TargetCounts(18)), Window());
}

TEST_P(TurntableContract, StopRequestInterruptsAWaitAndHaltsTheMotor) {
  NGARIG_TT_MAKE(DriveFault::kNone, nullptr);
  tt().Connect();
  tt().MoveToDeg(270);
  tt().RequestStop();  // what the SIGINT handler does
  EXPECT_THROW(tt().WaitSettled(), fw::InterruptedError);
  EXPECT_EQ(tt().state(), fw::TurntableState::kStopped);
  if (auto halted = rig().MotorHalted()) {
    EXPECT_TRUE(*halted);
  }
  tt().ClearStopRequest();
}

TEST_P(TurntableContract, DestructorHaltsTheMotor) {
  NGARIG_TT_MAKE(DriveFault::kNone, nullptr);
  tt().Connect();
  tt().MoveToDeg(90);
  tt_.reset();
  rig().Advance(std::chrono::milliseconds(100));
  if (auto halted = rig().MotorHalted()) {
    EXPECT_TRUE(*halted);
  }
}

TEST_P(TurntableContract, RefusedEnableIsADriveStateError) {
  NGARIG_TT_MAKE(DriveFault::kRefuseEnable, nullptr);
  try {
    tt().Connect();
    FAIL() << "Connect succeeded";
  } catch (const fw::DriveStateError& e) {
    EXPECT_NE(std::string(e.what()).find("Switched on"), std::string::npos) << e.what();
  }
  ExpectHaltedAfterError();
}

TEST_P(TurntableContract, EnableIntoFaultIsADriveFaultErrorWithTheEmcy) {
  NGARIG_TT_MAKE(DriveFault::kEnableFaults, nullptr);
  try {
    tt().Connect();
    FAIL() << "Connect succeeded";
  } catch (const fw::DriveFaultError& e) {
    EXPECT_EQ(e.emcy_code(), 0x3220) << e.what();
    EXPECT_NE(std::string(e.what()).find("under-voltage"), std::string::npos) << e.what();
  }
  EXPECT_TRUE(tt().Status().last_emcy.has_value());
  ExpectHaltedAfterError();
}

TEST_P(TurntableContract, FaultMidMoveIsADriveFaultError) {
  NGARIG_TT_MAKE(DriveFault::kFaultMidMove, nullptr);
  tt().Connect();
  tt().Home();
  try {
    tt().MoveToDegAndWait(18);
    FAIL() << "the move succeeded";
  } catch (const fw::DriveFaultError& e) {
    EXPECT_EQ(e.emcy_code(), 0x2310) << e.what();
  }
  ExpectHaltedAfterError();
  if (auto truth = rig().TruePositionCounts()) {
    EXPECT_LT(*truth, tt().TargetCounts(18));
  }
}

TEST_P(TurntableContract, OverloadEndsInAFollowingError) {
  NGARIG_TT_MAKE(DriveFault::kFollowingError, nullptr);
  tt().Connect();
  tt().Home();
  EXPECT_THROW(tt().MoveToDegAndWait(90), fw::FollowingError);
  ExpectHaltedAfterError();
}

TEST_P(TurntableContract, StallEndsInAFollowingErrorNeverAHang) {
  NGARIG_TT_MAKE(DriveFault::kStall, nullptr);
  tt().Connect();
  tt().Home();
  try {
    tt().MoveToDegAndWait(18);
    FAIL() << "the move succeeded";
  } catch (const fw::FollowingError&) {
  } catch (const fw::MotionTimeoutError&) {
  }
  ExpectHaltedAfterError();
}

TEST_P(TurntableContract, RebootMidScanIsANodeRebootError) {
  NGARIG_TT_MAKE(DriveFault::kRebootMidMove, nullptr);
  ExpectErrorWhileMoving<fw::NodeRebootError>(5, "reboot error");
  ExpectHaltedAfterError();
  EXPECT_NE(tt().Status().last_error.find("reboot"), std::string::npos) << tt().Status().last_error;
}

TEST_P(TurntableContract, HeartbeatStopIsAHeartbeatTimeout) {
  NGARIG_TT_MAKE(DriveFault::kHeartbeatStops, nullptr);
  ExpectErrorWhileMoving<fw::HeartbeatTimeoutError>(20, "heartbeat timeout");
  ExpectHaltedAfterError();
}

TEST_P(TurntableContract, SlowSdoIsAnSdoTimeout) {
  NGARIG_TT_MAKE(DriveFault::kSlowSdo, nullptr);
  EXPECT_THROW(tt().Connect(), fw::SdoTimeoutError);
  ExpectHaltedAfterError();
}

TEST_P(TurntableContract, SilentNodeIsAHeartbeatTimeout) {
  fw::TurntableOptions o = GetParam().options;
  o.node_id = o.node_id == 127 ? 126 : o.node_id + 1;  // nobody answers there
  o.boot_timeout = std::chrono::milliseconds(500);
  NGARIG_TT_MAKE(DriveFault::kNone, &o);
  try {
    tt().Connect();
    FAIL() << "Connect succeeded";
  } catch (const fw::HeartbeatTimeoutError& e) {
    EXPECT_NE(std::string(e.what()).find("boot-up"), std::string::npos) << e.what();
  }
  EXPECT_EQ(tt().state(), fw::TurntableState::kFault);
}

TEST_P(TurntableContract, SdoOnlyModeRunsTheSameMoves) {
  fw::TurntableOptions o = GetParam().options;
  o.use_pdo = false;
  NGARIG_TT_MAKE(DriveFault::kNone, &o);
  tt().Connect();
  EXPECT_FALSE(tt().Status().pdo_mode);
  tt().Home();
  for (int k = 1; k <= 3; ++k) {
    tt().MoveToDegAndWait(18.0 * k);
    EXPECT_LE(std::llabs(tt().PositionCounts() - tt().TargetCounts(18.0 * k)), Window());
  }
}

}  // namespace ngarig::test
