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
#include <condition_variable>
#include <mutex>
#include <thread>
#include <utility>
#include <vector>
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
  int sdo_retries = 1;                              // attempts after a timed-out SDO request, 0..10
  std::chrono::milliseconds heartbeat_period{100};  // written to the drive's 0x1017, 1..65535 ms
  // ngarig's consumer time for the drive's heartbeat = factor x period + margin: a few periods
  // plus a margin (CiA practice), so jitter and one lost heartbeat do not abort a scan.
  double heartbeat_consumer_factor = 3.0;           // [1.1, 20]
  std::chrono::milliseconds heartbeat_consumer_margin{50};  // 0..10000 ms; default: 350 ms in all
  std::chrono::milliseconds boot_timeout{5000};     // first life sign (boot-up/heartbeat), 1 ms..10 min
  std::chrono::milliseconds state_timeout{1000};    // per CiA 402 state transition (and the quick stop's
                                                    // time to standstill in a halt), 1 ms..60 s
  std::chrono::milliseconds stop_timeout{3000};     // the whole halt sequence, bus-off included, 1 ms..60 s

  // Supervision of ngarig by the drive: ngarig produces a heartbeat (0x700 + master_node_id) and,
  // where the drive has the objects, configures its heartbeat consumer 0x1016 for it and its
  // abort connection option 0x6007, so that a dead or frozen ngarig stops the motor. Both are
  // restored when the turntable disconnects.
  int master_node_id = 127;                         // ngarig's node id, 1..127, not node_id
  std::chrono::milliseconds master_heartbeat_period{50};  // 0 = no heartbeat, no supervision; else 1..65535 ms
  // The drive's consumer time for ngarig's heartbeat = factor x master_heartbeat_period: the motor
  // stops within that time of ngarig's death. [1.1, 10]; default 3 x 50 = 150 ms: a single lost
  // heartbeat (a 100 ms gap) and 50 ms of scheduling jitter do not trip the drive, and a dead ngarig
  // is stopped as fast as with the earlier 1.5 x 100 ms, which tripped on one lost frame (issue #22's
  // fault matrix: 0.1 % loss of ngarig's frames aborted 2 scans in 20) or a 163 ms gap of a loaded host.
  double drive_consumer_factor = 3.0;
  bool drive_supervision = true;                    // false: do not touch 0x1016 / 0x6007
  int abort_connection_option = 3;                  // 0x6007 written: 0 none, 1 fault, 2 disable voltage, 3 quick stop
  // PDOs: false = remap RPDO1/TPDO1 (falling back to the drive's own mapping, then SDO-only);
  // true = use the drive's configured RPDO1/TPDO1 as they are (drives whose PDOs cannot be remapped).
  bool use_drive_pdo_mapping = false;
  int homing_method = 37;           // 0x6098; 37 = "homing on the current position" (CiA 402)
  int homing_fallback_method = 35;  // tried when the drive aborts homing_method; 0 = none
  bool use_pdo = true;              // false: SDO-only (controlword/target by SDO, status polled)
  std::chrono::milliseconds sdo_poll_period{5};  // SDO-only mode: status poll period, 0..1000 ms
  // PDO mode: while a set-point waits for the drive's answer, RPDO1 is sent again this often (PDOs are
  // unconfirmed; the same RPDO again is no new edge), so one lost frame does not fail a move. 0 = never;
  // 0..10000 ms.
  std::chrono::milliseconds pdo_resend_period{100};
  bool reset_communication_on_connect = true;    // NMT reset communication first, then wait for boot-up
  int max_fault_resets = 1;         // fault resets Connect() tries when the drive is in Fault, 0..10

  // Throws InputError naming the field and its accepted range.
  void Check() const;
  int64_t CountsPerRev() const;  // motor_counts_per_rev x gear_ratio
};

// ngarig's consumer time for the drive's heartbeat: heartbeat_period x heartbeat_consumer_factor
// + heartbeat_consumer_margin (350 ms by default).
std::chrono::nanoseconds HeartbeatConsumerTime(const TurntableOptions& o);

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
  std::string last_stop;             // what the last halt achieved (HaltReport::Summary), empty when none
  std::string pdo_mapping;           // "remapped by ngarig" / "the drive's own" (PDO mode)
  std::string supervision;           // how the drive supervises ngarig (0x1016 / 0x6007), or why it does not
  std::vector<std::string> warnings; // optional objects the drive lacks, and what ngarig does instead
  bool passive = false;              // read by Inspect(): SDO reads only, nothing written
  std::vector<std::pair<std::string, std::string>> objects;  // Inspect(): object -> value as read
  std::string Describe() const;      // multi-line, for `ngarig drive status`
};

class Turntable {
 public:
  // `bus` and `clock` must outlive the turntable. Options are checked here (before any frame).
  // held_up_after: the protocol's timeouts (SDO, set-point acknowledge, state transitions, the
  // drive's heartbeat, the settle and homing waits) run on `clock` less the time the turntable's
  // loop was held up (RunningTimeClock): a gap of more than this between two readings is the host
  // pausing ngarig, not the drive going quiet. Default: kRealTimeHeldUpAfter in real time (no idle
  // hook), off with an idle hook (simulated time, where a test's clock may jump on purpose).
  Turntable(CanBus& bus, const Clock& clock, TurntableOptions opts, std::function<void()> idle = {},
            std::optional<std::chrono::nanoseconds> held_up_after = std::nullopt);
  ~Turntable();  // stops the motor if it may be enabled
  Turntable(const Turntable&) = delete;
  Turntable& operator=(const Turntable&) = delete;

  // Boot (NMT reset communication, wait for the boot-up or a heartbeat — or, without the reset, an
  // SDO answer from a drive whose heartbeat is off), heartbeat producer time, the master's
  // heartbeat and the drive's supervision of it, NMT pre-operational, PDO mapping (or the drive's
  // own, or SDO-only), NMT start, profile position mode and parameters, enable (fault reset first
  // if the drive is in Fault). With enable = false it stops after reading the drive's status
  // (state kStopped; the drive has been configured and started, but not enabled).
  void Connect(bool enable = true);
  // Reads the drive without changing anything on it (no NMT command, no SDO write, no heartbeat
  // of ngarig): device type, heartbeat time, statusword, position, mode, supported modes, PDO
  // mapping, supervision objects. For `ngarig drive status`. The drive need not be configured.
  TurntableStatus Inspect();
  // Stops the motor if it may be enabled, restores what Connect changed for supervision (0x1016
  // entry, 0x6007) and stops ngarig's heartbeat. The destructor calls it. Never throws.
  void Disconnect() noexcept;
  // Homing (method 37, falling back to 35), then profile position mode again. A drive that
  // reports no homing mode (0x6502 bit 5 clear, or it refuses 0x6060 = 6) is not homed: the
  // current position becomes zero for this turntable (a logged warning; Status().homed says
  // "current position").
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
  // The halt sequence (Cia402Master::Halt): quick stop, then disable voltage, each retried,
  // bus-off waited out (restarting the controller where it may be), within stop_timeout. Never
  // throws. last_halt() says exactly what the drive confirmed. When it confirmed nothing and the
  // drive supervises ngarig, ngarig's heartbeat is stopped so that the drive's own supervision
  // (0x1016 -> 0x6007) stops the motor.
  void Stop() noexcept;
  const HaltReport& last_halt() const { return master_.halt_report(); }
  // "motor stopped: ..." / "could not confirm the stop — cut the power: ..." / "no stop sent: ...".
  std::string StopOutcome() const;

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
  // Simulated time only (a turntable made with an idle hook): lets ngarig's heartbeat run between
  // the turntable's calls, as the heartbeat thread does in real time. Call it from the rig's own
  // sleep. Non-blocking; only the heartbeat producer is stepped. A no-op in real time.
  void Service();
  // ngarig's heartbeat (for tests: frozen-master checks).
  const HeartbeatProducer& master_heartbeat() const { return producer_; }
  // The drive's consumer time for ngarig's heartbeat as configured (nullopt: not supervised).
  std::optional<std::chrono::milliseconds> drive_consumer_time() const { return supervised_consumer_; }
  TurntableState state() const { return state_; }
  // Readings of the protocol's time that found the loop held up.
  uint32_t held_ups() const { return time_.held_ups(); }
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
  void RunHalt();
  void ConfigureSupervision();
  void RestoreSupervision();
  SdoResult SdoBlocking(bool write, uint16_t index, uint8_t sub, std::vector<uint8_t> data, const std::string& what);
  void StartMasterHeartbeat();
  void StopMasterHeartbeat();
  void HeartbeatThread();
  template <class F>
  void Guard(const std::string& what, F f);
  void RequireReady(const std::string& what) const;
  std::chrono::nanoseconds SdoBudget(int requests) const;

  CanBus& bus_;
  const Clock& clock_;
  TurntableOptions opts_;
  std::function<void()> idle_;
  RunningTimeClock time_;  // the protocol's time: clock_ less the loop's hold-ups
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
  bool drive_answered_ = false;    // any frame from the drive since Connect/Inspect began
  bool heartbeat_refused_ = false; // the drive refused 0x1017
  std::string no_stop_reason_;     // why the last Stop() sent nothing
  uint64_t emcy_seen_ = 0;
  std::optional<int32_t> target_;
  std::optional<uint32_t> device_type_;
  std::optional<CanFrame> held_;  // a frame the default idle received
  std::atomic<bool> stop_requested_{false};
  std::atomic<bool> watch_signals_{false};
  int32_t zero_counts_ = 0;       // the drive position that is 0 deg (non-zero after Home() without homing)
  std::string homed_how_;
  std::optional<uint32_t> supported_modes_;  // 0x6502, read once per Connect
  bool modes_read_ = false;

  // ngarig's heartbeat; produced by Pump() in simulated time (an idle hook), by a thread of
  // the turntable in real time. Sends go through send_mu_.
  std::mutex send_mu_;
  std::mutex producer_mu_;
  HeartbeatProducer producer_;
  std::thread hb_thread_;
  std::condition_variable hb_cv_;
  bool hb_thread_stop_ = false;
  bool hb_kick_ = false;
  bool silenced_ = false;  // ngarig's heartbeat was stopped after an unconfirmed halt
  struct Restore {
    uint16_t index;
    uint8_t sub;
    std::vector<uint8_t> value;
    std::string what;
  };
  std::vector<Restore> restore_;
  std::optional<std::chrono::milliseconds> supervised_consumer_;
  std::string supervision_;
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
