// Fault injection on the virtual bus: every fault, deterministic (fixed seeds, ManualClock).
#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "ngarig/firmware_iface/clock.h"
#include "ngarig/firmware_iface/error.h"
#include "ngarig/firmware_iface/virtual_bus.h"
#include "ngarig/test/support.h"
#include "ngarig/test/virtual_bus_checks.h"

namespace ngarig::fw {
namespace {

using namespace std::chrono_literals;

const test::PostTestCheck kNoLeakedBuses("virtual CAN buses", test::VirtualBusesStillOpen);

fw::CanFrame Frame(uint32_t id, std::vector<uint8_t> p = {0x11, 0x22, 0x33}) { return fw::CanFrame::Make(id, p); }

VirtualBusOptions WithFaults(VirtualBusFaults f, const fw::Clock* clock = nullptr) {
  VirtualBusOptions o;
  o.faults = f;
  o.clock = clock;
  return o;
}

std::vector<fw::CanFrame> Drain(VirtualBus& bus) {
  std::vector<fw::CanFrame> out;
  while (auto f = bus.Receive(0ms)) out.push_back(*f);
  return out;
}

// Sends `n` frames with random payloads over a fresh channel whose receiver has `faults`;
// returns what arrived.
std::vector<fw::CanFrame> RunTraffic(const std::string& channel, VirtualBusFaults faults, int n, uint64_t salt) {
  fw::ManualClock clock;
  VirtualBusOptions o = WithFaults(faults, &clock);
  o.queue_capacity = 4096;
  VirtualBus tx(channel), rx(channel, o);
  auto rng = test::Rng(salt);
  for (int i = 0; i < n; ++i) {
    std::vector<uint8_t> p(1 + rng() % 8);
    for (auto& x : p) x = static_cast<uint8_t>(rng());
    tx.Send(fw::CanFrame::Make(static_cast<uint32_t>(i % 0x800), p));
  }
  clock.Advance(1min);
  EXPECT_EQ(rx.overruns(), 0u);
  return Drain(rx);
}

TEST(VirtualBusFaults, NoFaultsByDefault) {
  VirtualBusFaults f;
  EXPECT_FALSE(f.any());
  EXPECT_NO_THROW(f.Check());
  VirtualBus a("f0"), b("f0");
  for (int i = 0; i < 50; ++i) a.Send(Frame(0x100 + i));
  const auto got = Drain(b);
  ASSERT_EQ(got.size(), 50u);
  for (int i = 0; i < 50; ++i) EXPECT_EQ(got[i], Frame(0x100 + i));
  EXPECT_EQ(b.fault_stats().dropped + b.fault_stats().corrupted + b.fault_stats().reordered, 0u);
}

TEST(VirtualBusFaults, DropRateOneLosesEverythingAndZeroNothing) {
  VirtualBusFaults all;
  all.drop_rate = 1.0;
  VirtualBus a("f1"), lossy("f1", WithFaults(all)), clean("f1");
  for (int i = 0; i < 20; ++i) a.Send(Frame(0x200 + i));
  EXPECT_TRUE(Drain(lossy).empty());
  EXPECT_EQ(lossy.fault_stats().dropped, 20u);
  EXPECT_EQ(Drain(clean).size(), 20u);  // faults are per receiving participant
}

TEST(VirtualBusFaults, DropRateIsRoughlyTheRateAndReproducible) {
  VirtualBusFaults f;
  f.drop_rate = 0.3;
  f.seed = 77;
  const auto run1 = RunTraffic("f2a", f, 2000, 1);
  const auto run2 = RunTraffic("f2b", f, 2000, 1);
  // 2000 Bernoulli(0.7) trials: mean 1400, sd ~20.5; 1300..1500 is ~5 sd either way.
  EXPECT_GT(run1.size(), 1300u);
  EXPECT_LT(run1.size(), 1500u);
  ASSERT_EQ(run1.size(), run2.size());
  for (size_t i = 0; i < run1.size(); ++i) ASSERT_EQ(run1[i], run2[i]) << "runs differ at " << i;
  f.seed = 78;
  const auto run3 = RunTraffic("f2c", f, 2000, 1);
  bool differs = run3.size() != run1.size();
  for (size_t i = 0; !differs && i < run1.size(); ++i) differs = !(run1[i] == run3[i]);
  EXPECT_TRUE(differs) << "another seed gave the same losses";
}

TEST(VirtualBusFaults, DelayedFrameBecomesReceivableAtItsDueTime) {
  fw::ManualClock clock(1s);
  VirtualBusFaults f;
  f.delay = 10ms;
  VirtualBus a("f3"), b("f3", WithFaults(f, &clock));
  a.Send(Frame(0x181));
  EXPECT_EQ(b.queued(), 1u);
  EXPECT_FALSE(b.Receive(0ms));
  clock.Advance(9999us);
  EXPECT_FALSE(b.Receive(0ms));
  clock.Advance(1us);
  auto got = b.Receive(0ms);
  ASSERT_TRUE(got);
  EXPECT_EQ(*got, Frame(0x181));
  EXPECT_EQ(b.fault_stats().delayed, 1u);
}

TEST(VirtualBusFaults, JitterStaysWithinBoundsAndKeepsTheOrder) {
  fw::ManualClock clock;
  VirtualBusFaults f;
  f.delay = 5ms;
  f.jitter = 5ms;
  f.seed = 3;
  VirtualBus a("f4"), b("f4", WithFaults(f, &clock));
  for (int i = 0; i < 100; ++i) a.Send(Frame(0x300 + i));
  clock.Advance(5ms - 1ns);
  EXPECT_FALSE(b.Receive(0ms)) << "a frame arrived before the fixed delay";
  // Walk time forward; frames must come out in send order and all by delay + jitter.
  std::vector<fw::CanFrame> got;
  int steps_with_arrivals = 0;
  for (int step = 0; step <= 5000; ++step) {
    const auto batch = Drain(b);
    if (!batch.empty()) ++steps_with_arrivals;
    got.insert(got.end(), batch.begin(), batch.end());
    clock.Advance(1us);
  }
  ASSERT_EQ(got.size(), 100u);
  for (int i = 0; i < 100; ++i) EXPECT_EQ(got[i].id, 0x300u + i);
  EXPECT_GT(steps_with_arrivals, 1) << "jitter had no effect";
}

TEST(VirtualBusFaults, ReorderSwapsAFrameWithTheNextOne) {
  VirtualBusFaults f;
  f.reorder_rate = 1.0;
  VirtualBus a("f5"), b("f5", WithFaults(f));
  for (uint32_t id : {0x1, 0x2, 0x3, 0x4}) a.Send(Frame(id));
  const auto got = Drain(b);
  ASSERT_EQ(got.size(), 4u);
  EXPECT_EQ(got[0].id, 0x2u);
  EXPECT_EQ(got[1].id, 0x1u);
  EXPECT_EQ(got[2].id, 0x4u);
  EXPECT_EQ(got[3].id, 0x3u);
  EXPECT_EQ(b.fault_stats().reordered, 2u);
  EXPECT_LE(got[0].timestamp, got[1].timestamp) << "timestamps follow the receive order";
}

// CAN reorders only frames of different identifiers (arbitration, several transmit buffers); one
// identifier's frames (a controlword's set-point edge and its release) keep their order.
TEST(VirtualBusFaults, ReorderKeepsTheOrderOfOneIdentifiersFrames) {
  VirtualBusFaults f;
  f.reorder_rate = 1.0;
  VirtualBus a("f5b"), b("f5b", WithFaults(f));
  for (uint32_t id : {0x201, 0x201, 0x201, 0x77F}) a.Send(Frame(id, {static_cast<uint8_t>(id & 0xFF)}));
  const auto got = Drain(b);
  ASSERT_EQ(got.size(), 4u);
  EXPECT_EQ(got[0].id, 0x201u);
  EXPECT_EQ(got[1].id, 0x201u);
  EXPECT_EQ(got[2].id, 0x77Fu);  // the third 0x201 held, then swapped with the heartbeat
  EXPECT_EQ(got[3].id, 0x201u);
  EXPECT_EQ(b.fault_stats().reordered, 1u);
}

TEST(VirtualBusFaults, HeldFrameIsReleasedWhenNothingFollows) {
  VirtualBusFaults f;
  f.reorder_rate = 1.0;
  VirtualBus a("f6"), b("f6", WithFaults(f));
  a.Send(Frame(0x10));
  EXPECT_EQ(b.queued(), 1u);
  auto got = b.Receive(0ms);
  ASSERT_TRUE(got);
  EXPECT_EQ(got->id, 0x10u);
}

TEST(VirtualBusFaults, CorruptionFlipsExactlyOneBitAndKeepsTheDlc) {
  VirtualBusFaults f;
  f.corrupt_rate = 1.0;
  f.seed = 9;
  VirtualBus a("f7"), b("f7", WithFaults(f));
  auto rng = test::Rng(7);
  std::vector<fw::CanFrame> sent;
  for (int i = 0; i < 200; ++i) {
    std::vector<uint8_t> p(1 + rng() % 8);
    for (auto& x : p) x = static_cast<uint8_t>(rng());
    sent.push_back(fw::CanFrame::Make(0x400, p));
    a.Send(sent.back());
  }
  a.Send(Frame(0x401, {}));  // nothing to corrupt
  const auto got = Drain(b);
  ASSERT_EQ(got.size(), 201u);
  std::vector<int> bit_hits(64, 0);
  for (size_t i = 0; i < sent.size(); ++i) {
    EXPECT_EQ(got[i].id, sent[i].id);
    ASSERT_EQ(got[i].dlc, sent[i].dlc);
    int flipped = 0;
    for (int k = 0; k < sent[i].dlc; ++k) {
      const uint8_t x = got[i].data[k] ^ sent[i].data[k];
      flipped += std::popcount(x);
      if (x) ++bit_hits[k * 8 + std::countr_zero(x)];
    }
    EXPECT_EQ(flipped, 1) << "frame " << i;
  }
  EXPECT_EQ(got[200], Frame(0x401, {}));
  EXPECT_EQ(b.fault_stats().corrupted, 200u);
  EXPECT_GT(bit_hits[0] + bit_hits[7], 0);  // both ends of the first byte get hit over 200 frames
}

TEST(VirtualBusFaults, ErrorFramesAreNeverFaulted) {
  VirtualBusFaults f;
  f.drop_rate = 1.0;
  f.corrupt_rate = 1.0;
  VirtualBus a("f8"), b("f8", WithFaults(f));
  b.SetErrorMask(fw::CanErrorMask::kDefault);
  fw::CanFrame err;
  err.error = true;
  err.id = fw::CanErrorMask::kController;
  err.dlc = 8;
  err.data[1] = 0x04;
  a.Send(err);
  auto got = b.Receive(0ms);
  ASSERT_TRUE(got);
  EXPECT_EQ(*got, err);
}

TEST(VirtualBusFaults, ForcedBusOffThrowsOnSendAndReportsAnErrorFrame) {
  VirtualBusFaults f;
  f.bus_off = true;
  VirtualBus master("f9", WithFaults(f)), drive("f9");
  master.SetErrorMask(fw::CanErrorMask::kDefault);
  EXPECT_TRUE(master.bus_off());
  try {
    master.Send(Frame(0x602));
    FAIL() << "Send on a bus-off participant did not throw";
  } catch (const fw::CanOperationError& e) {
    EXPECT_NE(std::string(e.what()).find("bus-off"), std::string::npos) << e.what();
    EXPECT_FALSE(e.hint().empty());
  }
  EXPECT_FALSE(drive.Receive(0ms)) << "a bus-off node put a frame on the bus";
  drive.Send(Frame(0x582));  // a bus-off controller receives nothing
  auto e = master.Receive(0ms);
  ASSERT_TRUE(e);
  EXPECT_TRUE(e->error);
  EXPECT_EQ(e->id, fw::CanErrorMask::kBusOff);
  EXPECT_FALSE(master.Receive(0ms));

  f.bus_off = false;
  master.SetFaults(f);
  e = master.Receive(0ms);
  ASSERT_TRUE(e);
  EXPECT_TRUE(e->error);
  EXPECT_EQ(e->id, fw::CanErrorMask::kRestarted);
  EXPECT_NO_THROW(master.Send(Frame(0x602)));
  EXPECT_TRUE(drive.Receive(0ms));
}

TEST(VirtualBusFaults, ChannelBusOffReachesEveryParticipant) {
  VirtualBus a("f10"), b("f10");
  a.SetErrorMask(fw::CanErrorMask::kBusOff);
  b.SetErrorMask(fw::CanErrorMask::kBusOff);
  a.SetChannelBusOff(true);
  for (VirtualBus* p : {&a, &b}) {
    EXPECT_TRUE(p->bus_off());
    EXPECT_THROW(p->Send(Frame(0x100)), fw::CanOperationError);
    auto e = p->Receive(0ms);
    ASSERT_TRUE(e);
    EXPECT_EQ(e->id, fw::CanErrorMask::kBusOff);
  }
  b.SetChannelBusOff(false);
  EXPECT_FALSE(a.bus_off());
  a.Send(Frame(0x100));
  auto got = b.Receive(0ms);  // the restart frame is filtered by the mask; the data arrives
  ASSERT_TRUE(got);
  EXPECT_EQ(*got, Frame(0x100));
}

TEST(VirtualBusFaults, CombinedFaultsAreReproducibleWithTheSameSeed) {
  VirtualBusFaults f;
  f.drop_rate = 0.1;
  f.corrupt_rate = 0.2;
  f.reorder_rate = 0.2;
  f.delay = 1ms;
  f.jitter = 2ms;
  f.seed = 20261213;
  const auto r1 = RunTraffic("f11a", f, 500, 5);
  const auto r2 = RunTraffic("f11b", f, 500, 5);
  ASSERT_EQ(r1.size(), r2.size());
  for (size_t i = 0; i < r1.size(); ++i) {
    ASSERT_EQ(r1[i], r2[i]) << "at " << i;
  }
  EXPECT_LT(r1.size(), 500u);
}

TEST(VirtualBusFaults, SetFaultsReseedsTheGenerator) {
  fw::ManualClock clock;
  VirtualBusFaults f;
  f.drop_rate = 0.5;
  f.seed = 5;
  VirtualBus a("f12"), b("f12", WithFaults(f, &clock));
  std::vector<uint32_t> first, second;
  for (int i = 0; i < 64; ++i) a.Send(Frame(static_cast<uint32_t>(i)));
  for (auto& x : Drain(b)) first.push_back(x.id);
  b.SetFaults(f);
  for (int i = 0; i < 64; ++i) a.Send(Frame(static_cast<uint32_t>(i)));
  for (auto& x : Drain(b)) second.push_back(x.id);
  EXPECT_EQ(first, second);
}

TEST(VirtualBusFaults, CheckRejectsOutOfRangeValuesNamingTheField) {
  auto expect_bad = [](VirtualBusFaults f, const std::string& field) {
    try {
      f.Check();
      ADD_FAILURE() << field << " accepted";
    } catch (const fw::InputError& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  };
  VirtualBusFaults f;
  f.drop_rate = -0.01;
  expect_bad(f, "drop_rate");
  f = {};
  f.drop_rate = std::numeric_limits<double>::quiet_NaN();
  expect_bad(f, "drop_rate");
  f = {};
  f.reorder_rate = 1.5;
  expect_bad(f, "reorder_rate");
  f = {};
  f.corrupt_rate = 2;
  expect_bad(f, "corrupt_rate");
  f = {};
  f.delay = -1ns;
  expect_bad(f, "delay_ms");
  f = {};
  f.jitter = 61s;
  expect_bad(f, "jitter_ms");
  VirtualBusOptions o;
  o.faults.drop_rate = 3;
  EXPECT_THROW(VirtualBus("f13", o), fw::InputError);
}

TEST(VirtualBusFaults, FromJsonReadsEveryKey) {
  const auto f = VirtualBusFaults::FromJson(
      R"({"drop_rate": 0.25, "delay_ms": 2.5, "jitter_ms": 1, "reorder_rate": 0.5,
          "corrupt_rate": 0.125, "bus_off": true, "seed": 18446744073709551615})");
  EXPECT_DOUBLE_EQ(f.drop_rate, 0.25);
  EXPECT_EQ(f.delay, 2500us);
  EXPECT_EQ(f.jitter, 1ms);
  EXPECT_DOUBLE_EQ(f.reorder_rate, 0.5);
  EXPECT_DOUBLE_EQ(f.corrupt_rate, 0.125);
  EXPECT_TRUE(f.bus_off);
  EXPECT_EQ(f.seed, 18446744073709551615ull);
  EXPECT_EQ(VirtualBusFaults::FromJson(f.ToJson()), f);
  EXPECT_EQ(VirtualBusFaults::FromJson("{}"), VirtualBusFaults{});
  EXPECT_EQ(VirtualBusFaults::FromJson(R"({"seed": 0})").seed, 0u);
}

TEST(VirtualBusFaults, FromJsonRejectsBadInputWithTheReason) {
  auto expect_bad = [](const std::string& json, const std::string& says) {
    try {
      VirtualBusFaults::FromJson(json);
      ADD_FAILURE() << json << " accepted";
    } catch (const fw::InputError& e) {
      EXPECT_NE(std::string(e.what()).find(says), std::string::npos) << json << " -> " << e.what();
    }
  };
  expect_bad(R"({"drop_rat": 0.1})", "unknown key 'drop_rat'");
  expect_bad(R"({"drop_rate": "0.1"})", "drop_rate must be a number");
  expect_bad(R"({"drop_rate": 1.1})", "drop_rate must be in 0..1");
  expect_bad(R"({"delay_ms": -1})", "delay_ms must be in 0..60000");
  expect_bad(R"({"jitter_ms": 1e300})", "jitter_ms must be in 0..60000");
  expect_bad(R"({"bus_off": 1})", "bus_off must be true or false");
  expect_bad(R"({"seed": -3})", "seed must be a non-negative integer");
  expect_bad(R"({"seed": 1.5})", "seed must be a non-negative integer");
  expect_bad(R"([0.1])", "expected a JSON object");
  expect_bad(R"({"drop_rate": 0.1)", "invalid JSON");
  expect_bad("", "invalid JSON");
}

}  // namespace
}  // namespace ngarig::fw
