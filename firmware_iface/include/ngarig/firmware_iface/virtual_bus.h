#pragma once
// An in-process CAN bus: any number of participants join a channel by name; a frame sent by
// one is delivered to every other participant (not back to the sender), each with a bounded
// receive queue (a full queue drops the new frame and counts an overrun, as a CAN controller
// does). Channels live in a process-wide registry and disappear with their last participant;
// tests check that the registry is empty after each test.
//
// Fault injection (VirtualBusFaults) acts on the frames a participant receives: each
// participant can lose, delay, reorder or corrupt what it receives, from its own seeded RNG,
// so a run with the same seed and the same traffic is reproducible. Delays are measured on an
// injectable fw::Clock (a ManualClock makes them deterministic). See docs/can-transport.md.
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "ngarig/firmware_iface/can_bus.h"
#include "ngarig/firmware_iface/clock.h"

namespace ngarig::fw {

// Faults applied to the frames one participant receives. Error frames (CAN_ERR_*) are never
// dropped, delayed, reordered or corrupted: the "controller" produces them.
struct VirtualBusFaults {
  double drop_rate = 0.0;               // probability a received frame is lost, 0..1
  std::chrono::nanoseconds delay{0};    // a frame becomes receivable this long after Send, 0..60 s
  std::chrono::nanoseconds jitter{0};   // plus a uniform extra delay in [0, jitter], 0..60 s;
                                        // frames never overtake each other (FIFO is kept)
  double reorder_rate = 0.0;            // probability a frame swaps places with the next one, 0..1
                                        // (released unswapped if the receiver drains the queue first,
                                        // or if the next one has the same identifier: CAN keeps one
                                        // identifier's frames in order)
  double corrupt_rate = 0.0;            // probability one payload bit is flipped (DLC kept; frames
                                        // without payload are left alone), 0..1
  bool bus_off = false;                 // the participant's controller is bus-off: its Send throws
                                        // CanOperationError "bus-off", it receives no data frames,
                                        // and it gets a CAN_ERR_BUSOFF error frame on entering
                                        // (CAN_ERR_RESTARTED on leaving)
  uint64_t seed = 1;                    // seed of this participant's fault RNG (std::mt19937_64)

  // Throws fw::InputError naming the field and its range.
  void Check() const;
  bool any() const { return drop_rate > 0 || delay.count() > 0 || jitter.count() > 0 || reorder_rate > 0 ||
                            corrupt_rate > 0 || bus_off; }
  bool operator==(const VirtualBusFaults&) const = default;

  // Reads a JSON object with any of the keys drop_rate, delay_ms, jitter_ms, reorder_rate,
  // corrupt_rate (numbers), bus_off (boolean), seed (non-negative integer); missing keys keep
  // their defaults. Throws fw::InputError for invalid JSON, an unknown key (named), a wrong type
  // or a value out of range.
  static VirtualBusFaults FromJson(const std::string& json);
  // The JSON object FromJson reads (every key).
  std::string ToJson() const;
};

struct VirtualBusOptions {
  size_t queue_capacity = 1024;  // frames per participant before overruns, 1..1048576
  VirtualBusFaults faults;       // faults on what this participant receives (none by default)
  // Time base of the injected delays; nullptr = a steady clock. Not owned: must outlive the bus.
  const fw::Clock* clock = nullptr;
  void Check() const;
};

// Counts of injected faults at one participant.
struct VirtualBusFaultStats {
  size_t dropped = 0;    // lost to drop_rate or because the participant was bus-off
  size_t delayed = 0;
  size_t reordered = 0;  // swaps done
  size_t corrupted = 0;
};

class VirtualChannel;

class VirtualBus final : public fw::CanBus {
 public:
  // Joins (or creates) the channel `channel`.
  explicit VirtualBus(const std::string& channel, VirtualBusOptions options = {});
  ~VirtualBus() override;

  std::string Name() const override;
  // Throws CanOperationError when closed or bus-off, InputError for a DLC above 8.
  void Send(const fw::CanFrame& frame) override;
  // An eventfd that is readable while frames are queued (including ones whose injected delay
  // has not passed yet: Receive(0) may still return nullopt); -1 once closed.
  int PollFd() const override;

  // Leaves the channel. Send and Receive then throw CanOperationError; PollFd returns -1.
  void Close();
  bool closed() const;

  // Replaces this participant's faults (checked) and reseeds its RNG with faults.seed.
  void SetFaults(const VirtualBusFaults& faults);
  VirtualBusFaults faults() const;
  // Puts every participant of this channel into (or out of) bus-off, as a shorted bus would:
  // each gets the CAN_ERR_BUSOFF (CAN_ERR_RESTARTED) error frame and each Send throws.
  void SetChannelBusOff(bool bus_off);
  bool bus_off() const;
  bool BusOff() const override { return bus_off(); }
  // A virtual controller cannot be restarted: the bus-off lasts until the fault is cleared
  // (like a shorted bus with the kernel's restart-ms: the controller recovers once the bus does).
  bool TryRestart(std::string* why) override {
    if (!bus_off()) return true;
    if (why) *why = "virtual bus " + Name() + " is bus-off until the injected fault clears";
    return false;
  }
  VirtualBusFaultStats fault_stats() const;

  // Frames dropped because this participant's queue was full.
  size_t overruns() const;
  // Frames waiting, including those not yet due.
  size_t queued() const;

 protected:
  std::optional<fw::CanFrame> ReceiveRaw(std::chrono::nanoseconds timeout, bool* filtered) override;

 private:
  friend class VirtualChannel;
  struct Pending {
    fw::CanFrame frame;
    std::chrono::nanoseconds due;
  };
  void Deliver(const fw::CanFrame& frame);
  void SetChannelBusOffFromChannel(bool bus_off);
  // The helpers below expect mu_ held.
  void PushLocked(Pending p);
  void UpdatePollFdLocked();
  void BusOffChangedLocked(bool was_bus_off);
  bool BusOffLocked() const { return faults_.bus_off || channel_bus_off_; }
  double UniformLocked();

  std::string channel_name_;
  std::shared_ptr<VirtualChannel> channel_;
  size_t queue_capacity_;
  const fw::Clock* clock_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Pending> queue_;
  std::optional<Pending> held_;  // a frame waiting to be swapped with the next one
  std::chrono::nanoseconds last_due_{0};
  VirtualBusFaults faults_;
  bool channel_bus_off_ = false;
  std::mt19937_64 rng_;
  VirtualBusFaultStats stats_;
  size_t overruns_ = 0;
  int event_fd_ = -1;
  bool signalled_ = false;
  bool closed_ = false;
};

// The registry of live channels (for leak checks and diagnostics).
std::vector<std::string> LiveVirtualChannels();

}  // namespace ngarig::fw
