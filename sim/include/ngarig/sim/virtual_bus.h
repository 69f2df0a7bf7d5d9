#pragma once
// An in-process CAN bus: any number of participants join a channel by name; a frame sent by
// one is delivered to every other participant (not back to the sender), each with a bounded
// receive queue (a full queue drops the new frame and counts an overrun, as a CAN controller
// does). Channels live in a process-wide registry and disappear with their last participant;
// tests check that the registry is empty after each test.
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "ngarig/firmware_iface/can_bus.h"

namespace ngarig::sim {

struct VirtualBusOptions {
  size_t queue_capacity = 1024;  // frames per participant before overruns
  void Check() const;
};

class VirtualChannel;

class VirtualBus final : public fw::CanBus {
 public:
  // Joins (or creates) the channel `channel`.
  explicit VirtualBus(const std::string& channel, VirtualBusOptions options = {});
  ~VirtualBus() override;

  std::string Name() const override;
  void Send(const fw::CanFrame& frame) override;
  // Frames dropped because this participant's queue was full.
  size_t overruns() const;
  size_t queued() const;

 protected:
  std::optional<fw::CanFrame> ReceiveRaw(std::chrono::nanoseconds timeout, bool* filtered) override;

 private:
  friend class VirtualChannel;
  void Deliver(const fw::CanFrame& frame);

  std::shared_ptr<VirtualChannel> channel_;
  VirtualBusOptions options_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::deque<fw::CanFrame> queue_;
  size_t overruns_ = 0;
};

// The registry of live channels (for leak checks and diagnostics).
std::vector<std::string> LiveVirtualChannels();

}  // namespace ngarig::sim
