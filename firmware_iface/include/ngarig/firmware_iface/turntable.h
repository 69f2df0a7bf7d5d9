#pragma once
// The turntable: a blocking facade over the CANopen master (NMT, heartbeat, EMCY, SDO, PDOs) and
// the CiA 402 profile-position master, for the CLI and the scan controller.
//
// Every blocking call runs the same loop: drain bus.Receive(0) into the protocol objects;
// Step(clock.Now()); check the drive's health and the call's condition / deadline; idle(). The
// default idle waits up to 1 ms for the next frame on the bus (real time, at the edge only);
// tests pass an idle that advances a ManualClock by 1 ms and pumps a simulated drive, so they are
// deterministic and instant.
//
// Safety: the motor is stopped (quick stop, then disable voltage) on every error path, in the
// destructor, and when a stop is requested (RequestStop(), or SIGINT/SIGTERM with StopOnSignal).
// After an error the turntable is in state kFault and refuses motion until Connect() again.
#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>

#include "ngarig/firmware_iface/can_bus.h"
#include "ngarig/firmware_iface/canopen.h"
#include "ngarig/firmware_iface/cia402.h"
#include "ngarig/firmware_iface/clock.h"
#include "ngarig/firmware_iface/sdo_client.h"

namespace ngarig::fw {

struct TurntableOptions {
  int node_id = 1;                       // CANopen node id of the drive, 1..127
  // Position counts per TABLE revolution = motor_counts_per_rev x gear_ratio (must come out an
  // integer). Defaults: a 1024-line encoder (4096 counts per motor turn) behind a 50:1 gear =
  // 204800 counts per table turn (18 deg = 10240 counts).
  uint32_t motor_counts_per_rev = 4096;  // encoder counts per motor revolution, 1..16777216
  double gear_ratio = 50.0;              // motor revolutions per table revolution, (0, 10000]
  double profile_velocity_deg_s = 90.0;        // table deg/s, (0, 3600]          -> 0x6081
  double profile_acceleration_deg_s2 = 180.0;  // table deg/s^2, (0, 36000]       -> 0x6083
  double profile_deceleration_deg_s2 = 180.0;  // table deg/s^2, (0, 36000]       -> 0x6084
  double position_window_deg = 0.01;   // +-deg around the target for "target reached", (0, 10] -> 0x6067
  uint32_t window_time_ms = 10;        // ms inside the window before "target reached", 0..65535 -> 0x6068
  std::chrono::milliseconds settle_timeout{10000};  // set-point acknowledge -> target reached, 1 ms..10 min
  std::chrono::milliseconds homing_timeout{30000};  // homing start -> homing attained, 1 ms..10 min
  std::chrono::milliseconds sdo_timeout{300};       // per SDO response, 1 ms..60 s
  std::chrono::milliseconds heartbeat_period{100};  // written to the drive's 0x1017, 1..65535 ms
  double heartbeat_consumer_factor = 1.5;           // consumer time = factor x period, [1.1, 10]
  std::chrono::milliseconds boot_timeout{5000};     // first life sign (boot-up/heartbeat), 1 ms..10 min
  std::chrono::milliseconds state_timeout{1000};    // per CiA 402 state transition, 1 ms..60 s
  std::chrono::milliseconds stop_timeout{3000};     // the longest Stop() waits for the drive, 1 ms..60 s
  int homing_method = 37;           // 0x6098; 37 = "homing on the current position" (CiA 402)
  int homing_fallback_method = 35;  // tried when the drive aborts homing_method; 0 = none
  bool use_pdo = true;              // false: SDO-only (controlword/target by SDO, status polled)
  std::chrono::milliseconds sdo_poll_period{5};  // SDO-only mode: status poll period, 0..1000 ms
  bool reset_communication_on_connect = true;    // NMT reset communication first, then wait for boot-up
  int max_fault_resets = 1;         // fault resets Connect() tries when the drive is in Fault, 0..10

  // Throws InputError naming the field and its accepted range.
  void Check() const;
  int64_t CountsPerRev() const;  // motor_counts_per_rev x gear_ratio
};

enum class TurntableState {
  kDisconnected,  // not connected yet
  kConnecting,
  kReady,     // enabled, standing still
  kMoving,    // a set-point is being executed (MoveToDeg without WaitSettled yet)
  kHoming,
  kStopped,   // Stop() halted and disabled the drive; Connect() to move again
  kFault,     // an error stopped the drive; last_error says why; Connect() to recover
};
std::string ToString(TurntableState s);

struct TurntableStatus {
  TurntableState state = TurntableState::kDisconnected;
  uint8_t node = 0;
  std::optional<NmtState> nmt;       // from the heartbeat
  bool heartbeat_alive = false;
  bool drive_status_valid = false;
  uint16_t statusword = 0;
  DriveState drive_state = DriveState::kUnknown;
  int32_t position_counts = 0;
  double position_deg = 0;
  std::optional<int32_t> target_counts;  // of the last set-point
  bool pdo_mode = false;
  std::string fallback_reason;       // why SDO-only mode (empty with PDOs)
  bool homed = false;
  int homing_method = 0;             // the method that worked
  std::optional<uint32_t> device_type;  // 0x1000, when the drive has it
  std::optional<EmcyRecord> last_emcy;
  uint64_t emcy_count = 0;
  std::string last_error;            // what stopped the turntable (empty when none)
  std::string Describe() const;      // multi-line, for `ngarig drive status`
};

class Turntable {
 public:
  // `bus` and `clock` must outlive the turntable. Options are checked here (before any frame).
  Turntable(CanBus& bus, const Clock& clock, TurntableOptions opts, std::function<void()> idle = {});
  ~Turntable();  // stops the motor if it may be enabled
  Turntable(const Turntable&) = delete;
  Turntable& operator=(const Turntable&) = delete;

  // Boot (NMT reset communication, wait for the boot-up or a heartbeat), heartbeat producer time,
  // NMT pre-operational, PDO mapping (or SDO-only fallback), NMT start, profile position mode and
  // parameters, enable (fault reset first if the drive is in Fault). With enable = false it stops
  // after reading the drive's status (state kStopped: the drive is not touched; for `status`).
  void Connect(bool enable = true);
  // Homing (method 37, falling back to 35), then profile position mode again.
  void Home();
  // Starts an absolute move to `deg` (table degrees; 0 = home; 360 = one turn further) and
  // returns once the drive has acknowledged the set-point. A move still running is waited for
  // first. The target is TargetCounts(deg).
  void MoveToDeg(double deg);
  // Waits until the drive reports "target reached" for the current set-point (settled within
  // the position window for the window time). Returns at once when nothing moves.
  void WaitSettled();
  void WaitSettled(std::chrono::nanoseconds timeout);
  // MoveToDeg + WaitSettled.
  void MoveToDegAndWait(double deg);
  // Re-reads statusword and position by SDO (both modes).
  void Refresh();
  // Quick stop, wait for it to end, disable voltage. Never throws; bounded by stop_timeout.
  void Stop() noexcept;

  // Asks the running (or next) blocking call to stop the motor and throw InterruptedError.
  // Async-signal-safe and thread-safe.
  void RequestStop() noexcept { stop_requested_.store(true); }
  bool stop_requested() const noexcept { return stop_requested_.load(); }
  void ClearStopRequest() noexcept { stop_requested_.store(false); }

  // round(deg x CountsPerRev() / 360), computed from the absolute degree value so that k moves
  // of 360/n never accumulate rounding. Throws InputError outside the int32 position range.
  int32_t TargetCounts(double deg) const;
  double CountsToDeg(int64_t counts) const;
  double PositionDeg() const;  // last reported position actual, in table degrees
  int32_t PositionCounts() const;
  TurntableStatus Status() const;
  TurntableState state() const { return state_; }
  const TurntableOptions& options() const { return opts_; }

  // For StopOnSignal.
  void set_watch_signals(bool on) noexcept { watch_signals_.store(on); }

 private:
  template <class Done>
  void RunUntil(Done done, std::chrono::nanoseconds timeout, const std::string& what, bool health = true,
                bool stoppable = true);
  void RunMasterOp(const std::string& what, std::chrono::nanoseconds timeout);
  void Pump();
  void Dispatch(const CanFrame& f);
  void CheckHealth();
  void CheckStopRequest();
  void Idle();
  void Send(const CanFrame& f);
  template <class F>
  void Guard(const std::string& what, F f);
  void RequireReady(const std::string& what) const;
  std::chrono::nanoseconds SdoBudget(int requests) const;

  CanBus& bus_;
  const Clock& clock_;
  TurntableOptions opts_;
  std::function<void()> idle_;
  uint8_t node_;
  int64_t cpr_;

  Nmt nmt_;
  HeartbeatConsumer hb_;
  EmcyConsumer emcy_;
  SdoClient sdo_;
  Cia402Master master_;

  TurntableState state_ = TurntableState::kDisconnected;
  std::string last_error_;
  bool homed_ = false;
  bool may_be_enabled_ = false;   // a controlword that can enable the drive may have been sent
  bool watch_boot_ups_ = false;   // a boot-up now means a reboot
  uint32_t boot_ups_base_ = 0;
  bool expect_operational_ = false;
  bool bus_off_ = false;
  bool stopping_ = false;
  uint64_t emcy_seen_ = 0;
  std::optional<int32_t> target_;
  std::optional<uint32_t> device_type_;
  std::optional<CanFrame> held_;  // a frame the default idle received
  std::atomic<bool> stop_requested_{false};
  std::atomic<bool> watch_signals_{false};
};

// Makes SIGINT and SIGTERM stop the turntable's motor: the handler (async-signal-safe) only sets
// a flag, which the turntable's loop checks; the running call then stops the motor and throws
// InterruptedError. The handler is one-shot (SA_RESETHAND): a second Ctrl-C kills the process.
// The previous handlers are restored on destruction.
class StopOnSignal {
 public:
  explicit StopOnSignal(Turntable& t);
  ~StopOnSignal();
  StopOnSignal(const StopOnSignal&) = delete;
  StopOnSignal& operator=(const StopOnSignal&) = delete;
  // The signal received since the last Reset(), 0 if none.
  static int Received() noexcept;
  static void Reset() noexcept;

 private:
  Turntable& t_;
};

// Same as constructing a StopOnSignal; keep the returned guard alive while the turntable runs.
[[nodiscard]] std::unique_ptr<StopOnSignal> InstallStopOnSignal(Turntable& t);

}  // namespace ngarig::fw
