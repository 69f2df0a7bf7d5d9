#pragma once
// The SocketCAN backend of CanBus: one CAN_RAW socket bound to one interface (can0, vcan0).
// Filters and the error mask are installed in the kernel (CAN_RAW_FILTER, CAN_RAW_ERR_FILTER);
// receive timestamps come from the kernel (SO_TIMESTAMP). Bus-off is detected from the
// controller's error frames; recovery goes through libsocketcan (a private dependency: this
// header does not include it). See docs/can-transport.md.
#include <atomic>
#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "ngarig/firmware_iface/can_bus.h"

namespace ngarig::fw {

// The controller state reported by the kernel (enum can_state in <linux/can/netlink.h>).
enum class CanState { kErrorActive, kErrorWarning, kErrorPassive, kBusOff, kStopped, kSleeping };
std::string_view ToString(CanState s);

// What SocketCanBus does when it sees the controller go bus-off.
enum class BusOffPolicy {
  kManual,       // bus_off() turns true; Send throws CanOperationError until TryRecover() succeeds
                 // or the controller reports CAN_ERR_RESTARTED (e.g. the kernel's restart-ms)
  kAutoRestart,  // the next Send first calls TryRecover() once; Send throws if that fails
};

struct SocketCanOptions {
  std::string interface = "can0";  // network interface name, 1..15 characters
  bool receive_own_messages = false;  // CAN_RAW_RECV_OWN_MSGS: see the frames this socket sent
  uint32_t error_mask = CanErrorMask::kDefault;  // error classes delivered by Receive (CAN_ERR_*)
  // Send: when the kernel's queue is full (ENOBUFS/EAGAIN), retry after 100 µs, 200 µs, 400 µs, …
  // until this total budget is spent, then throw CanOperationError. 0 = no retry. 0..10000 ms.
  std::chrono::milliseconds send_backoff_budget{50};
  std::chrono::microseconds send_backoff_initial{100};  // first retry delay, 1 µs..budget
  BusOffPolicy bus_off_policy = BusOffPolicy::kManual;
  // Allow Send() of error frames (frame.error). Only meaningful on a vcan, where tests inject
  // controller errors this way; a real controller would put a bogus frame on the wire.
  bool allow_error_frame_send = false;

  // Throws InputError naming the field and its accepted range.
  void Check() const;
};

class SocketCanBus final : public CanBus {
 public:
  using Options = SocketCanOptions;

  // Opens a CAN_RAW socket on options.interface. Throws CanInitError when this kernel has no
  // CAN support (EAFNOSUPPORT), the interface does not exist or is down, or a socket option
  // cannot be set; InputError for bad options.
  explicit SocketCanBus(Options options);
  ~SocketCanBus() override;

  std::string Name() const override { return options_.interface; }
  // Throws CanOperationError: closed, bus-off (see BusOffPolicy), interface down, queue full
  // past the back-off budget, or another write error (with its errno).
  void Send(const CanFrame& frame) override;
  // The socket; -1 once closed.
  int PollFd() const override { return fd_; }

  // Closes the socket. Send and Receive then throw CanOperationError; PollFd returns -1.
  void Close();
  bool closed() const { return fd_ < 0; }

  // True after an error frame with CAN_ERR_BUSOFF arrived, until a CAN_ERR_RESTARTED error frame
  // arrives or TryRecover() succeeds. Error frames are seen only as they are received, so
  // bus-off is noticed by the next Receive call.
  bool bus_off() const { return bus_off_.load(); }
  bool BusOff() const override { return bus_off_.load(); }
  // TryRecover() without throwing (for the halt sequence, which retries it).
  bool TryRestart(std::string* why) override;
  // Restarts the controller after bus-off with libsocketcan's can_do_restart (needs root or
  // CAP_NET_ADMIN and a real CAN controller with restart-ms 0; a vcan cannot be restarted).
  // Returns at once when the kernel says the controller is no longer bus-off. Throws
  // CanOperationError naming the interface, the errno and what to check.
  void TryRecover();
  // The controller state from the kernel (libsocketcan can_get_state), or nullopt when the
  // interface reports none (a vcan, or a kernel/driver without IFLA_CAN_STATE).
  std::optional<CanState> State() const;

  const Options& options() const { return options_; }
  // Send retries taken because the queue was full (for diagnostics).
  uint64_t send_retries() const { return send_retries_; }

 protected:
  std::optional<CanFrame> ReceiveRaw(std::chrono::nanoseconds timeout, bool* filtered) override;
  bool ApplyFilters(const std::vector<CanFilter>& filters) override;
  bool ApplyErrorMask(uint32_t mask) override;

 private:
  void ThrowIfClosed(const char* op) const;
  Options options_;
  int fd_ = -1;
  std::atomic<bool> bus_off_{false};
  std::atomic<uint64_t> send_retries_{0};
};

}  // namespace ngarig::fw
