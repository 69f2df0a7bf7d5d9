#pragma once
// The CAN transport contract. Every backend (SocketCAN, the in-process virtual bus in sim/,
// a replay of a candump log) implements the low-level part; the filtering and timeout logic
// lives here, once, in the non-virtual Receive() (python-can's BusABC.recv / _recv_internal).
#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "ngarig/firmware_iface/can_frame.h"

namespace ngarig::fw {

// A frame matches when (frame.id & mask) == (id & mask) and the id width matches
// (SocketCAN's struct can_filter semantics, without the inversion flag).
struct CanFilter {
  uint32_t id = 0;
  uint32_t mask = 0;
  bool extended = false;
  bool Matches(const CanFrame& f) const {
    return !f.error && f.extended == extended && (f.id & mask) == (id & mask);
  }
};

// Classes of error frames a backend should deliver (CAN_ERR_* in <linux/can/error.h>).
struct CanErrorMask {
  static constexpr uint32_t kTxTimeout = 0x001;
  static constexpr uint32_t kLostArbitration = 0x002;
  static constexpr uint32_t kController = 0x004;
  static constexpr uint32_t kProtocol = 0x008;
  static constexpr uint32_t kTransceiver = 0x010;
  static constexpr uint32_t kNoAck = 0x020;
  static constexpr uint32_t kBusOff = 0x040;
  static constexpr uint32_t kBusError = 0x080;
  static constexpr uint32_t kRestarted = 0x100;
  // What the drive master listens for by default: bus-off, controller problems, no ACK, restarted.
  static constexpr uint32_t kDefault = kBusOff | kController | kNoAck | kRestarted;
};

class CanBus {
 public:
  virtual ~CanBus() = default;
  CanBus() = default;
  CanBus(const CanBus&) = delete;
  CanBus& operator=(const CanBus&) = delete;

  // Interface or channel name ("can0", "vcan0", "virtual:rig").
  virtual std::string Name() const = 0;
  // Sends one frame; throws CanOperationError (bus-off, queue full after back-off, closed).
  virtual void Send(const CanFrame& frame) = 0;
  // A file descriptor that becomes readable when a frame may be waiting, or -1 if none.
  virtual int PollFd() const { return -1; }

  // The controller is bus-off, as far as this backend knows (from the error frames it received
  // or the controller state). Default: never.
  virtual bool BusOff() const { return false; }
  // Tries to bring a bus-off controller back (SocketCAN: libsocketcan's restart, where the
  // process may). Returns true when the controller is no longer bus-off, false (with *why, when
  // given) when it still is. Never throws. Callers retry it while they wait for the bus.
  virtual bool TryRestart(std::string* why) {
    if (why && BusOff()) *why = Name() + " is bus-off and cannot be restarted from here";
    return !BusOff();
  }

  // Waits up to `timeout` (0 = poll once) for the next frame that passes the filters.
  // Error frames are delivered only if their class is in the error mask. Returns nullopt
  // on timeout. Non-virtual: backends override ReceiveRaw only.
  std::optional<CanFrame> Receive(std::chrono::nanoseconds timeout);

  // Replaces the receive filters; an empty list accepts every data frame.
  void SetFilters(std::vector<CanFilter> filters);
  void SetErrorMask(uint32_t can_err_mask);
  const std::vector<CanFilter>& filters() const { return filters_; }
  uint32_t error_mask() const { return error_mask_; }

 protected:
  // Waits up to `timeout` for any frame. Sets *filtered = true when the backend applied the
  // filters and error mask itself (e.g. in the kernel) so they need not be checked again.
  virtual std::optional<CanFrame> ReceiveRaw(std::chrono::nanoseconds timeout, bool* filtered) = 0;
  // Hooks for backends that can filter natively; return true when applied.
  virtual bool ApplyFilters(const std::vector<CanFilter>& /*filters*/) { return false; }
  virtual bool ApplyErrorMask(uint32_t /*mask*/) { return false; }

 private:
  bool Accept(const CanFrame& f) const;
  std::vector<CanFilter> filters_;
  uint32_t error_mask_ = 0;
  bool native_filters_ = false;
  bool native_error_mask_ = false;
};

}  // namespace ngarig::fw
