#pragma once
// A simulated CiA 402 servo drive (the turntable's motor controller) on a CanBus: a CANopen
// (CiA 301) slave with an object dictionary, an SDO server, NMT, heartbeat producer, EMCY
// producer, one RPDO and one TPDO, and the CiA 402 device state machine with profile position
// and homing modes, moving a simulated shaft with a trapezoidal profile and a second-order servo
// (a small damped overshoot at the end of each move). Faults are injectable (SimDriveFaults).
//
// SimDrive is non-blocking and reads time only from the Clock it is given: with a ManualClock a
// test advances the clock, calls Poll(), and everything is deterministic and instant.
// SimDriveRunner runs one in its own thread in real time (the `ngarig sim drive` command and
// in-process --sim rigs). See docs/sim-drive.md for the object dictionary, the timing model and
// every fault.
#include <chrono>
#include <cstdint>
#include <exception>
#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>
#include <atomic>

#include "ngarig/firmware_iface/can_bus.h"
#include "ngarig/firmware_iface/can_frame.h"
#include "ngarig/firmware_iface/clock.h"

namespace ngarig::sim {

// Deterministic faults. Every time is simulated time since the drive's first PowerOn() (its
// first Poll() if PowerOn() was never called); every position is in the drive's position
// counter (object 0x6064, counts). One-shot faults fire at most once per SimDrive, even across
// a reboot. JSON keys are the field names; times take an `_ms` suffix (docs/sim-drive.md).
struct SimDriveFaults {
  enum class RefuseEnable {
    kNo,              // enable operation works
    kStaySwitchedOn,  // "Enable operation" is ignored: the drive stays in Switched on (0x0723)
    kFault,           // "Enable operation" sends EMCY refuse_enable_error_code and goes to Fault
  };
  RefuseEnable refuse_enable = RefuseEnable::kNo;
  // How many enable attempts are refused before enabling works again; 0 = every attempt.
  uint32_t refuse_enable_attempts = 0;
  // EMCY code of RefuseEnable::kFault. Default 0x3220 (DC link under-voltage).
  uint16_t refuse_enable_error_code = 0x3220;

  // Fault (EMCY fault_error_code, Fault state, the motor is stopped with the quick-stop ramp)
  // when the actual position crosses this value while the motor moves, and/or at this time.
  std::optional<double> fault_at_position_counts;
  std::optional<std::chrono::milliseconds> fault_at;
  // Default 0x2310 (continuous over-current).
  uint16_t fault_error_code = 0x2310;

  // An overloaded motor: the actual speed cannot exceed this (counts/s) while the demand can,
  // so a fast move lags its demand and ends in a following error (bit 13, EMCY 0x8611, Fault)
  // once the lag exceeds the following error window (0x6065) for the timeout (0x6066).
  std::optional<double> overload_max_velocity_counts_s;

  // A stall: the shaft stops dead at this position (when crossing it) or at this time, while
  // the demand continues -> following error eventually. Cleared by a fault reset or a reboot.
  std::optional<double> stall_at_position_counts;
  std::optional<std::chrono::milliseconds> stall_at;

  // A reboot (power glitch / watchdog): at this time, and/or when the Nth set-point (1-based,
  // counted since the first PowerOn) is accepted (before it is acknowledged). The drive goes
  // silent for boot_time, sends its boot-up message, and comes back in Pre-operational with its
  // object dictionary at the defaults, the CiA 402 state machine in Switch on disabled and the
  // position counter at 0 (the master must home again).
  std::optional<std::chrono::milliseconds> reboot_at;
  std::optional<uint32_t> reboot_at_setpoint;

  // The heartbeat producer stops for good at this time (the rest of the drive keeps working).
  std::optional<std::chrono::milliseconds> heartbeat_stops_at;

  // Slow SDO server: every SDO response is sent this long after its request (overrides
  // SimDriveOptions::sdo_latency). 0..60000 ms.
  std::optional<std::chrono::milliseconds> sdo_latency;

  // Homing (methods 35/37) ends in a homing error (statusword bit 13) instead of succeeding.
  bool homing_error = false;

  // The SDO server stops answering for good once the Nth set-point (1-based) is accepted
  // (PDOs, NMT, heartbeat and the motion go on).
  std::optional<uint32_t> sdo_silent_after_setpoint;
  // Once the Nth set-point is accepted, every SDO access to object `sdo_abort_index` is
  // aborted with 0x06060000 (access failed due to a hardware error).
  std::optional<uint16_t> sdo_abort_index;
  uint32_t sdo_abort_after_setpoint = 1;

  // Parses a JSON object with the keys above (error codes as numbers or "0x3220" strings,
  // refuse_enable as "no" | "stay_switched_on" | "fault"). Throws fw::InputError naming an
  // unknown key, a wrongly typed value or a value out of range.
  static SimDriveFaults FromJson(const std::string& json_text);
  static SimDriveFaults FromJsonFile(const std::filesystem::path& path);
  std::string ToJson() const;
  // Throws fw::InputError naming the field and its accepted range.
  void Check() const;
  bool Any() const;
};

// Drives differ; a profile makes the sim behave like one kind (docs/sim-drive.md).
enum class SimDriveProfile {
  kDefault,
  kNoOptionalPpObjects,  // no 0x6067/0x6068 (position window) and no 0x6084: its own window, decel = accel
  kNoHoming,             // 0x6502 = 0x01 (profile position only); 0x6060 = 6 refused; no 0x6098
  kHeartbeatOff,         // 0x1017 defaults to 0 (a common factory setting): no heartbeat until configured
  kFixedPdo,             // PDO parameters and mappings read-only; TPDO1 = 0x6041, 0x6061 (8 bit), 0x6064
  kNoSupervision,        // no 0x1016 (heartbeat consumer), 0x6007, 0x1029
};
std::string ToString(SimDriveProfile p);
// "default", "no_optional_pp_objects", "no_homing", "heartbeat_off", "fixed_pdo", "no_supervision";
// throws fw::InputError naming the known ones.
SimDriveProfile ParseSimDriveProfile(const std::string& name);
const std::vector<SimDriveProfile>& AllSimDriveProfiles();

struct SimDriveOptions {
  uint8_t node_id = 1;  // CANopen node id, 1..127
  SimDriveProfile profile = SimDriveProfile::kDefault;
  // Position counts per turntable revolution: a 1024-line encoder (4096 counts per motor turn,
  // quadrature) behind a 50:1 gear. 18 deg = 10240 counts. 1..2^30.
  int32_t counts_per_rev = 204800;

  // Drive limits: the profile's velocity and accelerations are clipped to these (statusword
  // bit 11 "internal limit active" while a clipped profile runs). 0x607F defaults to (and may
  // not exceed) max_velocity_counts_s.
  double max_velocity_counts_s = 204800;  // counts/s (1 rev/s = 360 deg/s), > 0
  double max_accel_counts_s2 = 1024000;   // counts/s^2 (5 rev/s^2), > 0

  // Object dictionary defaults (what a (re)boot restores).
  uint32_t profile_velocity_counts_s = 51200;   // 0x6081, 90 deg/s; >= 1
  uint32_t profile_accel_counts_s2 = 102400;    // 0x6083, 180 deg/s^2; >= 1
  uint32_t profile_decel_counts_s2 = 102400;    // 0x6084; >= 1
  uint32_t quick_stop_decel_counts_s2 = 819200; // 0x6085, quick stop and fault reaction ramp; >= 1
  uint32_t position_window_counts = 5;          // 0x6067 (0xFFFFFFFF = window off)
  std::chrono::milliseconds position_window_time{10};  // 0x6068, 0..65535 ms
  double following_error_window_counts = 2048;  // 0x6065 (rounded), 0..4294967295 (0xFFFFFFFF = off)
  std::chrono::milliseconds following_error_timeout{50};  // 0x6066, 0..65535 ms
  std::chrono::milliseconds heartbeat_period{100};        // 0x1017, 0 (off)..65535 ms
  std::chrono::milliseconds tpdo_event_timer{10};         // 0x1800 sub 5, 0 (off)..65535 ms
  std::chrono::microseconds tpdo_inhibit{0};              // 0x1800 sub 3, multiple of 100 us, 0..6553.5 ms

  // SDO server response latency: a response is sent this long after its request was seen
  // (the next Poll() at or after that time). 0..60000 ms; default 1 ms.
  std::chrono::microseconds sdo_latency{1000};
  // A segmented transfer abandoned by the client is aborted (0x05040000) after this. 1..60000 ms.
  std::chrono::milliseconds sdo_server_timeout{1000};
  // Time from power-on / reboot / NMT reset node to the boot-up message. 0..60000 ms.
  std::chrono::milliseconds boot_time{0};
  // How long homing methods 35/37 take ("homing in progress"). 0..60000 ms.
  std::chrono::milliseconds homing_time{10};

  // Servo: x'' = w^2 (demand - x) + 2 z w (demand' - x'), w = 2 pi servo_bandwidth_hz, without
  // acceleration feed-forward: the shaft lags by accel / w^2 while accelerating and overshoots
  // the target a little after the profile ends (decays within tens of ms). 1..200 Hz, 0.05..2.
  double servo_bandwidth_hz = 15;
  double servo_damping = 0.4;

  std::string device_name = "ngarig sim drive";  // 0x1008 (segmented upload), 1..255 chars

  // A Poll() this long after the one before means the drive's own thread was held up: the host
  // paused or starved the process the simulated drive runs in, which a real drive (its own CPU) never
  // is. Its heartbeat consumers (0x1016) do not count that time, so a host pause that stopped ngarig's
  // heartbeat and the drive alike is not taken for a dead ngarig, while ngarig's heartbeat stopping
  // with the drive running still trips within the consumer time. 0 = off (a test's manual clock may
  // jump on purpose); 0..60000 ms. SimDriveRunner in real time turns it on (kRunnerHeldUpAfter) where left at 0.
  std::chrono::milliseconds held_up_after{0};
  // Log NMT / CiA 402 state changes, faults and set-points at info level (else debug).
  bool log_state_changes = false;

  SimDriveFaults faults;

  // Throws fw::InputError naming the field and its accepted range.
  void Check() const;
};

// CiA 402 power drive system states.
enum class Cia402State {
  kNotReadyToSwitchOn,
  kSwitchOnDisabled,
  kReadyToSwitchOn,
  kSwitchedOn,
  kOperationEnabled,
  kQuickStopActive,
  kFaultReactionActive,
  kFault,
};
std::string ToString(Cia402State s);

// NMT state of the simulated node (kBooting: powered but not yet sent its boot-up message).
enum class SimNmtState { kOff, kBooting, kPreOperational, kOperational, kStopped };
std::string ToString(SimNmtState s);

// Ground truth, for tests and the simulated rig (the renderer turns the table by shaft_deg).
struct SimDriveSnapshot {
  SimNmtState nmt = SimNmtState::kOff;
  Cia402State state = Cia402State::kNotReadyToSwitchOn;
  uint16_t statusword = 0;
  uint16_t controlword = 0;
  int8_t mode_display = 0;
  double position_counts = 0;  // actual position in the drive's counter (0x6064, unrounded)
  double demand_counts = 0;    // position demand (0x6062, unrounded)
  double velocity_counts_s = 0;
  double target_counts = 0;    // target of the set-point being executed (or the last one)
  double shaft_deg = 0;        // physical table angle since construction (survives counter resets)
  uint16_t last_error_code = 0;  // newest EMCY error code (0 when none since power-on)
  uint32_t setpoints_accepted = 0;
  uint32_t boot_count = 0;     // boot-up messages sent (power-on, reboots, resets)
  uint32_t heartbeat_losses = 0;  // heartbeat consumer (0x1016) timeouts since power-on
  uint32_t held_up = 0;           // Poll()s late by more than held_up_after (the host held the drive up)
  std::chrono::nanoseconds last_heartbeat_loss{-1};  // clock time of the last one (-1: none)
  std::chrono::nanoseconds sim_time{0};  // time the simulation has been stepped to
};

class SimDrive {
 public:
  SimDrive(fw::CanBus& bus, const fw::Clock& clock, SimDriveOptions options = {});
  ~SimDrive();
  SimDrive(const SimDrive&) = delete;
  SimDrive& operator=(const SimDrive&) = delete;

  // Powers the drive on at clock.Now(): after boot_time it sends its boot-up message
  // (0x700+n, 00) and enters Pre-operational. Poll() calls it if it was not called.
  void PowerOn();
  // Non-blocking: steps the simulation to clock.Now() (motion, timers, faults, delayed SDO
  // responses), then processes every frame waiting on the bus (Receive(0)) and sends what they
  // cause. `first` is a frame the caller already received (SimDriveRunner waits on the bus).
  void Poll();
  void Poll(const std::optional<fw::CanFrame>& first);

  // Ground truth.
  double PositionCounts() const;  // actual position in the drive's counter (after any stall)
  double PositionDeg() const;     // PositionCounts() * 360 / counts_per_rev
  double ShaftDeg() const;        // physical angle since construction, unaffected by counter resets
  double VelocityCountsS() const;
  double DemandCounts() const;
  uint16_t Statusword() const;
  uint16_t Controlword() const;
  int8_t ModeDisplay() const;
  Cia402State State() const;
  SimNmtState Nmt() const;
  uint8_t ErrorRegister() const;
  SimDriveSnapshot Snapshot() const;
  const SimDriveOptions& options() const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

// Runs a SimDrive on `bus` in its own thread in real time: waits up to 1 ms on bus.Receive,
// then Poll()s; on the steady clock a held_up_after left at 0 becomes kRunnerHeldUpAfter. Starts on
// construction; Stop() (or the destructor) joins the thread. A Send that throws (e.g. bus-off) is
// logged and counted, and the drive keeps running, as a real one would.
inline constexpr std::chrono::milliseconds kRunnerHeldUpAfter{20};  // 20 x the runner's 1 ms poll

class SimDriveRunner {
 public:
  SimDriveRunner(fw::CanBus& bus, SimDriveOptions options = {});
  // With another clock (it must outlive the runner).
  SimDriveRunner(fw::CanBus& bus, const fw::Clock& clock, SimDriveOptions options);
  ~SimDriveRunner();
  SimDriveRunner(const SimDriveRunner&) = delete;
  SimDriveRunner& operator=(const SimDriveRunner&) = delete;

  void Start();  // no-op while running
  void Stop();   // idempotent; never throws
  bool running() const { return running_.load(); }

  SimDriveSnapshot Snapshot() const;
  // Calls f with the drive under the runner's lock (f must not block).
  void Inspect(const std::function<void(const SimDrive&)>& f) const;
  // Bus errors seen by the thread (each one logged), and the last one's message.
  uint64_t bus_errors() const { return bus_errors_.load(); }
  std::string last_bus_error() const;

 private:
  void Loop();
  fw::CanBus& bus_;
  fw::SteadyClock steady_;
  std::unique_ptr<SimDrive> drive_;
  mutable std::mutex mu_;
  std::thread thread_;
  std::atomic<bool> stop_{false};
  std::atomic<bool> running_{false};
  std::atomic<uint64_t> bus_errors_{0};
  std::string last_bus_error_;
};

}  // namespace ngarig::sim
