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

#include <algorithm>
#include <csignal>
#include <cstdio>
#include <cstdlib>

#include <chrono>
#include <cmath>
#include <functional>
#include <memory>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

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
  kSdoSilentAfterSetpoint3,   // the SDO server stops answering once the 3rd set-point is accepted
  kSdoAbortPositionAfterSetpoint3,  // ... every SDO access to 0x6064 is aborted (0x06060000)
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
    case DriveFault::kSdoSilentAfterSetpoint3: return "sdo_silent_after_setpoint_3";
    case DriveFault::kSdoAbortPositionAfterSetpoint3: return "sdo_abort_6064_after_setpoint_3";
  }
  return "?";
}

// A frame seen on the bus, with the rig clock's time.
struct WireFrame {
  std::chrono::nanoseconds t{0};
  fw::CanFrame f;
};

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
  // Every frame on the bus so far (both directions, error frames included), oldest first, from
  // a listener of its own.
  virtual std::vector<WireFrame> Wire() = 0;
  // Puts the whole bus into bus-off now, for `d` (then it recovers); nullopt d = for good.
  // False when the backend cannot.
  virtual bool InjectBusOff(std::optional<std::chrono::milliseconds> d) = 0;
  // The drive's statusword read by the rig itself (ground truth, or an SDO read of its own);
  // nullopt when it cannot tell (e.g. the drive's SDO server is silent).
  virtual std::optional<uint16_t> DriveStatusword() = 0;
  // Heartbeat consumer timeouts of the drive (ground truth), when the backend can see them.
  virtual std::optional<uint32_t> DriveHeartbeatLosses() { return std::nullopt; }
};

// ---- reading the wire ----

// Whether `f` writes controlword `cw` to node `node`: in RPDO1 (0x200+n, first two bytes; the
// rig's drives map the controlword first) or as an SDO download of 0x6040.
inline bool WritesControlword(const fw::CanFrame& f, uint8_t node, uint16_t cw) {
  if (f.error || f.dlc < 2) return false;
  if (f.id == 0x200u + node) return fw::GetLe16(f.data.data()) == cw;
  if (f.id == 0x600u + node && f.dlc == 8)
    return f.data[0] == 0x2B && f.data[1] == 0x40 && f.data[2] == 0x60 && f.data[3] == 0 &&
           fw::GetLe16(f.data.data() + 4) == cw;
  return false;
}

// The statusword in `f` when it carries one from node `node` (fw::StatuswordInFrame).
inline std::optional<uint16_t> StatuswordIn(const fw::CanFrame& f, uint8_t node) { return fw::StatuswordInFrame(f, node); }

// The halt as it appears on the wire after frame `from`: the first quick stop (0x0002) and the
// first disable voltage (0x0000) after it; npos when absent.
struct HaltOnWire {
  size_t quick_stop = std::string::npos, disable_voltage = std::string::npos;
  size_t quick_stops = 0, disables = 0;
  std::optional<uint16_t> last_statusword;  // the drive's newest statusword on the wire
};
inline HaltOnWire FindHalt(const std::vector<WireFrame>& w, uint8_t node, size_t from = 0) {
  HaltOnWire h;
  for (size_t i = from; i < w.size(); ++i) {
    const fw::CanFrame& f = w[i].f;
    if (WritesControlword(f, node, 0x0002)) {
      ++h.quick_stops;
      if (h.quick_stop == std::string::npos) h.quick_stop = i;
    }
    if (WritesControlword(f, node, 0x0000) && h.quick_stop != std::string::npos) {
      ++h.disables;
      if (h.disable_voltage == std::string::npos) h.disable_voltage = i;
    }
    if (auto sw = StatuswordIn(f, node)) h.last_statusword = sw;
  }
  return h;
}

inline size_t CountEmcy(const std::vector<WireFrame>& w, uint8_t node, uint16_t code) {
  size_t n = 0;
  for (const auto& x : w)
    if (!x.f.error && x.f.id == 0x80u + node && x.f.dlc >= 2 && fw::GetLe16(x.f.data.data()) == code) ++n;
  return n;
}

using fw::PowerStageOff;

struct TurntableBackend {
  std::string name;  // the instantiation's test-name suffix
  // Empty when the backend can run here; otherwise why not (the test is skipped with it).
  std::function<std::string()> unavailable = [] { return std::string(); };
  // A rig with the drive (of `profile`, a sim::SimDriveProfile name) powered and the fault armed;
  // nullptr when the backend cannot inject it.
  std::function<std::unique_ptr<TurntableRig>(DriveFault, const std::string& profile)> make;
  // The backend runs the turntable in simulated time (its loop can be frozen while the drive runs).
  bool simulated_time = false;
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
  bool Make(DriveFault fault, const fw::TurntableOptions* opts = nullptr, const std::string& profile = "default") {
    const auto& b = GetParam();
    if (const std::string why = b.unavailable(); !why.empty()) {
      skip_ = "backend " + b.name + " unavailable: " + why;
      return false;
    }
    rig_ = b.make(fault, profile);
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
  // The stop after an error, on the wire and on the drive: from frame `from` on, a quick stop
  // (0x0002) and after it a disable voltage (0x0000); the message says "motor stopped" exactly
  // when the drive confirmed it, else "could not confirm the stop — cut the power"; and the drive
  // ends with its power stage off.
  void ExpectStopOnTheWire(size_t from, const std::string& message, bool confirmed, bool frames = true) {
    const auto node = static_cast<uint8_t>(tt().options().node_id);
    rig().Advance(std::chrono::milliseconds(600));  // a quick-stop ramp, or the drive's own supervision
    const auto w = rig().Wire();
    const HaltOnWire h = FindHalt(w, node, from);
    if (std::getenv("NGARIG_DUMP_HALT_WIRE")) {  // for docs/drive.md's table of paths and frames
      for (size_t i = from; i < w.size(); ++i) {
        const auto& f = w[i].f;
        std::string bytes;
        for (int b = 0; b < f.dlc; ++b) {
          char hex[4];
          std::snprintf(hex, sizeof hex, "%02X ", f.data[static_cast<size_t>(b)]);
          bytes += hex;
        }
        std::printf("wire %9.3f ms  %s%03X  %s\n", static_cast<double>(w[i].t.count()) / 1e6, f.error ? "ERR " : "",
                    f.id, bytes.c_str());
      }
      std::printf("message: %s\n", message.c_str());
    }
    if (frames) {
      EXPECT_NE(h.quick_stop, std::string::npos) << "no quick stop (0x0002) on the wire after the error";
      EXPECT_NE(h.disable_voltage, std::string::npos) << "no disable voltage (0x0000) after the quick stop";
    }
    if (confirmed) {
      EXPECT_NE(message.find("motor stopped"), std::string::npos) << message;
      EXPECT_EQ(message.find("could not confirm"), std::string::npos) << message;
      ASSERT_TRUE(h.last_statusword.has_value()) << "no statusword on the wire after the halt";
      EXPECT_TRUE(PowerStageOff(*h.last_statusword)) << fw::DescribeStatusword(*h.last_statusword);
    } else {
      EXPECT_NE(message.find("could not confirm the stop \u2014 cut the power"), std::string::npos) << message;
      EXPECT_EQ(message.find("motor stopped"), std::string::npos) << message;
    }
    if (auto halted = rig().MotorHalted()) {
      EXPECT_TRUE(*halted) << "the motor still runs";
    }
    if (auto sw = rig().DriveStatusword()) {
      EXPECT_TRUE(PowerStageOff(*sw)) << "the drive ends in " << fw::DescribeStatusword(*sw);
    }
  }
  fw::TurntableOptions Transport(bool pdo) const {
    fw::TurntableOptions o = GetParam().options;
    o.use_pdo = pdo;
    return o;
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
#define NGARIG_TT_MAKE_PROFILE(fault, opts, profile) \
  if (!Make(fault, opts, profile)) {                 \
    MaybeSkip();                                     \
    return;                                          \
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


// ---- the halt sequence on every error path (issue #20 defect 1, #22 defect 1) ----
// Each path in PDO mode and in SDO-only mode: the frames on the wire, the message, the drive's state.

// The SDO server goes silent once the 3rd set-point is accepted. PDO mode: the next SDO request
// (homing) times out and the RPDO stops the drive. SDO-only: the status poll times out, and
// nothing the master sends by SDO is answered: the stop cannot be confirmed, so ngarig says so
// and silences its heartbeat; the drive's own supervision (0x1016 -> 0x6007) stops the motor.
TEST_P(TurntableContract, HaltOnSdoTimeoutPdo) {
  const auto o = Transport(true);
  NGARIG_TT_MAKE(DriveFault::kSdoSilentAfterSetpoint3, &o);
  tt().Connect();
  tt().Home();
  for (int k = 1; k <= 3; ++k) tt().MoveToDegAndWait(18.0 * k);
  const size_t from = rig().Wire().size();
  std::string msg;
  try {
    tt().Home();
    FAIL() << "homing succeeded without SDO";
  } catch (const fw::SdoTimeoutError& e) {
    msg = e.what();
  }
  ExpectStopOnTheWire(from, msg, true);
}

TEST_P(TurntableContract, HaltOnSdoTimeoutSdoOnly) {
  const auto o = Transport(false);
  NGARIG_TT_MAKE(DriveFault::kSdoSilentAfterSetpoint3, &o);
  tt().Connect();
  tt().Home();
  size_t from = 0;
  std::string msg;
  try {
    for (int k = 1; k <= 3; ++k) {
      from = rig().Wire().size();
      tt().MoveToDegAndWait(18.0 * k);
    }
    FAIL() << "three moves without SDO answers";
  } catch (const fw::SdoTimeoutError& e) {
    msg = e.what();
  }
  ExpectStopOnTheWire(from, msg, false);
  EXPECT_NE(msg.find("heartbeat has been stopped"), std::string::npos) << msg;
  const auto w = rig().Wire();
  EXPECT_GE(CountEmcy(w, static_cast<uint8_t>(tt().options().node_id), 0x8130), 1u)
      << "the drive's heartbeat consumer did not report the loss of ngarig (EMCY 0x8130)";
}

// 0x6064 is aborted (0x06060000) once the 3rd set-point is accepted.
TEST_P(TurntableContract, HaltOnSdoAbortPdo) {
  const auto o = Transport(true);
  NGARIG_TT_MAKE(DriveFault::kSdoAbortPositionAfterSetpoint3, &o);
  tt().Connect();
  tt().Home();
  for (int k = 1; k <= 3; ++k) tt().MoveToDegAndWait(18.0 * k);
  const size_t from = rig().Wire().size();
  std::string msg;
  try {
    tt().Refresh();  // reads 0x6041 and 0x6064
    FAIL() << "0x6064 was read";
  } catch (const fw::SdoAbortError& e) {
    EXPECT_EQ(e.index(), 0x6064);
    msg = e.what();
  }
  ExpectStopOnTheWire(from, msg, true);
}

TEST_P(TurntableContract, HaltOnSdoAbortSdoOnly) {
  const auto o = Transport(false);
  NGARIG_TT_MAKE(DriveFault::kSdoAbortPositionAfterSetpoint3, &o);
  tt().Connect();
  tt().Home();
  size_t from = 0;
  std::string msg;
  try {
    for (int k = 1; k <= 3; ++k) {
      from = rig().Wire().size();
      tt().MoveToDegAndWait(18.0 * k);
    }
    FAIL() << "the position poll was not aborted";
  } catch (const fw::SdoAbortError& e) {
    EXPECT_EQ(e.index(), 0x6064);
    msg = e.what();
  }
  ExpectStopOnTheWire(from, msg, true);
}

TEST_P(TurntableContract, HaltOnHeartbeatLossPdo) {
  const auto o = Transport(true);
  NGARIG_TT_MAKE(DriveFault::kHeartbeatStops, &o);
  size_t from = 0;
  std::string msg;
  try {
    tt().Connect();
    tt().Home();
    for (int k = 1; k <= 20; ++k) {
      from = rig().Wire().size();
      tt().MoveToDegAndWait(18.0 * k);
    }
    FAIL() << "no heartbeat timeout in 20 moves";
  } catch (const fw::HeartbeatTimeoutError& e) {
    msg = e.what();
  }
  ExpectStopOnTheWire(from, msg, true);
}

TEST_P(TurntableContract, HaltOnHeartbeatLossSdoOnly) {
  const auto o = Transport(false);
  NGARIG_TT_MAKE(DriveFault::kHeartbeatStops, &o);
  size_t from = 0;
  std::string msg;
  try {
    tt().Connect();
    tt().Home();
    for (int k = 1; k <= 20; ++k) {
      from = rig().Wire().size();
      tt().MoveToDegAndWait(18.0 * k);
    }
    FAIL() << "no heartbeat timeout in 20 moves";
  } catch (const fw::HeartbeatTimeoutError& e) {
    msg = e.what();
  }
  ExpectStopOnTheWire(from, msg, true);
}

// A fault with its EMCY mid-move: the drive is in Fault (power stage off), the halt confirms it.
TEST_P(TurntableContract, HaltOnEmcyPdo) {
  const auto o = Transport(true);
  NGARIG_TT_MAKE(DriveFault::kFaultMidMove, &o);
  tt().Connect();
  tt().Home();
  const size_t from = rig().Wire().size();
  std::string msg;
  try {
    tt().MoveToDegAndWait(18);
    FAIL() << "the move succeeded";
  } catch (const fw::DriveFaultError& e) {
    EXPECT_EQ(e.emcy_code(), 0x2310);
    msg = e.what();
  }
  ExpectStopOnTheWire(from, msg, true);
}

TEST_P(TurntableContract, HaltOnEmcySdoOnly) {
  const auto o = Transport(false);
  NGARIG_TT_MAKE(DriveFault::kFaultMidMove, &o);
  tt().Connect();
  tt().Home();
  const size_t from = rig().Wire().size();
  std::string msg;
  try {
    tt().MoveToDegAndWait(18);
    FAIL() << "the move succeeded";
  } catch (const fw::DriveFaultError& e) {
    msg = e.what();
  }
  ExpectStopOnTheWire(from, msg, true);
}

// SIGINT / SIGTERM mid-move (the handler only sets a flag; the loop halts and throws).
inline void SignalMidMove(fw::Turntable& tt, TurntableRig& rig, int sig, std::string* msg, size_t* from) {
  tt.Connect();
  tt.MoveToDeg(180);
  *from = rig.Wire().size();
  auto guard = fw::InstallStopOnSignal(tt);
  fw::StopOnSignal::Reset();
  std::raise(sig);
  try {
    tt.WaitSettled();
    ADD_FAILURE() << "not interrupted";
  } catch (const fw::InterruptedError& e) {
    *msg = e.what();
  }
  fw::StopOnSignal::Reset();
  tt.ClearStopRequest();
}

TEST_P(TurntableContract, HaltOnSigintPdo) {
  const auto o = Transport(true);
  NGARIG_TT_MAKE(DriveFault::kNone, &o);
  std::string msg;
  size_t from = 0;
  SignalMidMove(tt(), rig(), SIGINT, &msg, &from);
  EXPECT_NE(msg.find("SIGINT"), std::string::npos) << msg;
  ExpectStopOnTheWire(from, msg, true);
  if (auto truth = rig().TruePositionCounts()) {
    EXPECT_LT(*truth, tt().TargetCounts(180));
  }
}

TEST_P(TurntableContract, HaltOnSigintSdoOnly) {
  const auto o = Transport(false);
  NGARIG_TT_MAKE(DriveFault::kNone, &o);
  std::string msg;
  size_t from = 0;
  SignalMidMove(tt(), rig(), SIGINT, &msg, &from);
  ExpectStopOnTheWire(from, msg, true);
}

TEST_P(TurntableContract, HaltOnSigtermPdo) {
  const auto o = Transport(true);
  NGARIG_TT_MAKE(DriveFault::kNone, &o);
  std::string msg;
  size_t from = 0;
  SignalMidMove(tt(), rig(), SIGTERM, &msg, &from);
  EXPECT_NE(msg.find("SIGTERM"), std::string::npos) << msg;
  ExpectStopOnTheWire(from, msg, true);
}

TEST_P(TurntableContract, HaltOnSigtermSdoOnly) {
  const auto o = Transport(false);
  NGARIG_TT_MAKE(DriveFault::kNone, &o);
  std::string msg;
  size_t from = 0;
  SignalMidMove(tt(), rig(), SIGTERM, &msg, &from);
  ExpectStopOnTheWire(from, msg, true);
}

// A bus-off of 300 ms mid-move: ngarig waits for the bus to recover (restarting the controller
// where it may), retries, and the stop reaches the drive after the recovery.

TEST_P(TurntableContract, HaltAcrossATransientBusOffPdo) {
  const auto o = Transport(true);
  NGARIG_TT_MAKE(DriveFault::kNone, &o);
  tt().Connect();
  tt().MoveToDeg(180);
  const size_t from = rig().Wire().size();
  if (!rig().InjectBusOff(std::chrono::milliseconds(300))) GTEST_SKIP() << "the backend cannot make a bus-off";
  std::string msg;
  try {
    tt().WaitSettled();
    FAIL() << "the bus-off went unnoticed";
  } catch (const fw::CanOperationError& e) {
    msg = e.what();
  }
  EXPECT_NE(msg.find("bus-off"), std::string::npos) << msg;
  ExpectStopOnTheWire(from, msg, true);
}

TEST_P(TurntableContract, HaltAcrossATransientBusOffSdoOnly) {
  const auto o = Transport(false);
  NGARIG_TT_MAKE(DriveFault::kNone, &o);
  tt().Connect();
  tt().MoveToDeg(180);
  const size_t from = rig().Wire().size();
  if (!rig().InjectBusOff(std::chrono::milliseconds(300))) GTEST_SKIP() << "the backend cannot make a bus-off";
  std::string msg;
  try {
    tt().WaitSettled();
    FAIL() << "the bus-off went unnoticed";
  } catch (const fw::CanOperationError& e) {
    msg = e.what();
  }
  ExpectStopOnTheWire(from, msg, true);
}

// A bus-off that does not clear: nothing can be sent, and ngarig says so; the drive (which no
// longer hears ngarig's heartbeat either) stops itself.
TEST_P(TurntableContract, APermanentBusOffIsReportedUnconfirmedPdo) {
  const auto o = Transport(true);
  NGARIG_TT_MAKE(DriveFault::kNone, &o);
  tt().Connect();
  tt().MoveToDeg(180);
  const size_t from = rig().Wire().size();
  if (!rig().InjectBusOff(std::nullopt)) GTEST_SKIP() << "the backend cannot make a bus-off";
  std::string msg;
  try {
    tt().WaitSettled();
    FAIL() << "the bus-off went unnoticed";
  } catch (const fw::CanOperationError& e) {
    msg = e.what();
  }
  EXPECT_NE(msg.find("bus-off"), std::string::npos) << msg;
  ExpectStopOnTheWire(from, msg, false, /*frames=*/false);
  EXPECT_EQ(FindHalt(rig().Wire(), static_cast<uint8_t>(tt().options().node_id), from).quick_stops, 0u)
      << "nothing can be on the wire during a bus-off";
}

TEST_P(TurntableContract, APermanentBusOffIsReportedUnconfirmedSdoOnly) {
  const auto o = Transport(false);
  NGARIG_TT_MAKE(DriveFault::kNone, &o);
  tt().Connect();
  tt().MoveToDeg(180);
  const size_t from = rig().Wire().size();
  if (!rig().InjectBusOff(std::nullopt)) GTEST_SKIP() << "the backend cannot make a bus-off";
  std::string msg;
  try {
    tt().WaitSettled();
    FAIL() << "the bus-off went unnoticed";
  } catch (const fw::CanOperationError& e) {
    msg = e.what();
  }
  ExpectStopOnTheWire(from, msg, false, /*frames=*/false);
}

// ---- supervision of ngarig by the drive (issue #20 defect 2) ----

// ngarig's loop stops (a frozen or killed master) mid-move: the drive's heartbeat consumer
// notices within its consumer time (3 heartbeat periods of 50 ms) and quick-stops.
// Its own suite, instantiated only by backends that run the turntable in simulated time (the
// rig's Advance() lets only the drive run, so the master is frozen in-process); a real-time
// backend has a heartbeat thread that cannot be frozen from here: over vcan, the same check is
// tests/vcan/supervision_kill_test.py (kill -9 of an `ngarig drive` process mid-move).
class TurntableFrozenMaster : public TurntableContract {};
GTEST_ALLOW_UNINSTANTIATED_PARAMETERIZED_TEST(TurntableFrozenMaster);

// Issue #20's target: within 2 periods of its default 100 ms heartbeat, i.e. 200 ms. Since issue #22's
// fault matrix ngarig beats every 50 ms with a consumer of 3 periods (a single lost heartbeat must not
// trip the drive): the stop must come within the consumer time plus one period, and within 200 ms.
TEST_P(TurntableFrozenMaster, AFrozenMasterIsQuickStoppedByTheDriveWithinItsConsumerTime) {
  ASSERT_TRUE(GetParam().simulated_time) << "instantiate TurntableFrozenMaster only for simulated-time backends";
  NGARIG_TT_MAKE(DriveFault::kNone, nullptr);
  tt().Connect();
  ASSERT_TRUE(tt().drive_consumer_time().has_value()) << tt().Status().supervision;
  tt().MoveToDeg(180);
  const auto frozen_at = rig().clock().Now();
  rig().Advance(std::chrono::milliseconds(800));  // only the drive runs now
  const auto w = rig().Wire();
  const auto period = std::chrono::nanoseconds(tt().options().master_heartbeat_period);
  const auto node = static_cast<uint8_t>(tt().options().node_id);
  const uint32_t master_hb = 0x700u + static_cast<uint32_t>(tt().options().master_node_id);
  std::optional<std::chrono::nanoseconds> last_hb, emcy, stopped_sw;
  for (const auto& x : w) {
    if (x.f.id == master_hb && !x.f.error) last_hb = x.t;
    if (last_hb && !emcy && x.f.id == 0x80u + node && x.f.dlc >= 2 && fw::GetLe16(x.f.data.data()) == 0x8130)
      emcy = x.t;
    if (emcy && !stopped_sw)
      if (auto sw = StatuswordIn(x.f, node)) {
        const auto s = fw::DecodeStatusword(*sw);
        if (s == fw::DriveState::kQuickStopActive || PowerStageOff(*sw)) stopped_sw = x.t;
      }
  }
  ASSERT_TRUE(last_hb.has_value());
  ASSERT_TRUE(emcy.has_value()) << "no EMCY 0x8130 from the drive";
  ASSERT_TRUE(stopped_sw.has_value()) << "no statusword showing the quick stop";
  const double ms_freeze = static_cast<double>((*emcy - frozen_at).count()) / 1e6;
  const double ms_hb = static_cast<double>((*stopped_sw - *last_hb).count()) / 1e6;
  const auto consumer = std::chrono::nanoseconds(*tt().drive_consumer_time());
  const auto limit = std::min<std::chrono::nanoseconds>(consumer + period, std::chrono::milliseconds(200));
  std::printf("frozen master: EMCY 0x8130 %.1f ms after the freeze; quick-stop statusword %.1f ms after ngarig's last "
              "heartbeat (consumer %.0f ms; target <= %.0f ms)\n",
              ms_freeze, ms_hb, static_cast<double>(consumer.count()) / 1e6, static_cast<double>(limit.count()) / 1e6);
  EXPECT_LE(*emcy - frozen_at, limit) << "the drive noticed after " << ms_freeze << " ms";
  EXPECT_LE(*stopped_sw - *last_hb, limit);
  EXPECT_LE(*emcy - *last_hb, limit);
  if (auto halted = rig().MotorHalted()) {
    EXPECT_TRUE(*halted);
  }
  if (auto truth = rig().TruePositionCounts()) {
    EXPECT_LT(*truth, 0.7 * tt().TargetCounts(180));
  }
  if (auto losses = rig().DriveHeartbeatLosses()) {
    EXPECT_EQ(*losses, 1u);
  }
}

// Connect configures the drive's consumer 0x1016 for ngarig's heartbeat and 0x6007 = 3 (quick
// stop); disconnecting restores both and ends the heartbeat without tripping the drive.
TEST_P(TurntableContract, SupervisionIsConfiguredAndRestoredOnDisconnect) {
  NGARIG_TT_MAKE(DriveFault::kNone, nullptr);
  const fw::TurntableOptions o = tt().options();  // a copy: the turntable goes below
  const auto consumer_ms = static_cast<uint32_t>(
      std::llround(static_cast<double>(o.master_heartbeat_period.count()) * o.drive_consumer_factor));
  const uint32_t entry = (static_cast<uint32_t>(o.master_node_id) << 16) | consumer_ms;
  tt().Connect();
  auto sdo_write = [&](const std::vector<WireFrame>& w, size_t from, const std::vector<uint8_t>& bytes) {
    for (size_t i = from; i < w.size(); ++i)
      if (!w[i].f.error && w[i].f.id == 0x600u + static_cast<uint32_t>(o.node_id) &&
          std::equal(bytes.begin(), bytes.end(), w[i].f.data.begin()))
        return true;
    return false;
  };
  auto le = [](uint32_t v) {
    return std::vector<uint8_t>{static_cast<uint8_t>(v), static_cast<uint8_t>(v >> 8), static_cast<uint8_t>(v >> 16),
                                static_cast<uint8_t>(v >> 24)};
  };
  std::vector<uint8_t> w1016 = {0x23, 0x16, 0x10, 0x01};
  for (uint8_t b : le(entry)) w1016.push_back(b);
  EXPECT_TRUE(sdo_write(rig().Wire(), 0, w1016)) << "0x1016:01 was not written";
  EXPECT_TRUE(sdo_write(rig().Wire(), 0, {0x2B, 0x07, 0x60, 0x00, 0x03, 0x00})) << "0x6007 = 3 was not written";
  EXPECT_NE(tt().Status().supervision.find("0x6007 = 3"), std::string::npos) << tt().Status().supervision;
  const size_t from = rig().Wire().size();
  tt_.reset();
  rig().Advance(std::chrono::milliseconds(500));
  const auto w = rig().Wire();
  EXPECT_TRUE(sdo_write(w, from, {0x23, 0x16, 0x10, 0x01, 0, 0, 0, 0})) << "0x1016:01 not restored";
  EXPECT_TRUE(sdo_write(w, from, {0x2B, 0x07, 0x60, 0x00, 0x01, 0x00})) << "0x6007 not restored to the drive's 1";
  if (auto losses = rig().DriveHeartbeatLosses()) {
    EXPECT_EQ(*losses, 0u) << "the drive tripped on the end of a supervision that was handed back";
  }
}

// ---- drives that differ (issue #20, "real drives differ"): one sim profile each ----

TEST_P(TurntableContract, ADriveWithoutTheOptionalPositionObjectsMoves) {
  NGARIG_TT_MAKE_PROFILE(DriveFault::kNone, nullptr, "no_optional_pp_objects");
  tt().Connect();
  tt().Home();
  for (int k = 1; k <= 3; ++k) {
    tt().MoveToDegAndWait(18.0 * k);
    if (auto truth = rig().TruePositionCounts()) {
      EXPECT_LE(std::abs(*truth - static_cast<double>(tt().TargetCounts(18.0 * k))), 5.5) << "step " << k;
    }
  }
  std::string all;
  for (const auto& w : tt().Status().warnings) all += w + "\n";
  for (const char* o : {"0x6067", "0x6068", "0x6084"}) EXPECT_NE(all.find(o), std::string::npos) << all;
}

TEST_P(TurntableContract, ADriveWithoutHomingTakesTheCurrentPositionAsZero) {
  NGARIG_TT_MAKE_PROFILE(DriveFault::kNone, nullptr, "no_homing");
  tt().Connect();
  tt().MoveToDegAndWait(45);
  tt().Home();
  const auto s = tt().Status();
  EXPECT_TRUE(s.homed);
  std::string all;
  for (const auto& w : s.warnings) all += w + "\n";
  EXPECT_NE(all.find("0x6502"), std::string::npos) << all;
  EXPECT_NE(all.find("current position"), std::string::npos) << all;
  EXPECT_NEAR(tt().PositionDeg(), 0, tt().options().position_window_deg + 1e-9);
  tt().MoveToDegAndWait(18);
  EXPECT_NEAR(tt().PositionDeg(), 18, tt().options().position_window_deg + 1e-9);
  if (auto truth = rig().TruePositionCounts()) {
    EXPECT_NEAR(*truth, static_cast<double>(tt().TargetCounts(63)), static_cast<double>(Window()) + 0.5);
  }
}

TEST_P(TurntableContract, ADriveWithItsHeartbeatOffIsConfiguredWithoutAReset) {
  fw::TurntableOptions o = GetParam().options;
  o.reset_communication_on_connect = false;
  NGARIG_TT_MAKE_PROFILE(DriveFault::kNone, &o, "heartbeat_off");
  tt().Connect();
  EXPECT_TRUE(tt().Status().heartbeat_alive);
  tt().MoveToDegAndWait(18);
  EXPECT_NEAR(tt().PositionDeg(), 18, o.position_window_deg + 1e-9);
}

TEST_P(TurntableContract, ADriveWithFixedPdosIsDrivenThroughItsOwnMapping) {
  NGARIG_TT_MAKE_PROFILE(DriveFault::kNone, nullptr, "fixed_pdo");
  tt().Connect();
  const auto s = tt().Status();
  EXPECT_TRUE(s.pdo_mode) << s.fallback_reason;
  EXPECT_EQ(s.pdo_mapping, "the drive's own");
  tt().Home();
  for (int k = 1; k <= 3; ++k) {
    tt().MoveToDegAndWait(18.0 * k);
    EXPECT_LE(std::llabs(tt().PositionCounts() - tt().TargetCounts(18.0 * k)), Window()) << "step " << k;
  }
  tt().MoveToDeg(180);
  const size_t from = rig().Wire().size();
  tt().Stop();
  ExpectStopOnTheWire(from, tt().StopOutcome(), true);
}

TEST_P(TurntableContract, ADriveWithoutSupervisionObjectsIsUsedAndSaysSo) {
  NGARIG_TT_MAKE_PROFILE(DriveFault::kNone, nullptr, "no_supervision");
  tt().Connect();
  EXPECT_FALSE(tt().drive_consumer_time().has_value());
  EXPECT_NE(tt().Status().supervision.find("no heartbeat consumer"), std::string::npos) << tt().Status().supervision;
  tt().MoveToDegAndWait(18);
}

// `drive status` is passive: only SDO reads leave ngarig (no NMT, no write, no heartbeat).
TEST_P(TurntableContract, InspectOnlyReads) {
  NGARIG_TT_MAKE(DriveFault::kNone, nullptr);
  rig().Advance(std::chrono::milliseconds(200));
  const size_t from = rig().Wire().size();
  const auto s = tt().Inspect();
  EXPECT_TRUE(s.passive);
  EXPECT_TRUE(s.drive_status_valid);
  EXPECT_EQ(s.drive_state, fw::DriveState::kSwitchOnDisabled) << s.Describe();
  EXPECT_NE(s.Describe().find("0x6502"), std::string::npos) << s.Describe();
  const auto w = rig().Wire();
  const auto node = static_cast<uint32_t>(tt().options().node_id);
  size_t reads = 0;
  for (size_t i = from; i < w.size(); ++i) {
    const auto& f = w[i].f;
    if (f.error) continue;
    const bool from_drive = f.id == 0x580 + node || f.id == 0x180 + node || f.id == 0x700 + node || f.id == 0x80 + node;
    if (from_drive) continue;
    ASSERT_EQ(f.id, 0x600 + node) << "ngarig sent something else than an SDO request: id 0x" << std::hex << f.id;
    const uint8_t ccs = f.data[0] >> 5;
    EXPECT_TRUE(ccs == 2 || ccs == 3) << "not an SDO read: " << std::hex << static_cast<int>(f.data[0]);
    ++reads;
  }
  EXPECT_GE(reads, 8u);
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
