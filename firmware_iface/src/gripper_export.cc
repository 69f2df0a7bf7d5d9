// The panel sender: a windowed transfer with selective acknowledgement and retransmission
// (docs/gripper-export.md). Non-blocking; time comes from the injected Clock.
#include "ngarig/firmware_iface/gripper_export.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>

#include "ngarig/firmware_iface/error.h"

namespace ngarig::fw {

using namespace std::chrono_literals;

void GripperExportOptions::Check() const {
  auto bad = [](const std::string& what) { throw InputError("gripper export options: " + what); };
  if (node < 1 || node > gripper::kMaxNode) bad(fmt::format("node = {} is outside 1..{}", node, gripper::kMaxNode));
  if (retransmit_timeout < 1ms || retransmit_timeout.count() > kMaxRetransmitMs)
    bad(fmt::format("retransmit_timeout = {} ms is outside 1..{} ms", retransmit_timeout.count(), kMaxRetransmitMs));
  if (max_tries < 1 || max_tries > kMaxTries) bad(fmt::format("max_tries = {} is outside 1..{}", max_tries, kMaxTries));
  if (window < 1 || window > gripper::kMaxWindow)
    bad(fmt::format("window = {} is outside 1..{}", window, gripper::kMaxWindow));
  if (timeout < 1ms || timeout.count() > kMaxTimeoutMs)
    bad(fmt::format("timeout = {} ms is outside 1..{} ms", timeout.count(), kMaxTimeoutMs));
  if (transfer_id < -1 || transfer_id > 255) bad(fmt::format("transfer_id = {} is outside -1..255", transfer_id));
  if (max_attempts < 1 || max_attempts > kMaxAttempts)
    bad(fmt::format("max_attempts = {} is outside 1..{}", max_attempts, kMaxAttempts));
}

GripperExporter::GripperExporter(CanBus& bus, const Clock& clock, const GripperPanel& panel,
                                 GripperExportOptions options)
    : bus_(bus), clock_(clock), panel_(panel), options_(options) {
  options_.Check();
  CheckPanel(panel_);
  uint8_t id = 0;
  if (options_.transfer_id >= 0) {
    id = static_cast<uint8_t>(options_.transfer_id);
  } else {
    // Different runs (clock) and different panels get different ids, so a controller that kept
    // an unfinished transfer does not mistake a new one for it.
    const auto frames = gripper::EncodeTransfer(panel_, options_.node, 0);
    const uint16_t crc = gripper::PanelCrc(std::span<const CanFrame>(frames).subspan(1, frames.size() - 2));
    const auto us = static_cast<uint64_t>(clock_.Now().count() / 1000);
    id = static_cast<uint8_t>((us ^ (us >> 8) ^ crc ^ (crc >> 8)) & 0xFF);
  }
  StartTransfer(id);
  stats_.attempts = 1;
}

void GripperExporter::StartTransfer(uint8_t transfer_id) {
  transfer_id_ = transfer_id;
  frames_ = gripper::EncodeTransfer(panel_, options_.node, transfer_id_);
  slots_.assign(frames_.size(), Slot{});
  next_expected_ = 0;
  stats_.frames_in_transfer = static_cast<int>(frames_.size());
}

void GripperExporter::Send(int index, std::chrono::nanoseconds now) {
  Slot& s = slots_[static_cast<size_t>(index)];
  bus_.Send(frames_[static_cast<size_t>(index)]);
  ++s.tries;
  s.last_sent = now;
  s.serial = ++serial_;
  s.fast_resend = false;
  ++stats_.frames_sent;
}

void GripperExporter::Poll() {
  if (done_) return;
  const auto now = clock_.Now();
  if (!started_) {
    started_ = true;
    start_ = now;
  }
  if (now - start_ > options_.timeout)
    throw CanTimeoutError(
        fmt::format("gripper export to node {} on {}: not finished after {} ms ({} of {} frames acknowledged)",
                    options_.node, bus_.Name(), options_.timeout.count(), next_expected_, frames_.size()),
        "check that the gripper controller is on this bus and set to this node, or raise the timeout");
  const int n = static_cast<int>(frames_.size());
  const int end = std::min(n, next_expected_ + options_.window + 1);
  for (int k = next_expected_; k < end; ++k) {
    Slot& s = slots_[static_cast<size_t>(k)];
    if (s.acked) continue;
    if (s.tries > 0 && !s.fast_resend && now - s.last_sent < options_.retransmit_timeout) continue;
    if (s.tries >= options_.max_tries) {
      const gripper::Msg m = gripper::ExpectedMessage(k, static_cast<int>(panel_.axes.size()));
      throw CanTimeoutError(
          fmt::format("gripper controller node {} on {} did not acknowledge frame {} ({}, id 0x{:03X}) after {} sends "
                      "{} ms apart",
                      options_.node, bus_.Name(), k, gripper::Spec(m).name, frames_[static_cast<size_t>(k)].id,
                      s.tries, options_.retransmit_timeout.count()),
          fmt::format("check that the gripper controller is powered, on this bus and set to node {} (simulated: "
                      "`ngarig sim gripper --can {} --node {}`), and the bus's bitrate and termination",
                      options_.node, bus_.Name(), options_.node));
    }
    if (s.tries > 0) ++stats_.retransmissions;
    Send(k, now);
  }
}

void GripperExporter::OnFrame(const CanFrame& frame) {
  gripper::PanelAck a;
  const gripper::Verdict v = gripper::Decode(frame, options_.node, &a);
  if (v == gripper::Verdict::kOtherId) return;
  if (v != gripper::Verdict::kOk || a.transfer_id != transfer_id_ || done_) {
    ++stats_.acks_ignored;
    return;
  }
  ++stats_.acks_received;
  if (a.status == gripper::AckStatus::kStoreFailed)
    throw CanOperationError(
        fmt::format("gripper controller node {} on {} received the panel but could not store it", options_.node,
                    bus_.Name()),
        "check the controller's storage (simulated: that the --store file of `ngarig sim gripper` is writable)");
  if (a.status == gripper::AckStatus::kRejected) {
    if (stats_.attempts >= options_.max_attempts)
      throw CanOperationError(
          fmt::format("gripper controller node {} on {} rejected the panel {} time(s): its CRC-16 over the frames "
                      "received did not match",
                      options_.node, bus_.Name(), stats_.attempts),
          "frames are being corrupted on the bus undetected by their CRC-8: check the wiring and termination");
    spdlog::warn("gripper export: node {} rejected transfer {} (panel CRC mismatch); sending it again as {}",
                 options_.node, transfer_id_, static_cast<uint8_t>(transfer_id_ + 1));
    ++stats_.attempts;
    StartTransfer(static_cast<uint8_t>(transfer_id_ + 1));
    return;
  }
  const int n = static_cast<int>(frames_.size());
  const int ne = std::min(a.next_expected, n);
  uint64_t newest = 0;  // the latest send among the frames this ack newly acknowledges
  auto ack = [&](int k) {
    Slot& s = slots_[static_cast<size_t>(k)];
    if (!s.acked && s.tries > 0) {
      s.acked = true;
      newest = std::max(newest, s.serial);
    }
  };
  for (int k = next_expected_; k < ne; ++k) ack(k);
  for (int b = 0; b < gripper::kMaxWindow; ++b)
    if ((a.received_mask >> b) & 1U) {
      const int k = ne + 1 + b;
      if (k < n) ack(k);
    }
  next_expected_ = std::max(next_expected_, ne);
  while (next_expected_ < n && slots_[static_cast<size_t>(next_expected_)].acked) ++next_expected_;
  // A frame sent before one that has now been acknowledged was most likely lost: resend it at the
  // next Poll instead of waiting for its timeout (once per send).
  const int end = std::min(n, next_expected_ + options_.window + 1);
  for (int k = next_expected_; k < end; ++k) {
    Slot& s = slots_[static_cast<size_t>(k)];
    if (!s.acked && s.tries > 0 && s.serial < newest) s.fast_resend = true;
  }
  if (a.status == gripper::AckStatus::kStored && a.next_expected >= n) {
    done_ = true;
    stats_.elapsed = clock_.Now() - start_;
  }
}

void GripperExporter::Step() {
  while (auto f = bus_.Receive(std::chrono::nanoseconds{0})) OnFrame(*f);
  Poll();
}

std::chrono::nanoseconds GripperExporter::NextDeadline() const {
  const auto now = clock_.Now();
  if (done_ || !started_) return now;
  auto next = start_ + std::chrono::duration_cast<std::chrono::nanoseconds>(options_.timeout) + 1ns;
  const int n = static_cast<int>(frames_.size());
  const int end = std::min(n, next_expected_ + options_.window + 1);
  for (int k = next_expected_; k < end; ++k) {
    const Slot& s = slots_[static_cast<size_t>(k)];
    if (s.acked) continue;
    if (s.tries == 0 || s.fast_resend) return now;
    next = std::min(next, s.last_sent + std::chrono::duration_cast<std::chrono::nanoseconds>(options_.retransmit_timeout));
  }
  return next;
}

GripperExportStats ExportPanel(CanBus& bus, const Clock& clock, const GripperPanel& panel,
                               const GripperExportOptions& options, std::chrono::nanoseconds poll) {
  GripperExporter ex(bus, clock, panel, options);
  ex.Poll();
  while (!ex.done()) {
    const auto wait = std::clamp(ex.NextDeadline() - clock.Now(), std::chrono::nanoseconds{0}, poll);
    if (auto f = bus.Receive(wait)) {
      ex.OnFrame(*f);
      while (!ex.done())
        if (auto g = bus.Receive(std::chrono::nanoseconds{0})) ex.OnFrame(*g); else break;
    }
    ex.Poll();
  }
  return ex.stats();
}

}  // namespace ngarig::fw
