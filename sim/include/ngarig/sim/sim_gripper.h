#pragma once
// The simulated gripper controller: the receiving side of the panel export (issue #8,
// docs/gripper-export.md) and the operator panel of the appliance (issue #9: a start button,
// a status display). A non-blocking state machine over fw::CanBus and an injectable fw::Clock,
// like the simulated drive: fed frames (OnFrame) and polled (Poll); `ngarig sim gripper` runs it
// as a process of its own.
//
// It verifies every frame (id, length, CRC-8 keyed by the transfer id, sequence counter within
// the window, message expected at that index, value ranges), acknowledges selectively, and when
// every frame of a transfer is in, checks the CRC-16 over the panel against PanelBegin/PanelEnd,
// decodes the panel and hands it to the store callback before acknowledging Stored.
#include <chrono>
#include <cstdint>
#include <functional>
#include <optional>
#include <vector>

#include "ngarig/firmware_iface/can_bus.h"
#include "ngarig/firmware_iface/clock.h"
#include "ngarig/firmware_iface/gripper_export.h"

namespace ngarig::sim {

struct SimGripperOptions {
  int node = 1;                               // gripper node 1..8 (fw::gripper::kMaxNode)
  std::chrono::milliseconds ack_delay{2};     // acknowledge at most this long after an accepted frame, 0..1000 ms
  int ack_every = 8;                          // acknowledge at once after this many in-order frames, 1..64
  // Throws fw::InputError naming the field and its range.
  void Check() const;
};

struct SimGripperStats {
  int frames = 0;           // frames of this node's panel messages seen
  int accepted = 0;         // new frames of the current transfer taken
  int duplicates = 0;       // frames already held (retransmissions, late Begin)
  int checksum_errors = 0;  // CRC-8 mismatches (corruption, or a frame of another transfer)
  int rejected = 0;         // bad length, value out of range, unexpected message or index, outside the window
  int without_transfer = 0; // axis or end frames before any PanelBegin
  int acks_sent = 0;
  int panels_stored = 0;
  int panels_rejected = 0;  // complete transfers whose CRC-16 or counts did not match
  int store_failures = 0;
  int starts_sent = 0;
  int status_frames = 0;    // RIG_STATUS frames decoded
};

class SimGripper {
 public:
  // Called with the verified panel; returns false when it could not be stored (the sender is
  // then told kStoreFailed). An empty function stores nothing and reports success.
  using StoreFn = std::function<bool(const fw::GripperPanel&)>;

  // bus and clock are not owned and must outlive the controller. Runs options.Check().
  SimGripper(fw::CanBus& bus, const fw::Clock& clock, SimGripperOptions options = {}, StoreFn store = {});

  // Feeds one received frame (any frame: others are ignored). Never throws for bad frames: they
  // are counted in stats(). Throws what bus.Send throws when acknowledging.
  void OnFrame(const fw::CanFrame& frame);
  // Sends a delayed acknowledgement when it is due.
  void Poll();
  // Drains bus.Receive(0) into OnFrame, then Poll().
  void Step();
  // Clock time of the next delayed acknowledgement, nullopt when none is pending.
  std::optional<std::chrono::nanoseconds> NextDeadline() const;

  // The last panel stored (decoded from the frames: the sender's panel, quantised).
  const std::optional<fw::GripperPanel>& panel() const { return panel_; }
  const SimGripperStats& stats() const { return stats_; }

  // Issue #9: the operator presses the panel's start (or abort) button: sends PANEL_START.
  void PressButton(fw::gripper::StartCommand command = fw::gripper::StartCommand::kStart, uint8_t button = 0);
  // The last RIG_STATUS received for this node (what the panel's display shows).
  const std::optional<fw::gripper::RigStatus>& status() const { return status_; }

 private:
  struct Transfer {
    fw::gripper::PanelBegin begin;
    int frame_count = 0;
    std::vector<std::optional<fw::CanFrame>> frames;  // by index
    int next_expected = 1;
    fw::gripper::AckStatus status = fw::gripper::AckStatus::kReceiving;
    bool complete = false;
  };
  void OnBegin(const fw::CanFrame& frame);
  void OnTransferFrame(const fw::CanFrame& frame, fw::gripper::Msg msg);
  void Complete();
  void SendAck();
  void NoteAccepted(bool in_order);

  fw::CanBus& bus_;
  const fw::Clock& clock_;
  SimGripperOptions options_;
  StoreFn store_;
  std::optional<Transfer> transfer_;
  std::optional<fw::GripperPanel> panel_;
  std::optional<fw::gripper::RigStatus> status_;
  int pending_ = 0;  // accepted frames not yet acknowledged
  std::optional<std::chrono::nanoseconds> ack_due_;
  uint8_t ack_counter_ = 0;
  uint8_t start_counter_ = 0;
  SimGripperStats stats_;
};

}  // namespace ngarig::sim
