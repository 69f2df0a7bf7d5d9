#pragma once
// Internals of SimDrive (private to ngarig_sim): the object dictionary, the SDO server, the
// motion profile, the state machines. Split over sim_drive*.cc by topic.
#include <chrono>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "ngarig/sim/sim_drive.h"

namespace ngarig::sim {

// CiA 301 SDO abort codes used by the server.
namespace abort_code {
constexpr uint32_t kToggle = 0x05030000;        // toggle bit not alternated
constexpr uint32_t kTimeout = 0x05040000;       // SDO protocol timed out
constexpr uint32_t kCommand = 0x05040001;       // client/server command specifier not valid or unknown
constexpr uint32_t kUnsupported = 0x06010000;   // unsupported access to an object
constexpr uint32_t kWriteOnly = 0x06010001;     // attempt to read a write only object
constexpr uint32_t kReadOnly = 0x06010002;      // attempt to write a read only object
constexpr uint32_t kNoObject = 0x06020000;      // object does not exist in the object dictionary
constexpr uint32_t kNotMappable = 0x06040041;   // object cannot be mapped to the PDO
constexpr uint32_t kPdoLength = 0x06040042;     // number and length of objects would exceed PDO length
constexpr uint32_t kIncompatible = 0x06040043;  // general parameter incompatibility reason
constexpr uint32_t kHardware = 0x06060000;      // access failed due to a hardware error
constexpr uint32_t kLength = 0x06070010;        // data type does not match, length does not match
constexpr uint32_t kLengthHigh = 0x06070012;    // length of service parameter too high
constexpr uint32_t kLengthLow = 0x06070013;     // length of service parameter too low
constexpr uint32_t kNoSub = 0x06090011;         // sub-index does not exist
constexpr uint32_t kValue = 0x06090030;         // invalid value for parameter (download only)
constexpr uint32_t kValueHigh = 0x06090031;     // value of parameter written too high
constexpr uint32_t kValueLow = 0x06090032;      // value of parameter written too low
constexpr uint32_t kDeviceState = 0x08000022;   // data cannot be transferred: present device state
constexpr uint32_t kNoData = 0x08000024;        // no data available
}  // namespace abort_code

// EMCY error codes the drive produces itself.
namespace emcy_code {
constexpr uint16_t kNoError = 0x0000;
constexpr uint16_t kFollowingError = 0x8611;
constexpr uint16_t kPdoLength = 0x8210;  // PDO not processed due to length error
constexpr uint16_t kHeartbeat = 0x8130;  // life guard error or heartbeat error
}  // namespace emcy_code

enum class OdType : uint8_t { kU8, kI8, kU16, kI16, kU32, kI32, kString };
enum class OdAccess : uint8_t { kRo, kWo, kRw, kConst };

size_t OdTypeSize(OdType t);  // bytes; 0 for strings
bool OdTypeSigned(OdType t);

struct OdEntry {
  OdType type = OdType::kU8;
  OdAccess access = OdAccess::kRo;
  int64_t value = 0;  // stored value (integers)
  std::string text;   // stored value (strings)
  int64_t min = 0, max = 0;  // accepted range on write (abort 0x06090032 / 0x06090031)
  bool rx_map = false;       // may be mapped into an RPDO
  bool tx_map = false;       // may be mapped into a TPDO
  std::function<int64_t()> get;             // live value (statusword, position, ...)
  std::function<uint32_t()> can_read;       // abort code or 0
  std::function<uint32_t(int64_t)> check;   // extra validation on write: abort code or 0
  std::function<void(int64_t)> on_write;    // runs after the value was stored
};

// A time-optimal trapezoid from (p0, v0) to rest at a target (or to rest anywhere: Stop),
// evaluated analytically so durations are exact. Times in seconds from the profile's start.
class MotionProfile {
 public:
  static MotionProfile ToTarget(double p0, double v0, double target, double vmax, double acc, double dec);
  static MotionProfile Stop(double p0, double v0, double dec);
  static MotionProfile Hold(double p);
  void Sample(double t, double* p, double* v, double* a) const;
  double duration() const { return duration_; }
  double end_position() const { return end_; }

 private:
  struct Segment {
    double t0, dur, p0, v0, a;
  };
  void Push(double dur, double a);
  std::vector<Segment> segs_;
  double duration_ = 0, end_ = 0;
  double p_ = 0, v_ = 0;  // running state while planning
};

// The CiA 301 SDO server (expedited and segmented transfers; block transfers are refused).
struct SdoTransfer {
  enum class Kind { kIdle, kUpload, kDownload };
  Kind kind = Kind::kIdle;
  uint16_t index = 0;
  uint8_t sub = 0;
  std::vector<uint8_t> data;
  size_t pos = 0;
  bool toggle = false;
  std::optional<uint32_t> indicated_size;
  int64_t last_activity = 0;
};

struct SimDrive::Impl {
  using Ns = int64_t;
  static constexpr Ns kTick = 250'000;  // servo / simulation step: 250 us

  Impl(fw::CanBus& bus, const fw::Clock& clock, SimDriveOptions options);

  // ---- lifecycle, time (sim_drive.cc)
  void PowerOn();
  void Poll(const std::optional<fw::CanFrame>& first);
  void Advance(Ns now);
  void Tick();
  void Outputs();
  void Reboot(const char* why);
  void FinishBoot();
  void HandleFrame(const fw::CanFrame& f);
  void Send(const fw::CanFrame& f);
  void SendFrame(uint32_t id, std::initializer_list<uint8_t> bytes);
  void Log(const std::string& msg) const;  // info when log_state_changes, else debug
  double Rel(Ns t) const { return static_cast<double>(t - t0_) * 1e-9; }

  // ---- NMT, heartbeat, EMCY
  void HandleNmt(const fw::CanFrame& f);
  void HandleHeartbeatOf(uint8_t node, uint8_t state);
  void CheckConsumers();
  void HeartbeatLost(uint8_t node, int64_t ms);
  int64_t ValueOr(uint16_t index, uint8_t sub, int64_t fallback) const;
  void SetNmt(SimNmtState s);
  void ResetCommunication();
  void RestartHeartbeat();
  void SendEmcy(uint16_t code, uint8_t reg);
  static uint8_t RegisterBitsFor(uint16_t code);
  uint8_t ErrorRegister() const;

  // ---- CiA 402 (sim_drive.cc)
  void HandleControlword(uint16_t cw);
  void SetState(Cia402State s);
  void EnterOperationEnabled();
  void PowerStageOff();
  void RaiseFault(uint16_t code, const std::string& why);
  void FaultReset();
  void SetMode(int8_t mode);
  void AcceptSetpoint(int32_t raw, bool relative, bool immediate);
  void StartMoveProfile(double target);
  void StartStop(double dec, int purpose);
  void OnDemandDone();
  void StartHoming();
  uint16_t Statusword() const;
  bool PowerStageOn() const;

  // ---- motion (sim_drive.cc)
  void StepMotion();

  // ---- PDOs (sim_drive.cc)
  void HandleRpdo(const fw::CanFrame& f);
  void TpdoOutput(bool force);
  bool PdoValid(uint16_t comm_index) const;

  // ---- object dictionary (sim_drive_od.cc)
  void BuildDictionary(bool comm_only);
  OdEntry* Find(uint16_t index, uint8_t sub);
  const OdEntry* Find(uint16_t index, uint8_t sub) const;
  bool HasIndex(uint16_t index) const;
  int64_t Value(uint16_t index, uint8_t sub) const;
  int64_t EntryValue(const OdEntry& e) const;
  uint32_t Read(uint16_t index, uint8_t sub, std::vector<uint8_t>* out) const;
  uint32_t Write(uint16_t index, uint8_t sub, const uint8_t* data, size_t n);
  uint32_t WriteValue(OdEntry& e, int64_t v);
  uint32_t ValidateMapping(bool rx, uint32_t entry, size_t* bits) const;
  uint32_t CheckPdoCobId(uint16_t comm_index, int64_t v) const;
  uint32_t CheckMappingCount(uint16_t map_index, int64_t v) const;
  uint32_t CheckMappingEntry(uint16_t map_index, int64_t v) const;
  uint32_t FixedSize(uint16_t index, uint8_t sub) const;  // bytes of the object (0: none/variable)

  // ---- SDO server (sim_drive_sdo.cc)
  void HandleSdo(const fw::CanFrame& f);
  fw::CanFrame SdoProcess(const fw::CanFrame& f);
  fw::CanFrame SdoAbort(uint16_t index, uint8_t sub, uint32_t code);
  void SdoOutput();
  Ns SdoLatency() const;

  // ---- state
  fw::CanBus& bus_;
  const fw::Clock& clock_;
  SimDriveOptions opt_;
  uint8_t node_;

  bool powered_ = false;
  Ns t0_ = 0;   // first PowerOn
  Ns sim_ = 0;  // the simulation has been stepped to here

  SimNmtState nmt_ = SimNmtState::kOff;
  Ns boot_due_ = 0;
  uint32_t boot_count_ = 0;
  Ns hb_next_ = 0;
  bool hb_stopped_ = false;
  uint64_t send_failures_ = 0;
  Ns now_ = 0;  // the clock at the current Poll(): output timers (heartbeat, TPDO, inhibit) use it

  // Heartbeat consumer (0x1016): per entry, monitoring starts with the first heartbeat.
  struct Consumer {
    bool armed = false;
    bool lost = false;  // timed out; waiting for the heartbeat to come back
    Ns last = 0;
  };
  Consumer consumers_[5];  // subs 1..4
  uint32_t heartbeat_losses_ = 0;
  uint32_t held_up_ = 0;   // Poll()s late by more than held_up_after
  Ns last_poll_ = -1;      // the clock at the previous Poll()
  Ns last_heartbeat_loss_ = -1;
  bool hb_error_ = false;  // error register bit 4 while a consumed heartbeat is lost

  std::map<uint32_t, OdEntry> od_;  // key: index << 8 | sub
  std::deque<uint32_t> history_;    // 0x1003, newest first
  uint16_t last_error_code_ = 0;
  uint8_t fault_reg_ = 0;           // error register bits of the active fault
  bool comm_warning_ = false;       // an RPDO length error (cleared by the next good RPDO)

  // CiA 402
  Cia402State state_ = Cia402State::kNotReadyToSwitchOn;
  uint16_t cw_ = 0;                 // last controlword
  int8_t mode_ = 0;
  uint32_t enable_refusals_ = 0;
  bool fe_latched_ = false;
  Ns fe_since_ = -1;

  // demand generator
  enum Purpose { kNone = 0, kMove, kHalt, kQuickStop, kFaultReaction, kModeStop };
  MotionProfile profile_;
  bool profile_active_ = false;
  Ns profile_start_ = 0;
  int purpose_ = kNone;
  Ns stopping_since_ = 0;  // quick stop / fault reaction: demand at rest since
  double pd_ = 0, vd_ = 0, ad_ = 0;  // demand (counter frame)

  // shaft
  double x_ = 0, v_ = 0;     // actual position (counter frame) and velocity
  double shaft_offset_ = 0;  // shaft position = x_ + shaft_offset_
  bool stalled_ = false;

  // profile position
  struct Pp {
    bool moving = false;      // a set-point is being executed (or waits for halt to end)
    double target = 0;        // its target
    std::optional<double> buffered;
    bool ack = false;         // bit 12 latch (until bit 4 goes low)
    bool reached = true;
    Ns in_window_since = -1;
    bool halted = false;
    bool limited = false;
    double last_target = 0;   // base of relative set-points
  } pp_;
  uint32_t setpoints_ = 0;

  // homing
  enum class Homing { kIdle, kInProgress, kInterrupted, kAttained, kError } homing_ = Homing::kIdle;
  Ns homing_done_at_ = 0;

  // one-shot faults already fired
  bool fired_fault_at_ = false, fired_fault_pos_ = false, fired_stall_at_ = false, fired_stall_pos_ = false,
       fired_reboot_at_ = false, fired_reboot_sp_ = false;

  // PDOs
  Ns tpdo_last_time_ = -1;  // clock time (now_) of the last TPDO
  uint16_t tpdo_last_sw_ = 0;
  bool tpdo_force_ = false;

  // SDO
  SdoTransfer sdo_;
  std::deque<std::pair<Ns, fw::CanFrame>> sdo_out_;
};

}  // namespace ngarig::sim
