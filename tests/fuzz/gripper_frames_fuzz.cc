// libFuzzer target: the gripper controller's frame handling (sim::SimGripper::OnFrame and the
// fw::gripper decoders) must never crash, hang or read out of bounds on any sequence of frames,
// and anything it stores must be a panel that passes fw::CheckPanel's ranges (to the resolution)
// and re-encodes to the frames that carried it.
//
// Input: records of 11 bytes: [selector] [dlc] [8 data bytes] [flags]. selector: bits 0..3 the
// message (0..15, 11..15 outside the protocol), bits 4..6 node - 1; flags bit 0: fix up the
// CRC-8 (key: the TransferId field for panel messages, as a real sender would, so the fuzzer gets
// past the checksum), bit 1: extended id, bit 2: RTR, bits 4..7: clock advance in ms.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <optional>

#include "ngarig/firmware_iface/can_bus.h"
#include "ngarig/firmware_iface/clock.h"
#include "ngarig/firmware_iface/gripper_export.h"
#include "ngarig/sim/sim_gripper.h"

namespace {

namespace gp = ngarig::fw::gripper;

class NullBus final : public ngarig::fw::CanBus {
 public:
  std::string Name() const override { return "fuzz"; }
  void Send(const ngarig::fw::CanFrame& f) override {
    // what the controller sends must decode as this node's ack
    gp::PanelAck a;
    if (gp::Decode(f, 1, &a) != gp::Verdict::kOk) std::abort();
  }

 protected:
  std::optional<ngarig::fw::CanFrame> ReceiveRaw(std::chrono::nanoseconds, bool*) override { return std::nullopt; }
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  NullBus bus;
  ngarig::fw::ManualClock clock;
  ngarig::sim::SimGripperOptions o;
  int stored = 0;
  ngarig::sim::SimGripper g(bus, clock, o, [&](const ngarig::fw::GripperPanel& p) {
    ++stored;
    try {
      ngarig::fw::CheckPanel(p);
    } catch (...) {
      std::abort();
    }
    const auto frames = gp::EncodeTransfer(p, 1, 0);
    if (frames.size() != static_cast<size_t>(gp::TransferFrameCount(static_cast<int>(p.axes.size())))) std::abort();
    return true;
  });
  for (size_t at = 0; at + 11 <= size; at += 11) {
    const uint8_t* r = data + at;
    const int msg = r[0] & 0x0F;
    const int node = ((r[0] >> 4) & 0x07) + 1;
    ngarig::fw::CanFrame f;
    f.id = gp::kIdBlockFirst + 8U * static_cast<uint32_t>(msg) + static_cast<uint32_t>(node - 1);
    f.dlc = static_cast<uint8_t>(r[1] % 9);
    for (size_t i = 0; i < 8; ++i) f.data[i] = r[2 + i];
    const uint8_t flags = r[10];
    f.extended = (flags & 0x02) != 0;
    f.rtr = (flags & 0x04) != 0;
    if ((flags & 0x01) && msg < gp::kMessageCount) {
      const bool keyed = msg <= static_cast<int>(gp::Msg::kPanelAck) || msg == static_cast<int>(gp::Msg::kAxisGrasp);
      uint8_t key = keyed ? f.data[1] : 0;  // TransferId of Begin/End/Ack
      // Axis frames carry no key: take it from the dlc byte.
      if (gp::MessagePart(static_cast<gp::Msg>(msg)) >= 0) key = r[1];
      f.data[7] = gp::FrameCrc(f.id, key, f.data);
    }
    g.OnFrame(f);
    // Every decoder on the same frame.
    gp::PanelBegin b;
    gp::PanelEnd e;
    gp::PanelAck a;
    gp::PanelStart s;
    gp::RigStatus st;
    ngarig::fw::AxisRecord rec;
    int part = 0;
    uint8_t seq = 0;
    (void)gp::Decode(f, node, &b);
    (void)gp::Decode(f, node, &e);
    (void)gp::Decode(f, node, &a);
    (void)gp::Decode(f, node, &s);
    (void)gp::Decode(f, node, &st);
    (void)gp::DecodeAxisPart(f, node, r[1], &rec, &part, &seq);
    clock.Advance(std::chrono::milliseconds(flags >> 4));
    g.Poll();
  }
  if (stored != g.stats().panels_stored) std::abort();
  return 0;
}
