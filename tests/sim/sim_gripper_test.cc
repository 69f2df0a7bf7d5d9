// The panel export end to end on the virtual bus: fw::GripperExporter (master) and
// sim::SimGripper (controller), deterministic (ManualClock, fixed seeds), with the virtual bus's
// fault injection (drop, delay, reorder, corrupt) to exercise retransmission and checksum
// rejection; the issue #9 start button and status frames.
#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <random>
#include <string>

#include "ngarig/firmware_iface/clock.h"
#include "ngarig/firmware_iface/error.h"
#include "ngarig/firmware_iface/gripper_export.h"
#include "ngarig/sim/sim_gripper.h"
#include "ngarig/firmware_iface/virtual_bus.h"
#include "ngarig/test/support.h"
#include "ngarig/test/virtual_bus_checks.h"

namespace ngarig::sim {
namespace {

using fw::VirtualBus;
using fw::VirtualBusFaults;
using fw::VirtualBusOptions;

using namespace std::chrono_literals;
namespace gp = fw::gripper;

const test::PostTestCheck kNoLeakedBuses("virtual CAN buses", test::VirtualBusesStillOpen);

// A panel of n axes from test::Rng(salt), or from a generator seeded with salt alone (fixed).
fw::GripperPanel Panel(int n, uint64_t salt, bool fixed = false) {
  auto rng = fixed ? std::mt19937_64(salt) : test::Rng(salt);
  std::uniform_real_distribution<double> pos(-0.8, 0.8), u(-1, 1), unit01(0, 1);
  fw::GripperPanel p;
  for (int i = 0; i < n; ++i) {
    fw::AxisRecord r;
    r.rank = i + 1;
    for (auto& c : r.position_m) c = pos(rng);
    std::array<double, 3> a{u(rng), u(rng), u(rng)};
    const double na = std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    for (auto& c : a) c /= na;
    r.axis = a;
    // an approach perpendicular to the axis
    std::array<double, 3> b{-a[1], a[0], 0};
    const double nb = std::sqrt(b[0] * b[0] + b[1] * b[1]);
    for (auto& c : b) c /= nb;
    r.approach = b;
    r.width_m = 0.1 * unit01(rng);
    r.score_m2 = 0.01 * unit01(rng);
    r.eigen_gap = unit01(rng);
    r.segment_length_m = 0.2 * unit01(rng);
    r.worst_contact_angle_deg = 30 * unit01(rng);
    r.passed = r.contacts_found = r.force_closure = r.width_ok = r.plate_clear = (i % 2 == 0);
    r.ill_defined = (i % 3 == 2);
    r.epsilon = r.force_closure ? 0.2 * unit01(rng) : 0.0;
    r.rank_weight = r.ill_defined ? 0.5 + 0.4 * unit01(rng) : 1.0;
    p.axes.push_back(r);
  }
  return p;
}

struct Rig {
  explicit Rig(const std::string& channel, VirtualBusFaults to_gripper = {}, VirtualBusFaults to_master = {},
               SimGripperOptions go = {}, SimGripper::StoreFn store = {})
      : master_bus(channel, Options(to_master)), gripper_bus(channel, Options(to_gripper)),
        gripper(gripper_bus, clock, go, std::move(store)) {}
  VirtualBusOptions Options(VirtualBusFaults f) {
    VirtualBusOptions o;
    o.faults = f;
    o.clock = &clock;
    return o;
  }
  // Steps both sides in 100 us of simulated time until the exporter is done (or throws).
  void Run(fw::GripperExporter& ex, std::chrono::nanoseconds limit = 60s) {
    const auto end = clock.Now() + limit;
    while (!ex.done()) {
      ex.Step();
      gripper.Step();
      clock.Advance(100us);
      ASSERT_LT(clock.Now(), end) << "no end to the transfer";
    }
    // let the last acks drain so nothing is left in the queues
    for (int i = 0; i < 50; ++i) {
      gripper.Step();
      clock.Advance(100us);
    }
  }
  fw::ManualClock clock;
  VirtualBus master_bus, gripper_bus;
  SimGripper gripper;
};

TEST(SimGripper, CleanTransferStoresTheQuantisedPanel) {
  const fw::GripperPanel panel = Panel(6, 1);
  int stored_calls = 0;
  fw::GripperPanel stored;
  Rig rig("gripper-clean", {}, {}, {}, [&](const fw::GripperPanel& p) {
    ++stored_calls;
    stored = p;
    return true;
  });
  fw::GripperExportOptions o;
  o.transfer_id = 7;
  fw::GripperExporter ex(rig.master_bus, rig.clock, panel, o);
  rig.Run(ex);
  ASSERT_TRUE(ex.done());
  EXPECT_EQ(stored_calls, 1);
  EXPECT_EQ(stored, fw::QuantisePanel(panel));
  ASSERT_TRUE(rig.gripper.panel());
  EXPECT_EQ(*rig.gripper.panel(), stored);
  EXPECT_EQ(fw::PanelToJsonLines(stored), fw::PanelToJsonLines(panel));
  const auto& s = ex.stats();
  EXPECT_EQ(s.frames_in_transfer, 38);  // 2 + 6 x 6
  EXPECT_EQ(s.frames_sent, 38);  // no retransmission on a clean bus
  EXPECT_EQ(s.retransmissions, 0);
  const auto& g = rig.gripper.stats();
  EXPECT_EQ(g.accepted, 38);
  EXPECT_EQ(g.duplicates, 0);
  EXPECT_EQ(g.checksum_errors, 0);
  EXPECT_EQ(g.panels_stored, 1);
  EXPECT_EQ(g.acks_sent, s.acks_received);
  EXPECT_LE(g.acks_sent, 8);  // Begin, every 8 frames, End: far fewer acks than frames
  std::cout << "[figures] clean 6-axis panel: " << s.frames_sent << " frames + " << g.acks_sent << " acks, "
            << std::chrono::duration<double, std::milli>(s.elapsed).count() << " ms simulated\n";
}

struct FaultCase {
  const char* name;
  VirtualBusFaults to_gripper, to_master;
};

TEST(SimGripper, TransfersSurviveDropDelayReorderAndCorruption) {
  auto f = [](double drop, double reorder, double corrupt, std::chrono::nanoseconds delay, uint64_t seed) {
    VirtualBusFaults x;
    x.drop_rate = drop;
    x.reorder_rate = reorder;
    x.corrupt_rate = corrupt;
    x.delay = delay;
    x.jitter = delay;
    x.seed = seed;
    return x;
  };
  const FaultCase cases[] = {
      {"drop10", f(0.1, 0, 0, 0ms, 11), f(0.1, 0, 0, 0ms, 12)},
      {"drop30", f(0.3, 0, 0, 0ms, 13), f(0.3, 0, 0, 0ms, 14)},
      {"reorder", f(0, 0.3, 0, 0ms, 15), f(0, 0.3, 0, 0ms, 16)},
      {"corrupt", f(0, 0, 0.1, 0ms, 17), f(0, 0, 0.1, 0ms, 18)},
      {"delay", f(0, 0, 0, 20ms, 19), f(0, 0, 0, 20ms, 20)},
      {"everything", f(0.1, 0.1, 0.05, 5ms, 21), f(0.1, 0.1, 0.05, 5ms, 22)},
  };
  for (const auto& c : cases) {
    for (uint64_t run = 0; run < 5; ++run) {
      SCOPED_TRACE(std::string(c.name) + " run " + std::to_string(run));
      FaultCase fc = c;
      fc.to_gripper.seed += 100 * run + test::Seed();
      fc.to_master.seed += 100 * run + test::Seed();
      const fw::GripperPanel panel = Panel(6, 10 + run);
      Rig rig(std::string("gripper-") + c.name, fc.to_gripper, fc.to_master);
      fw::GripperExportOptions o;
      o.transfer_id = static_cast<int>(run);
      o.max_tries = 50;
      fw::GripperExporter ex(rig.master_bus, rig.clock, panel, o);
      rig.Run(ex);
      ASSERT_TRUE(ex.done());
      ASSERT_TRUE(rig.gripper.panel());
      EXPECT_EQ(*rig.gripper.panel(), fw::QuantisePanel(panel));
      const auto& s = ex.stats();
      const auto& g = rig.gripper.stats();
      const auto& fs = rig.gripper_bus.fault_stats();
      if (c.to_gripper.drop_rate > 0 && fs.dropped > 0) {
        EXPECT_GT(s.retransmissions, 0);
      }
      if (fs.corrupted > 0) {
        EXPECT_GT(g.checksum_errors + g.rejected, 0);  // caught, and the stored panel above is intact
      }
      if (run == 0 || std::string(c.name) == "drop10")
        std::cout << "[figures] " << c.name << " run " << run << ": " << s.frames_sent << " frames ("
                  << s.retransmissions << " retransmitted), " << g.acks_sent << " acks, dropped " << fs.dropped
                  << "/" << rig.master_bus.fault_stats().dropped << ", corrupted " << fs.corrupted << ", "
                  << std::chrono::duration<double, std::milli>(s.elapsed).count() << " ms simulated\n";
    }
  }
}

TEST(SimGripper, LargePanelWrapsTheSequenceCounter) {
  const fw::GripperPanel panel = Panel(100, 3);  // 602 frames: the 8-bit counter wraps
  VirtualBusFaults d;
  d.drop_rate = 0.1;
  d.seed = 5 + test::Seed();
  Rig rig("gripper-large", d, d);
  fw::GripperExportOptions o;
  o.max_tries = 50;
  fw::GripperExporter ex(rig.master_bus, rig.clock, panel, o);
  rig.Run(ex);
  ASSERT_TRUE(rig.gripper.panel());
  EXPECT_EQ(*rig.gripper.panel(), fw::QuantisePanel(panel));
  EXPECT_EQ(ex.stats().frames_in_transfer, 602);
}

TEST(SimGripper, FramesOfAnotherTransferFailTheirChecksum) {
  fw::ManualClock clock;
  VirtualBus master("gripper-stale", {1024, {}, &clock});
  VirtualBus gbus("gripper-stale", {1024, {}, &clock});
  SimGripper g(gbus, clock);
  // Fixed panels: whether a stale frame's CRC-8 happens to match under the other key (1 in 256)
  // must not depend on NGARIG_TEST_SEED.
  const auto a = gp::EncodeTransfer(Panel(2, 1, true), 1, 10);
  const auto b = gp::EncodeTransfer(Panel(2, 2, true), 1, 11);
  g.OnFrame(b[0]);            // transfer 11 begins
  for (size_t k = 1; k < a.size(); ++k) g.OnFrame(a[k]);  // stale frames of transfer 10
  EXPECT_EQ(g.stats().checksum_errors, static_cast<int>(a.size()) - 2);  // every axis frame
  EXPECT_EQ(g.stats().rejected, 1);                                      // its End names transfer 10
  EXPECT_EQ(g.stats().accepted, 1);
  for (size_t k = 1; k < b.size(); ++k) g.OnFrame(b[k]);
  ASSERT_TRUE(g.panel());
  EXPECT_EQ(*g.panel(), fw::QuantisePanel(Panel(2, 2, true)));
  // Frames before any Begin are not taken.
  SimGripper fresh(gbus, clock);
  fresh.OnFrame(a[1]);
  EXPECT_EQ(fresh.stats().without_transfer, 1);
  while (master.Receive(0ms)) {
  }
}

TEST(SimGripper, AWrongPanelCrcIsRejectedAndTheSenderGivesUpAfterItsAttempts) {
  fw::ManualClock clock;
  VirtualBus master("gripper-crc", {1024, {}, &clock});
  VirtualBus gbus("gripper-crc", {1024, {}, &clock});
  SimGripper g(gbus, clock);
  auto frames = gp::EncodeTransfer(Panel(1, 1), 1, 3);
  gp::PanelBegin b;
  ASSERT_EQ(gp::Decode(frames[0], 1, &b), gp::Verdict::kOk);
  b.panel_crc ^= 0x1234;
  frames[0] = gp::Encode(b, 1);
  gp::PanelEnd e;
  ASSERT_EQ(gp::Decode(frames.back(), 1, &e), gp::Verdict::kOk);
  e.panel_crc ^= 0x1234;
  frames.back() = gp::Encode(e, 1);
  for (const auto& f : frames) g.OnFrame(f);
  EXPECT_EQ(g.stats().panels_rejected, 1);
  EXPECT_FALSE(g.panel());
  std::optional<gp::PanelAck> last;
  while (auto f = master.Receive(0ms)) {
    gp::PanelAck a;
    if (gp::Decode(*f, 1, &a) == gp::Verdict::kOk) last = a;
  }
  ASSERT_TRUE(last);
  EXPECT_EQ(last->status, gp::AckStatus::kRejected);
  EXPECT_EQ(last->next_expected, gp::TransferFrameCount(1));  // every frame received (8)

  // The sender restarts with the next transfer id, and throws after max_attempts.
  fw::GripperExportOptions o;
  o.transfer_id = 3;
  o.max_attempts = 2;
  fw::GripperExporter ex(master, clock, Panel(1, 1), o);
  ex.Poll();
  gp::PanelAck rej{0, 3, 7, 0, gp::AckStatus::kRejected};
  ex.OnFrame(gp::Encode(rej, 1));
  EXPECT_EQ(ex.transfer_id(), 4);
  EXPECT_EQ(ex.stats().attempts, 2);
  rej.transfer_id = 4;
  EXPECT_THROW(ex.OnFrame(gp::Encode(rej, 1)), fw::CanOperationError);
  while (gbus.Receive(0ms)) {
  }
}

TEST(SimGripper, AStoreFailureReachesTheSender) {
  Rig rig("gripper-store", {}, {}, {}, [](const fw::GripperPanel&) { return false; });
  fw::GripperExporter ex(rig.master_bus, rig.clock, Panel(2, 4));
  try {
    rig.Run(ex);
    FAIL() << "the store failure was not reported";
  } catch (const fw::CanOperationError& e) {
    EXPECT_NE(std::string(e.what()).find("could not store"), std::string::npos) << e.what();
  }
  EXPECT_EQ(rig.gripper.stats().store_failures, 1);
  while (rig.master_bus.Receive(0ms)) {
  }
}

TEST(SimGripper, AGripperOnAnotherNodeIgnoresThePanel) {
  SimGripperOptions go;
  go.node = 2;
  Rig rig("gripper-node", {}, {}, go);
  fw::GripperExportOptions o;
  o.node = 1;
  o.max_tries = 3;
  fw::GripperExporter ex(rig.master_bus, rig.clock, Panel(2, 4), o);
  EXPECT_THROW(rig.Run(ex), fw::CanTimeoutError);
  EXPECT_EQ(rig.gripper.stats().frames, 0);
  EXPECT_FALSE(rig.gripper.panel());
}

TEST(SimGripper, StartButtonAndStatusFramesForServe) {
  fw::ManualClock clock;
  VirtualBus master("gripper-serve", {1024, {}, &clock});
  VirtualBus gbus("gripper-serve", {1024, {}, &clock});
  SimGripper g(gbus, clock);
  g.PressButton();
  g.PressButton(gp::StartCommand::kAbort, 1);
  std::vector<gp::PanelStart> got;
  while (auto f = master.Receive(0ms)) {
    gp::PanelStart s;
    ASSERT_EQ(gp::Decode(*f, 1, &s), gp::Verdict::kOk);
    got.push_back(s);
  }
  ASSERT_EQ(got.size(), 2U);
  EXPECT_EQ(got[0].command, gp::StartCommand::kStart);
  EXPECT_EQ(got[1].command, gp::StartCommand::kAbort);
  EXPECT_EQ(got[1].button, 1);
  EXPECT_NE(got[0].counter, got[1].counter);
  gp::RigStatus st{1, gp::RigState::kBusy, gp::RigStage::kScan, 25, 0, 0};
  master.Send(gp::Encode(st, 1));
  st.counter = 2;
  st.state = gp::RigState::kError;
  st.error_code = 0x301;
  master.Send(gp::Encode(st, 1));
  g.Step();
  ASSERT_TRUE(g.status());
  EXPECT_EQ(*g.status(), st);
  EXPECT_EQ(g.stats().status_frames, 2);
}

TEST(SimGripper, OptionsAreChecked) {
  EXPECT_NO_THROW(SimGripperOptions{}.Check());
  SimGripperOptions o;
  o.node = 0;
  EXPECT_THROW(o.Check(), fw::InputError);
  o = {};
  o.ack_every = 0;
  EXPECT_THROW(o.Check(), fw::InputError);
  o = {};
  o.ack_delay = 2000ms;
  EXPECT_THROW(o.Check(), fw::InputError);
}

}  // namespace
}  // namespace ngarig::sim
