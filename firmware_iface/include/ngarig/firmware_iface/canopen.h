#pragma once
// A small CANopen (CiA 301) master: the predefined connection set (default COB-IDs), NMT
// commands, heartbeat consumer and EMCY consumer.
//
// Every protocol object here is non-blocking: OnFrame() is fed every received frame (it ignores
// what is not its own and returns whether it used the frame), Step(now) advances its timers, and
// frames go out through the `send` function it was given. None sleeps or reads a clock.
#include <array>
#include <chrono>
#include <cstdint>
#include <deque>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "ngarig/firmware_iface/can_frame.h"

namespace ngarig::fw {

using SendFn = std::function<void(const CanFrame&)>;

// CiA 301 predefined connection set for node n (1..127).
namespace cob {
constexpr uint32_t kNmt = 0x000;
constexpr uint32_t kSync = 0x080;
constexpr uint32_t Emcy(uint8_t n) { return 0x080u + n; }
constexpr uint32_t Tpdo1(uint8_t n) { return 0x180u + n; }
constexpr uint32_t Rpdo1(uint8_t n) { return 0x200u + n; }
constexpr uint32_t Tpdo2(uint8_t n) { return 0x280u + n; }
constexpr uint32_t Rpdo2(uint8_t n) { return 0x300u + n; }
constexpr uint32_t SdoTx(uint8_t n) { return 0x580u + n; }  // server -> client (the drive answers)
constexpr uint32_t SdoRx(uint8_t n) { return 0x600u + n; }  // client -> server (the master asks)
constexpr uint32_t Heartbeat(uint8_t n) { return 0x700u + n; }
}  // namespace cob

// Throws InputError unless 1 <= node <= 127.
void CheckNodeId(int node, const std::string& what);

// Little-endian packing (CANopen's byte order).
inline uint16_t GetLe16(const uint8_t* p) { return static_cast<uint16_t>(p[0] | (p[1] << 8)); }
inline uint32_t GetLe32(const uint8_t* p) {
  return static_cast<uint32_t>(p[0]) | (static_cast<uint32_t>(p[1]) << 8) | (static_cast<uint32_t>(p[2]) << 16) |
         (static_cast<uint32_t>(p[3]) << 24);
}
inline void PutLe16(uint8_t* p, uint16_t v) {
  p[0] = static_cast<uint8_t>(v);
  p[1] = static_cast<uint8_t>(v >> 8);
}
inline void PutLe32(uint8_t* p, uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<uint8_t>(v >> (8 * i));
}

// ---- NMT ------------------------------------------------------------------------------------

enum class NmtCommand : uint8_t {
  kStart = 0x01,               // -> operational
  kStop = 0x02,                // -> stopped
  kEnterPreOperational = 0x80, // -> pre-operational
  kResetNode = 0x81,           // application reset; the node sends a boot-up afterwards
  kResetCommunication = 0x82,  // communication parameters reset; boot-up afterwards
};

// NMT state as reported in the heartbeat (byte 0, bit 7 = toggle of node guarding, masked off).
enum class NmtState : uint8_t { kBootUp = 0x00, kStopped = 0x04, kOperational = 0x05, kPreOperational = 0x7F };
std::string ToString(NmtState s);
std::string ToString(NmtCommand c);

// The NMT master: emits `000#cs.node`. node 0 addresses every node.
class Nmt {
 public:
  explicit Nmt(SendFn send) : send_(std::move(send)) {}
  void Command(NmtCommand cs, uint8_t node);
  void Start(uint8_t node) { Command(NmtCommand::kStart, node); }
  void Stop(uint8_t node) { Command(NmtCommand::kStop, node); }
  void EnterPreOperational(uint8_t node) { Command(NmtCommand::kEnterPreOperational, node); }
  void ResetNode(uint8_t node) { Command(NmtCommand::kResetNode, node); }
  void ResetCommunication(uint8_t node) { Command(NmtCommand::kResetCommunication, node); }
  static CanFrame Frame(NmtCommand cs, uint8_t node);

 private:
  SendFn send_;
};

// ---- Heartbeat consumer ---------------------------------------------------------------------

struct HeartbeatOptions {
  // Time allowed for the node's first life sign (a boot-up message or a heartbeat) after Arm(),
  // and for the first heartbeat after a boot-up message. CiA 301 starts monitoring only with the
  // first heartbeat; ngarig also times out a node that never sends one. Default 5 s.
  std::chrono::nanoseconds first_timeout = std::chrono::seconds(5);
  // Heartbeat consumer time: the longest gap between two heartbeats. CiA practice is a few
  // producer periods plus a margin, so that jitter and a single lost heartbeat are tolerated;
  // the turntable uses 3 x period + 50 ms. Default 350 ms (for a 100 ms producer).
  std::chrono::nanoseconds consumer_time = std::chrono::milliseconds(350);
  // A Step() this long after the one before means the consumer itself was held up (its process
  // paused or starved): it was not watching, so that time does not count as the producer's silence
  // (the deadline moves on by the gap). Frames that arrived meanwhile are dispatched before the
  // Step() that sees the gap, so a live producer is heard; a dead one is still declared lost, one
  // consumer time after the consumer runs again. 0 = off (a manual clock may jump on purpose);
  // [0, 65 s]. For a consumer stepped on a clock that counts hold-ups itself (the turntable's
  // RunningTimeClock) it stays off.
  std::chrono::nanoseconds held_up_after{0};
  void Check() const;
};

class HeartbeatConsumer {
 public:
  enum class Status { kIdle, kWaitingFirst, kAlive, kTimedOut };

  HeartbeatConsumer(uint8_t node, HeartbeatOptions options = {});
  // Starts (or restarts) monitoring at the next Step(): the first life sign must come within
  // first_timeout. Clears the timeout latch and the boot-up counter.
  void Arm();
  void Disarm();
  // Takes 0x700+n frames. Returns true when the frame was this node's heartbeat.
  bool OnFrame(const CanFrame& f);
  void Step(std::chrono::nanoseconds now);

  Status status() const { return status_; }
  bool timed_out() const { return status_ == Status::kTimedOut; }
  // The last state reported by the node; nullopt before the first heartbeat.
  std::optional<NmtState> state() const { return state_; }
  // Boot-up messages (0x700+n with data 00) seen since Arm(): each one is a (re)boot of the node.
  uint32_t boot_ups() const { return boot_ups_; }
  // Heartbeats (including boot-ups) seen since Arm().
  uint64_t heard() const { return heard_; }
  // Time of the last heartbeat (at the Step() after it arrived).
  std::optional<std::chrono::nanoseconds> last_heard() const { return last_heard_; }
  // The longest gap between two heartbeats seen while alive (at Step() resolution).
  std::chrono::nanoseconds longest_gap() const { return longest_gap_; }
  // Step()s that came later than held_up_after after the one before (the consumer was held up).
  uint32_t held_up() const { return held_up_; }
  const HeartbeatOptions& options() const { return options_; }
  void set_options(const HeartbeatOptions& o);
  uint8_t node() const { return node_; }

 private:
  uint8_t node_;
  HeartbeatOptions options_;
  Status status_ = Status::kIdle;
  bool arm_pending_ = false;
  bool heard_since_step_ = false;
  bool bootup_since_step_ = false;
  std::optional<NmtState> state_;
  uint32_t boot_ups_ = 0;
  uint64_t heard_ = 0;
  std::optional<std::chrono::nanoseconds> last_heard_;
  std::chrono::nanoseconds deadline_{0};
  std::chrono::nanoseconds longest_gap_{0};
  std::optional<std::chrono::nanoseconds> last_alive_;
  std::optional<std::chrono::nanoseconds> last_step_;
  uint32_t held_up_ = 0;
};

// The turntable's real-time hold-up threshold (its RunningTimeClock): far above its loop's 1 ms
// receive wait, far below the shortest protocol timeout it guards (the 300 ms SDO timeout).
inline constexpr std::chrono::milliseconds kRealTimeHeldUpAfter{100};

// ---- Heartbeat producer (ngarig's own, for the drive to supervise the master) -----------------

class HeartbeatProducer {
 public:
  // Sends `0x700+node [state]` every `period` once started. Throws InputError for a bad node or
  // a period outside 1..65535 ms.
  HeartbeatProducer(uint8_t node, std::chrono::nanoseconds period, SendFn send);
  // Starts producing: the first heartbeat goes out at the next Step().
  void Start();
  void Stop();
  bool running() const { return running_; }
  // Sends the heartbeat when it is due. A period missed (a stalled caller) is dropped, not made
  // up: one heartbeat, and the next one period later, as a hardware timer would. A send that
  // throws (bus-off) is counted and retried at the next Step; Step never throws.
  void Step(std::chrono::nanoseconds now);
  // The time the next heartbeat is due (meaningful while running).
  std::chrono::nanoseconds next_due() const { return next_; }
  uint64_t sent() const { return sent_; }
  uint64_t failed() const { return failed_; }
  std::optional<std::chrono::nanoseconds> last_sent() const { return last_sent_; }
  uint8_t node() const { return node_; }
  std::chrono::nanoseconds period() const { return period_; }
  NmtState state = NmtState::kOperational;  // what the heartbeat says

 private:
  uint8_t node_;
  std::chrono::nanoseconds period_;
  SendFn send_;
  bool running_ = false;
  bool start_pending_ = false;
  std::chrono::nanoseconds next_{0};
  std::optional<std::chrono::nanoseconds> last_sent_;
  uint64_t sent_ = 0, failed_ = 0;
};

// ---- EMCY consumer --------------------------------------------------------------------------

// A readable name for a CiA 301 / CiA 402 emergency error code: the exact code when known
// (0x8611 "following error"), else its class (0x73xx "sensor"), else "device specific".
std::string EmcyCodeName(uint16_t code);
// The set bits of the error register (0x1001) as words: "generic, current, ...".
std::string ErrorRegisterText(uint8_t reg);

struct EmcyRecord {
  uint16_t code = 0;                      // 0x0000: error reset / no error
  uint8_t error_register = 0;             // object 0x1001
  std::array<uint8_t, 5> manufacturer{};  // manufacturer-specific bytes 3..7
  std::chrono::nanoseconds at{0};         // clock time of the Step() after it arrived
  std::string Describe() const;           // "EMCY 0x8611 following error (register 0x21: generic, ...)"
};

class EmcyConsumer {
 public:
  explicit EmcyConsumer(uint8_t node, size_t history_capacity = 32);
  // Takes 0x080+n frames with 8 (or, tolerated, fewer) data bytes.
  bool OnFrame(const CanFrame& f);
  void Step(std::chrono::nanoseconds now);
  // Oldest first; bounded to history_capacity.
  const std::deque<EmcyRecord>& history() const { return history_; }
  std::optional<EmcyRecord> last() const;
  // The last record with a non-zero code that has not been followed by an error reset (0x0000).
  std::optional<EmcyRecord> active() const;
  uint64_t count() const { return count_; }
  void Clear();

 private:
  uint8_t node_;
  size_t capacity_;
  std::deque<EmcyRecord> history_;
  size_t unstamped_ = 0;
  std::chrono::nanoseconds last_now_{0};
  uint64_t count_ = 0;
};

}  // namespace ngarig::fw
