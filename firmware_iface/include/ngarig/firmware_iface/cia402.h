#pragma once
// A CiA 402 drive master for profile position mode (and homing), non-blocking.
//
// The master runs one operation at a time (configure PDOs, configure profile position, enable,
// move, home, halt); each is a short sequence of steps advanced by Step(now) and by the frames
// fed to OnFrame(). The caller polls op_state() and reads op_error() when it failed. Halt() (quick
// stop then disable voltage) pre-empts whatever runs.
//
// Transport: with PDOs (the default after ConfigurePdo succeeds) the controlword and target go out
// in RPDO1 (0x200+n: controlword u16, target position i32) and statusword + position actual come
// in TPDO1 (0x180+n: statusword u16, position i32). When the drive refuses that mapping the master
// falls back to SDO-only mode: controlword and target are SDO writes of 0x6040 / 0x607A, and the
// statusword and position are polled by SDO reads of 0x6041 / 0x6064 every poll_period.
#include <chrono>
#include <cstdint>
#include <deque>
#include <exception>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "ngarig/firmware_iface/canopen.h"
#include "ngarig/firmware_iface/pdo.h"
#include "ngarig/firmware_iface/sdo_client.h"

namespace ngarig::fw {

namespace cia402 {
// Objects.
constexpr uint16_t kControlword = 0x6040;
constexpr uint16_t kStatusword = 0x6041;
constexpr uint16_t kQuickStopOptionCode = 0x605A;
constexpr uint16_t kModesOfOperation = 0x6060;
constexpr uint16_t kModesOfOperationDisplay = 0x6061;
constexpr uint16_t kPositionActual = 0x6064;
constexpr uint16_t kPositionWindow = 0x6067;
constexpr uint16_t kPositionWindowTime = 0x6068;
constexpr uint16_t kTargetPosition = 0x607A;
constexpr uint16_t kProfileVelocity = 0x6081;
constexpr uint16_t kProfileAcceleration = 0x6083;
constexpr uint16_t kProfileDeceleration = 0x6084;
constexpr uint16_t kHomingMethod = 0x6098;
// Modes of operation.
constexpr int8_t kModeProfilePosition = 1;
constexpr int8_t kModeHoming = 6;
// Controlword commands (CiA 402 table: device control commands).
constexpr uint16_t kCwShutdown = 0x0006;
constexpr uint16_t kCwSwitchOn = 0x0007;
constexpr uint16_t kCwEnableOperation = 0x000F;
constexpr uint16_t kCwDisableVoltage = 0x0000;
constexpr uint16_t kCwQuickStop = 0x0002;
constexpr uint16_t kCwFaultReset = 0x0080;  // acts on the rising edge of bit 7
// Controlword bits of profile position and homing mode.
constexpr uint16_t kCwNewSetPoint = 1u << 4;         // PP: new set-point; HM: homing operation start
constexpr uint16_t kCwChangeSetImmediately = 1u << 5;
constexpr uint16_t kCwRelative = 1u << 6;
constexpr uint16_t kCwHalt = 1u << 8;
// Statusword bits.
constexpr uint16_t kSwReadyToSwitchOn = 1u << 0;
constexpr uint16_t kSwSwitchedOn = 1u << 1;
constexpr uint16_t kSwOperationEnabled = 1u << 2;
constexpr uint16_t kSwFault = 1u << 3;
constexpr uint16_t kSwVoltageEnabled = 1u << 4;
constexpr uint16_t kSwQuickStop = 1u << 5;  // 0 = quick stop active
constexpr uint16_t kSwSwitchOnDisabled = 1u << 6;
constexpr uint16_t kSwWarning = 1u << 7;
constexpr uint16_t kSwRemote = 1u << 9;
constexpr uint16_t kSwTargetReached = 1u << 10;
constexpr uint16_t kSwInternalLimit = 1u << 11;
constexpr uint16_t kSwSetPointAcknowledge = 1u << 12;  // HM: homing attained
constexpr uint16_t kSwFollowingError = 1u << 13;       // HM: homing error
}  // namespace cia402

enum class DriveState {
  kNotReadyToSwitchOn,   // xxxx xxxx x0xx 0000 (mask 0x4F, value 0x00)
  kSwitchOnDisabled,     // xxxx xxxx x1xx 0000 (mask 0x4F, value 0x40)
  kReadyToSwitchOn,      // xxxx xxxx x01x 0001 (mask 0x6F, value 0x21)
  kSwitchedOn,           // xxxx xxxx x01x 0011 (mask 0x6F, value 0x23)
  kOperationEnabled,     // xxxx xxxx x01x 0111 (mask 0x6F, value 0x27)
  kQuickStopActive,      // xxxx xxxx x00x 0111 (mask 0x6F, value 0x07)
  kFaultReactionActive,  // xxxx xxxx x0xx 1111 (mask 0x4F, value 0x0F)
  kFault,                // xxxx xxxx x0xx 1000 (mask 0x4F, value 0x08)
  kUnknown,              // no row of the table matches
};
DriveState DecodeStatusword(uint16_t sw);
std::string ToString(DriveState s);
// "0x0737 (Operation enabled; voltage enabled, remote, target reached)".
std::string DescribeStatusword(uint16_t sw);
std::string DescribeControlword(uint16_t cw);
// True where the power stage is off (no torque on the motor): not ready to switch on, switch on
// disabled, ready to switch on, switched on, fault.
bool PowerStageOff(uint16_t sw);
// The statusword that frame `f` from drive `node` carries, read off the wire: TPDO1 (0x180 + node,
// its first two bytes: ngarig's mapping) or an expedited SDO upload response of 0x6041; nullopt for
// any other frame (error and remote frames included).
std::optional<uint16_t> StatuswordInFrame(const CanFrame& f, uint8_t node);

// Why ngarig cannot drive the axis through these PDOs (empty when it can): RPDO1 must map exactly
// the controlword 0x6040 (16 bit) and the target 0x607A (32 bit), TPDO1 the statusword 0x6041
// (16 bit) and the position actual 0x6064 (32 bit) among anything else, both asynchronous.
std::string Cia402PdoLayoutProblem(const PdoLayout& rpdo, const PdoLayout& tpdo);

struct Cia402Options {
  std::chrono::nanoseconds state_timeout = std::chrono::milliseconds(1000);  // per state transition; 1 s
  std::chrono::nanoseconds setpoint_ack_timeout = std::chrono::milliseconds(500);  // bit 12 after bit 4; 500 ms
  // PDO mode: while an operation waits for the drive to answer a controlword (a state transition, the
  // set-point edge or its release, homing's start), RPDO1 (controlword + target, as they are now) is
  // sent again this often. PDOs are unconfirmed and the same RPDO again is no new edge, so a lost frame
  // costs this long instead of failing the operation. 0 = never; 0..10 s.
  std::chrono::nanoseconds pdo_resend_interval = std::chrono::milliseconds(100);
  std::chrono::nanoseconds poll_period = std::chrono::milliseconds(5);  // SDO-only mode status poll; 5 ms
  bool use_pdo = true;                 // false: SDO-only from the start (no remap attempted)
  // true: do not remap; use RPDO1/TPDO1 as the drive has them (read by SDO) when they carry the
  // controlword + target and statusword + position. Also tried when the drive refuses the remap.
  bool use_drive_mapping = false;
  uint8_t rpdo_transmission_type = 255;  // asynchronous
  uint8_t tpdo_transmission_type = 255;  // event-driven (manufacturer-specific event: on change)
  uint16_t tpdo_inhibit_100us = 10;      // TPDO1 inhibit time, 100 us units; 1 ms
  uint16_t tpdo_event_timer_ms = 50;     // TPDO1 event timer: sent at least every 50 ms
  int max_fault_resets = 1;              // fault resets tried by Enable() before giving up
  // The halt sequence (Halt()): quick stop, then disable voltage, as independent attempts.
  std::chrono::nanoseconds halt_timeout = std::chrono::milliseconds(3000);  // the whole halt; 3 s
  // How long the quick stop may take to reach standstill before disable voltage follows; 1 s.
  std::chrono::nanoseconds quick_stop_timeout = std::chrono::milliseconds(1000);
  // PDO mode: the RPDO with the halt's controlword is resent this often until the drive's
  // statusword shows that it took effect; 20 ms.
  std::chrono::nanoseconds halt_resend_period = std::chrono::milliseconds(20);
  // PDO mode: without a statusword newer than the command for this long, the halt also writes
  // the controlword and reads the statusword by SDO (the drive may have left NMT operational);
  // 100 ms.
  std::chrono::nanoseconds halt_sdo_probe_after = std::chrono::milliseconds(100);
  void Check() const;
};

// One command of the halt sequence and what the drive reported about it.
struct HaltCommandReport {
  uint16_t controlword = 0;
  int attempts = 0;        // RPDO frames and SDO writes tried
  int sent = 0;            // of those, frames the bus took (Send did not throw)
  int sdo_accepted = 0;    // SDO writes of the controlword the drive confirmed
  bool acknowledged = false;  // a statusword newer than the command shows the drive took it
  bool confirmed = false;     // ... and shows its end: standstill / power stage off
  std::optional<uint16_t> statusword;  // the newest statusword seen after the command
  std::string last_error;   // why the last failed attempt failed (send error, SDO timeout, abort)
  std::string Describe() const;  // "quick stop 0x0002: 3 attempts, 3 sent; confirmed by 0x0640 (...)"
};

// What the halt sequence achieved, as the drive reported it (nothing is assumed).
struct HaltReport {
  bool started = false;
  bool finished = false;
  bool pdo = false;               // the halt's commands went out in RPDO1 (else by SDO only)
  HaltCommandReport quick_stop;   // 0x0002
  HaltCommandReport disable_voltage;  // 0x0000
  std::optional<uint16_t> last_statusword;  // the newest statusword received during the halt
  int sdo_reads = 0, sdo_read_failures = 0;  // statusword reads by SDO during the halt
  std::string bus_error;          // the last send error (bus-off, interface down), if any
  std::chrono::nanoseconds duration{0};
  // The drive confirmed that the motor stands: a statusword received after a halt command shows
  // the power stage off (Switch on disabled, Ready to switch on, Switched on, Fault, Not ready to
  // switch on) or Quick stop active at standstill (bit 10).
  bool MotorStopped() const;
  // The drive confirmed the power stage off.
  bool PowerOff() const;
  // "motor stopped: ..." or "could not confirm the stop — cut the power: ...".
  std::string Summary() const;
};

// Profile position parameters, in drive units (position units = encoder counts).
struct ProfileParams {
  uint32_t velocity = 0;       // 0x6081, counts/s
  uint32_t acceleration = 0;   // 0x6083, counts/s^2
  uint32_t deceleration = 0;   // 0x6084, counts/s^2
  uint32_t window = 0;         // 0x6067, counts (bit 10 when |actual - target| <= window ...)
  uint16_t window_time_ms = 0; // 0x6068, ... for this long
};

struct DriveStatus {
  bool valid = false;      // a statusword has been received
  uint16_t statusword = 0;
  int32_t position = 0;    // 0x6064, counts
  uint64_t stamp = 0;      // increases with every new status (TPDO received / SDO poll issued)
  DriveState state() const { return DecodeStatusword(statusword); }
};

class Cia402Master {
 public:
  enum class OpState { kIdle, kRunning, kDone, kFailed };

  // `sdo` is the SDO client of the same node; `emcy` (optional) is read for error messages.
  Cia402Master(uint8_t node, SdoClient& sdo, SendFn send, Cia402Options options = {},
               const EmcyConsumer* emcy = nullptr);
  ~Cia402Master();
  Cia402Master(const Cia402Master&) = delete;
  Cia402Master& operator=(const Cia402Master&) = delete;

  // Takes TPDO1 (0x180+n) in PDO mode; returns true when used.
  bool OnFrame(const CanFrame& f);
  void Step(std::chrono::nanoseconds now);

  // ---- operations (one at a time; starting one while another runs throws std::logic_error) ----
  // Maps RPDO1/TPDO1 (drive in pre-operational). On an SDO abort from the drive, switches to
  // SDO-only mode (logged as a warning) and still completes; timeouts fail.
  void ConfigurePdo();
  // Reads statusword and position actual by SDO (works in both modes).
  void ReadStatus();
  // 0x6060 = 1 confirmed by reading 0x6061, then 0x6081/83/84/67/68.
  void ConfigureProfilePosition(const ProfileParams& p);
  // Walks the state machine to Operation enabled (fault reset on a rising edge of bit 7 first
  // when the drive is in Fault, at most max_fault_resets times).
  void Enable();
  // Absolute move in profile position mode with the set-point handshake. `window` (counts) is
  // the master's own check that a "target reached" is about this set-point; `timeout` bounds
  // the time from the acknowledge to target reached.
  void Move(int32_t target, uint32_t window, std::chrono::nanoseconds timeout);
  // Homing mode: method (fallback when the drive aborts the method write; 0 = none), then back
  // to profile position mode.
  void Home(int8_t method, int8_t fallback_method, std::chrono::nanoseconds timeout);
  // The halt sequence: quick stop (0x02) until the drive reports standstill (or
  // quick_stop_timeout), then disable voltage (0x00) until it reports the power stage off (or
  // halt_timeout). Each command is retried (RPDO resent every halt_resend_period; SDO writes
  // retried after a timeout or abort) and neither waits for anything else: the SDO queue is
  // cleared first, status polling is suspended, and a failed send (bus-off) is only recorded and
  // tried again. Pre-empts the running operation. Never throws; ends kDone when the drive
  // confirmed the motor stopped (HaltReport::MotorStopped()), else kFailed with a
  // DriveStateError. halt_report() says exactly what the drive acknowledged.
  void Halt();
  const HaltReport& halt_report() const { return halt_report_; }
  bool halting() const { return halt_ != nullptr; }

  OpState op_state() const { return op_state_; }
  const std::string& op_name() const { return op_name_; }
  std::exception_ptr op_error() const { return op_error_; }
  bool busy() const { return op_state_ == OpState::kRunning; }
  // During Move(): the drive acknowledged the set-point (bit 12) and bit 4 has been cleared.
  bool setpoint_acknowledged() const { return setpoint_acked_; }
  // An error outside any operation (a failed SDO poll in SDO-only mode); cleared when read.
  std::exception_ptr TakeBackgroundError();

  const DriveStatus& status() const { return status_; }
  bool pdo_mode() const { return pdo_mode_; }
  uint64_t rpdo_resends() const { return rpdo_resends_; }  // RPDO1 sent again for a missing answer (MaybeResendRpdo)
  bool transport_ready() const { return transport_ready_; }
  // Why the master is in SDO-only mode (empty in PDO mode).
  const std::string& fallback_reason() const { return fallback_reason_; }
  // The PDOs in use (in PDO mode): ngarig's own mapping, or the drive's (mapping_source()).
  const PdoLayout& rpdo_layout() const { return rpdo_; }
  const PdoLayout& tpdo_layout() const { return tpdo_; }
  const std::string& mapping_source() const { return mapping_source_; }  // "remapped" | "the drive's own"
  // Optional objects the drive lacks (0x6067, 0x6068, 0x6084 ...), each with what ngarig does instead.
  const std::vector<std::string>& warnings() const { return warnings_; }
  bool drive_has_position_window() const { return has_position_window_; }
  int8_t mode() const { return mode_; }  // last confirmed mode of operation (0 = none yet)
  int32_t target() const { return target_; }
  uint16_t last_controlword() const { return last_cw_; }
  int8_t homing_method_used() const { return homing_method_used_; }
  uint8_t node() const { return node_; }

  // Forget PDO/SDO mode, mode of operation and status (after a reboot / before reconnecting).
  void Reset();

 private:
  using Action = std::function<bool(std::chrono::nanoseconds now)>;  // true when finished; throws on failure
  struct Step_ {
    std::string what;
    Action run;
  };

  void BeginOp(const std::string& name, bool preempt = false);
  void Push(std::string what, Action a);
  void Fail(std::exception_ptr e);
  void SendControlword(uint16_t cw);
  CanFrame RpdoFrame(uint16_t cw) const;
  // PDO mode: RPDO1 as it is now, again, once pdo_resend_interval has passed since it was last sent.
  void MaybeResendRpdo(std::chrono::nanoseconds now);
  void UseDefaultLayout();
  void SendSetPoint(uint16_t cw, int32_t target);
  void StartPoll(std::chrono::nanoseconds now);
  void PublishStatus(uint16_t sw, int32_t pos, uint64_t stamp);

  // Step builders.
  Action SdoWriteStep(uint16_t index, uint8_t sub, std::vector<uint8_t> data,
                      std::function<bool(std::exception_ptr)> on_error = {});
  Action SdoReadStep(uint16_t index, uint8_t sub, std::function<void(const std::vector<uint8_t>&)> use);
  Action ConfirmModeStep(int8_t mode);
  Action WaitCwWrites();
  Action WaitFresh(std::function<bool(const DriveStatus&)> pred, std::chrono::nanoseconds timeout,
                   std::function<std::exception_ptr()> on_timeout);
  struct HaltRun;
  void StepHalt(std::chrono::nanoseconds now);
  void HaltBeginCommand(std::chrono::nanoseconds now, uint16_t cw);
  void HaltFinish(std::chrono::nanoseconds now);
  void CheckMotionHealth(const char* what) const;
  std::string EmcyText() const;
  uint16_t EmcyCode() const;

  uint8_t node_;
  SdoClient& sdo_;
  SendFn send_;
  Cia402Options options_;
  const EmcyConsumer* emcy_;

  OpState op_state_ = OpState::kIdle;
  std::string op_name_;
  std::exception_ptr op_error_;
  std::deque<Step_> steps_;
  std::exception_ptr background_error_;

  DriveStatus status_;
  uint64_t stamp_ = 0;
  uint64_t marker_ = 0;  // stamp at the last controlword / set-point sent
  bool pdo_mode_ = false;
  bool transport_ready_ = false;  // ConfigurePdo() decided between PDO and SDO-only mode
  std::string fallback_reason_;
  PdoLayout rpdo_, tpdo_;
  std::string mapping_source_;
  std::vector<std::string> warnings_;
  bool has_position_window_ = true;
  int8_t mode_ = 0;
  int32_t target_ = 0;
  uint16_t last_cw_ = 0;
  uint64_t rpdo_resends_ = 0;
  bool rpdo_sent_ = false;                // a controlword went out by RPDO1 (there is one to send again)
  std::chrono::nanoseconds next_resend_{0};
  bool setpoint_acked_ = false;
  int8_t homing_method_used_ = 0;
  int cw_writes_inflight_ = 0;

  // SDO-only polling.
  bool polling_ = false;
  bool poll_inflight_ = false;
  std::chrono::nanoseconds next_poll_{0};
  std::chrono::nanoseconds now_{0};
  // The halt sequence in progress (null when none) and the report of the last one.
  std::shared_ptr<HaltRun> halt_;
  HaltReport halt_report_;
  // Lifetime token: SDO callbacks hold a weak reference and do nothing once the master is gone.
  std::shared_ptr<int> alive_;
};

}  // namespace ngarig::fw
