// The simulated gripper controller: receives, verifies and stores the panel (docs/gripper-export.md).
#include "ngarig/sim/sim_gripper.h"

#include <spdlog/spdlog.h>

#include <string>

#include "ngarig/firmware_iface/error.h"

namespace ngarig::sim {

namespace gp = fw::gripper;

void SimGripperOptions::Check() const {
  if (node < 1 || node > gp::kMaxNode)
    throw fw::InputError("sim gripper options: node = " + std::to_string(node) + " is outside 1..8");
  if (ack_delay.count() < 0 || ack_delay.count() > 1000)
    throw fw::InputError("sim gripper options: ack_delay = " + std::to_string(ack_delay.count()) +
                         " ms is outside 0..1000 ms");
  if (ack_every < 1 || ack_every > 64)
    throw fw::InputError("sim gripper options: ack_every = " + std::to_string(ack_every) + " is outside 1..64");
}

SimGripper::SimGripper(fw::CanBus& bus, const fw::Clock& clock, SimGripperOptions options, StoreFn store)
    : bus_(bus), clock_(clock), options_(options), store_(std::move(store)) {
  options_.Check();
}

void SimGripper::OnFrame(const fw::CanFrame& frame) {
  if (frame.extended || frame.error || frame.rtr) return;
  const auto id = gp::ParseId(frame.id);
  if (!id || id->second != options_.node) return;
  switch (id->first) {
    case gp::Msg::kPanelBegin:
      ++stats_.frames;
      OnBegin(frame);
      break;
    case gp::Msg::kAxisPosition:
    case gp::Msg::kAxisDirection:
    case gp::Msg::kAxisApproach:
    case gp::Msg::kAxisQuality:
    case gp::Msg::kAxisChecks:
    case gp::Msg::kAxisGrasp:
    case gp::Msg::kPanelEnd:
      ++stats_.frames;
      OnTransferFrame(frame, id->first);
      break;
    case gp::Msg::kRigStatus: {
      gp::RigStatus s;
      if (gp::Decode(frame, options_.node, &s) == gp::Verdict::kOk) {
        status_ = s;
        ++stats_.status_frames;
      }
      break;
    }
    default:
      break;  // our own kinds of frames (acks, start) from elsewhere
  }
}

void SimGripper::OnBegin(const fw::CanFrame& frame) {
  gp::PanelBegin b;
  const gp::Verdict v = gp::Decode(frame, options_.node, &b);
  if (v != gp::Verdict::kOk) {
    ++(v == gp::Verdict::kBadChecksum ? stats_.checksum_errors : stats_.rejected);
    return;
  }
  if (transfer_ && transfer_->begin == b) {  // a retransmitted Begin: the sender missed our ack
    ++stats_.duplicates;
    SendAck();
    return;
  }
  Transfer t;
  t.begin = b;
  t.frame_count = gp::TransferFrameCount(b.axis_count);
  t.frames.resize(static_cast<size_t>(t.frame_count));
  t.frames[0] = frame;
  t.next_expected = 1;
  transfer_ = std::move(t);
  pending_ = 0;
  ack_due_.reset();
  ++stats_.accepted;
  spdlog::debug("sim gripper: transfer {} of {} axes begins", b.transfer_id, b.axis_count);
  SendAck();
}

void SimGripper::OnTransferFrame(const fw::CanFrame& frame, gp::Msg msg) {
  if (!transfer_) {
    ++stats_.without_transfer;
    return;
  }
  Transfer& t = *transfer_;
  uint8_t seq = 0;
  gp::Verdict v;
  if (msg == gp::Msg::kPanelEnd) {
    gp::PanelEnd e;
    v = gp::Decode(frame, options_.node, &e);
    if (v == gp::Verdict::kOk && (e.transfer_id != t.begin.transfer_id || e.axis_count != t.begin.axis_count ||
                                  e.panel_crc != t.begin.panel_crc))
      v = gp::Verdict::kBadValue;  // the end of another transfer
    seq = e.seq;
  } else {
    fw::AxisRecord scratch;
    int part = 0;
    v = gp::DecodeAxisPart(frame, options_.node, t.begin.transfer_id, &scratch, &part, &seq);
  }
  if (v != gp::Verdict::kOk) {
    ++(v == gp::Verdict::kBadChecksum ? stats_.checksum_errors : stats_.rejected);
    return;
  }
  // The sequence counter is the frame index mod 256; the sender's window is far smaller than
  // 128, so the distance from NextExpected tells new frames (0..window) from old ones.
  const int d = (seq - (t.next_expected & 0xFF)) & 0xFF;
  if (d >= 128) {
    ++stats_.duplicates;
    SendAck();
    return;
  }
  const int index = t.next_expected + d;
  if (index >= t.frame_count || d > gp::kMaxWindow || gp::ExpectedMessage(index, t.begin.axis_count) != msg) {
    ++stats_.rejected;
    return;
  }
  auto& slot = t.frames[static_cast<size_t>(index)];
  if (slot) {
    ++stats_.duplicates;
    SendAck();
    return;
  }
  slot = frame;
  ++stats_.accepted;
  const bool in_order = index == t.next_expected;
  while (t.next_expected < t.frame_count && t.frames[static_cast<size_t>(t.next_expected)]) ++t.next_expected;
  if (t.next_expected == t.frame_count) {
    Complete();
    SendAck();
    return;
  }
  NoteAccepted(in_order);
}

void SimGripper::NoteAccepted(bool in_order) {
  if (!in_order) {  // a gap: tell the sender at once what is missing
    SendAck();
    return;
  }
  ++pending_;
  if (pending_ >= options_.ack_every || options_.ack_delay.count() == 0) {
    SendAck();
  } else if (!ack_due_) {
    ack_due_ = clock_.Now() + std::chrono::duration_cast<std::chrono::nanoseconds>(options_.ack_delay);
  }
}

void SimGripper::Complete() {
  Transfer& t = *transfer_;
  t.complete = true;
  std::vector<fw::CanFrame> axis_frames;
  for (int k = 1; k + 1 < t.frame_count; ++k) axis_frames.push_back(*t.frames[static_cast<size_t>(k)]);
  if (gp::PanelCrc(axis_frames) != t.begin.panel_crc) {
    t.status = gp::AckStatus::kRejected;
    ++stats_.panels_rejected;
    spdlog::warn("sim gripper: transfer {} rejected: the panel CRC-16 does not match", t.begin.transfer_id);
    return;
  }
  fw::GripperPanel p;
  p.frame = t.begin.frame;
  p.axes.resize(static_cast<size_t>(t.begin.axis_count));
  for (size_t k = 0; k < axis_frames.size(); ++k) {
    int part = 0;
    uint8_t seq = 0;
    gp::DecodeAxisPart(axis_frames[k], options_.node, t.begin.transfer_id, &p.axes[k / gp::kFramesPerAxis], &part,
                       &seq);
  }
  bool ok = true;
  try {
    ok = store_ ? store_(p) : true;
  } catch (const std::exception& e) {
    spdlog::error("sim gripper: storing the panel failed: {}", e.what());
    ok = false;
  }
  if (!ok) {
    t.status = gp::AckStatus::kStoreFailed;
    ++stats_.store_failures;
    return;
  }
  t.status = gp::AckStatus::kStored;
  panel_ = std::move(p);
  ++stats_.panels_stored;
  spdlog::info("sim gripper: stored a panel of {} axes (transfer {}, {} frames, {} duplicates, {} checksum errors)",
               t.begin.axis_count, t.begin.transfer_id, t.frame_count, stats_.duplicates, stats_.checksum_errors);
}

void SimGripper::SendAck() {
  if (!transfer_) return;
  const Transfer& t = *transfer_;
  gp::PanelAck a;
  a.counter = ack_counter_++;
  a.transfer_id = t.begin.transfer_id;
  a.next_expected = t.next_expected;
  for (int b = 0; b < gp::kMaxWindow; ++b) {
    const int k = t.next_expected + 1 + b;
    if (k < t.frame_count && t.frames[static_cast<size_t>(k)]) a.received_mask |= static_cast<uint16_t>(1U << b);
  }
  a.status = t.status;
  pending_ = 0;
  ack_due_.reset();
  bus_.Send(gp::Encode(a, options_.node));
  ++stats_.acks_sent;
}

void SimGripper::Poll() {
  if (ack_due_ && clock_.Now() >= *ack_due_) SendAck();
}

void SimGripper::Step() {
  while (auto f = bus_.Receive(std::chrono::nanoseconds{0})) OnFrame(*f);
  Poll();
}

std::optional<std::chrono::nanoseconds> SimGripper::NextDeadline() const { return ack_due_; }

void SimGripper::PressButton(gp::StartCommand command, uint8_t button) {
  gp::PanelStart s;
  s.counter = start_counter_++;
  s.command = command;
  s.button = button;
  bus_.Send(gp::Encode(s, options_.node));
  ++stats_.starts_sent;
}

}  // namespace ngarig::sim
