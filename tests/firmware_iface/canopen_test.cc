// CiA 301 pieces: NMT frames, heartbeat consumer, EMCY consumer, PDO mapping writes.
#include "ngarig/firmware_iface/canopen.h"

#include <gtest/gtest.h>

#include <random>

#include "canopen_test_util.h"
#include "ngarig/firmware_iface/clock.h"
#include "ngarig/firmware_iface/error.h"
#include "ngarig/firmware_iface/pdo.h"

namespace ngarig::fw {
namespace {

using namespace std::chrono_literals;
using testutil::Bytes;
using testutil::F;
using testutil::Wire;

TEST(Nmt, CommandFrames) {
  Wire w;
  Nmt nmt(w.Fn());
  nmt.Start(2);
  nmt.Stop(2);
  nmt.EnterPreOperational(2);
  nmt.ResetNode(2);
  nmt.ResetCommunication(0);
  const auto f = w.Take();
  ASSERT_EQ(f.size(), 5u);
  for (const auto& x : f) EXPECT_EQ(x.id, 0x000u);
  EXPECT_EQ(Bytes(f[0]), "01 02");
  EXPECT_EQ(Bytes(f[1]), "02 02");
  EXPECT_EQ(Bytes(f[2]), "80 02");
  EXPECT_EQ(Bytes(f[3]), "81 02");
  EXPECT_EQ(Bytes(f[4]), "82 00");  // all nodes
}

TEST(CobIds, PredefinedConnectionSet) {
  EXPECT_EQ(cob::Emcy(5), 0x085u);
  EXPECT_EQ(cob::Tpdo1(5), 0x185u);
  EXPECT_EQ(cob::Rpdo1(5), 0x205u);
  EXPECT_EQ(cob::Tpdo2(5), 0x285u);
  EXPECT_EQ(cob::Rpdo2(5), 0x305u);
  EXPECT_EQ(cob::SdoTx(5), 0x585u);
  EXPECT_EQ(cob::SdoRx(5), 0x605u);
  EXPECT_EQ(cob::Heartbeat(5), 0x705u);
  EXPECT_THROW(CheckNodeId(0, "x"), InputError);
  EXPECT_THROW(CheckNodeId(128, "x"), InputError);
  EXPECT_NO_THROW(CheckNodeId(127, "x"));
}

HeartbeatOptions Hb(std::chrono::milliseconds first, std::chrono::milliseconds consumer) {
  HeartbeatOptions o;
  o.first_timeout = first;
  o.consumer_time = consumer;
  return o;
}

// A node that never sends a boot-up or heartbeat still times out (DS301 alone would wait forever).
TEST(HeartbeatConsumer, SilentNodeTimesOutAfterTheFirstTimeout) {
  HeartbeatConsumer hb(2, Hb(1000ms, 150ms));
  EXPECT_EQ(hb.status(), HeartbeatConsumer::Status::kIdle);
  hb.Arm();
  hb.Step(10ms);  // monitoring starts here
  hb.Step(1009ms);
  EXPECT_EQ(hb.status(), HeartbeatConsumer::Status::kWaitingFirst);
  hb.Step(1010ms);
  EXPECT_TRUE(hb.timed_out());
  EXPECT_EQ(hb.heard(), 0u);
}

TEST(HeartbeatConsumer, ConsumerTimeAfterTheFirstHeartbeat) {
  HeartbeatConsumer hb(2, Hb(5000ms, 150ms));
  hb.Arm();
  hb.Step(0ms);
  EXPECT_FALSE(hb.OnFrame(F(0x703, "05")));  // another node
  EXPECT_TRUE(hb.OnFrame(F(0x702, "7F")));
  hb.Step(100ms);
  EXPECT_EQ(hb.status(), HeartbeatConsumer::Status::kAlive);
  EXPECT_EQ(hb.state(), NmtState::kPreOperational);
  hb.OnFrame(F(0x702, "05"));
  hb.Step(200ms);
  EXPECT_EQ(hb.state(), NmtState::kOperational);
  hb.Step(349ms);
  EXPECT_FALSE(hb.timed_out());
  hb.Step(350ms);  // 150 ms after the last heartbeat
  EXPECT_TRUE(hb.timed_out());
  // A heartbeat after the timeout does not clear the latch (the master must re-arm).
  hb.OnFrame(F(0x702, "05"));
  hb.Step(360ms);
  EXPECT_TRUE(hb.timed_out());
  hb.Arm();
  hb.Step(370ms);
  EXPECT_EQ(hb.status(), HeartbeatConsumer::Status::kWaitingFirst);
}

// ngarig's process paused (SIGSTOP, a starved host): the consumer did not watch, so the gap is not the
// producer's silence; frames that arrived meanwhile are heard, and a dead producer is still declared lost
// one consumer time after the consumer runs again. Off (0), the same jump times out.
TEST(HeartbeatConsumer, TimeTheConsumerWasHeldUpIsNotTheProducersSilence) {
  for (const bool credit : {true, false}) {
    SCOPED_TRACE(credit ? "held_up_after 100 ms" : "held_up_after 0 (off)");
    HeartbeatOptions o = Hb(5000ms, 350ms);
    o.held_up_after = credit ? 100ms : 0ms;
    HeartbeatConsumer hb(2, o);
    hb.Arm();
    hb.Step(0ms);
    hb.OnFrame(F(0x702, "05"));
    hb.Step(1ms);
    ASSERT_EQ(hb.status(), HeartbeatConsumer::Status::kAlive);
    hb.Step(90ms);    // steps 89 ms apart: not held up
    hb.Step(1090ms);  // paused for a second
    EXPECT_EQ(hb.timed_out(), !credit);
    EXPECT_EQ(hb.held_up(), credit ? 1u : 0u);
    if (!credit) continue;
    hb.OnFrame(F(0x702, "05"));  // the live producer, heard at the next steps
    hb.Step(1091ms);
    EXPECT_EQ(hb.status(), HeartbeatConsumer::Status::kAlive);
    for (int ms = 1092; ms < 1441; ++ms) hb.Step(std::chrono::milliseconds(ms));
    EXPECT_FALSE(hb.timed_out());
    hb.Step(1441ms);  // 350 ms of silence watched at 1 ms steps
    EXPECT_TRUE(hb.timed_out());
  }
  HeartbeatOptions bad = Hb(5000ms, 350ms);
  bad.held_up_after = -1ms;
  EXPECT_THROW(bad.Check(), InputError);
}

// The turntable's protocol time: a gap of more than held_up_after between two readings is left out,
// down to held_up_after (time still moves on by that much per reading, so a loop that is always late
// reaches its deadlines); shorter gaps and an off threshold pass the base clock through.
TEST(RunningTimeClock, LeavesOutWhatAGapExceedsTheThresholdBy) {
  ManualClock base(5s);
  RunningTimeClock off(base, 0ms);
  RunningTimeClock t(base, 100ms);
  EXPECT_EQ(t.Now(), 5s);
  base.Advance(100ms);  // at the threshold: not held up
  EXPECT_EQ(t.Now(), 5100ms);
  base.Advance(1500ms);  // paused
  EXPECT_EQ(t.Now(), 5200ms);
  EXPECT_EQ(t.held_ups(), 1u);
  EXPECT_EQ(t.left_out(), 1400ms);
  for (int i = 0; i < 10; ++i) {  // always 150 ms late: 100 ms a reading
    base.Advance(150ms);
    t.Now();
  }
  EXPECT_EQ(t.Now(), 6200ms);
  EXPECT_EQ(t.held_ups(), 11u);
  EXPECT_EQ(off.Now(), base.Now());
  EXPECT_EQ(off.held_ups(), 0u);
}

TEST(HeartbeatConsumer, BootUpIsCountedAsAReboot) {
  HeartbeatConsumer hb(2, Hb(1000ms, 150ms));
  hb.Arm();
  hb.Step(0ms);
  EXPECT_TRUE(hb.OnFrame(F(0x702, "00")));
  hb.Step(1ms);
  EXPECT_EQ(hb.boot_ups(), 1u);
  EXPECT_EQ(hb.state(), NmtState::kBootUp);
  // After a boot-up the first heartbeat may take up to first_timeout.
  hb.Step(900ms);
  EXPECT_FALSE(hb.timed_out());
  hb.OnFrame(F(0x702, "7F"));
  hb.Step(950ms);
  EXPECT_EQ(hb.status(), HeartbeatConsumer::Status::kAlive);
  hb.OnFrame(F(0x702, "00"));
  hb.Step(960ms);
  EXPECT_EQ(hb.boot_ups(), 2u);
  EXPECT_EQ(ToString(NmtState::kPreOperational), "pre-operational");
}

TEST(HeartbeatConsumer, ToggleBitIsIgnored) {
  HeartbeatConsumer hb(9, Hb(1000ms, 150ms));
  hb.Arm();
  hb.Step(0ms);
  hb.OnFrame(F(0x709, "85"));
  hb.Step(1ms);
  EXPECT_EQ(hb.state(), NmtState::kOperational);
}

TEST(Emcy, DecodesCodeRegisterAndManufacturerBytes) {
  EmcyConsumer emcy(2);
  EXPECT_FALSE(emcy.OnFrame(F(0x083, "11 86 21 00 00 00 00 00")));
  EXPECT_TRUE(emcy.OnFrame(F(0x082, "11 86 21 AA BB CC DD EE")));
  emcy.Step(5ms);
  ASSERT_TRUE(emcy.last());
  const EmcyRecord r = *emcy.last();
  EXPECT_EQ(r.code, 0x8611);
  EXPECT_EQ(r.error_register, 0x21);
  EXPECT_EQ(r.manufacturer, (std::array<uint8_t, 5>{0xAA, 0xBB, 0xCC, 0xDD, 0xEE}));
  EXPECT_EQ(r.at, 5ms);
  const std::string d = r.Describe();
  EXPECT_NE(d.find("0x8611"), std::string::npos);
  EXPECT_NE(d.find("following error"), std::string::npos);
  EXPECT_NE(d.find("generic"), std::string::npos);
  EXPECT_NE(d.find("device profile specific"), std::string::npos);
  EXPECT_NE(d.find("AABBCCDDEE"), std::string::npos);
  EXPECT_TRUE(emcy.active());
  emcy.OnFrame(F(0x082, "00 00 00 00 00 00 00 00"));  // error reset
  EXPECT_FALSE(emcy.active());
  EXPECT_EQ(emcy.history().size(), 2u);
  EXPECT_EQ(emcy.count(), 2u);
}

TEST(Emcy, HistoryIsBounded) {
  EmcyConsumer emcy(2, 3);
  for (int i = 0; i < 5; ++i) emcy.OnFrame(F(0x082, "10 73 01 00 00 00 00 00"));
  EXPECT_EQ(emcy.history().size(), 3u);
  EXPECT_EQ(emcy.count(), 5u);
}

TEST(Emcy, ReadableNamesForCommonCodes) {
  EXPECT_EQ(EmcyCodeName(0x8611), "following error");
  EXPECT_EQ(EmcyCodeName(0x7300), "sensor");
  EXPECT_EQ(EmcyCodeName(0x3210), "DC link over-voltage");
  EXPECT_EQ(EmcyCodeName(0x3220), "DC link under-voltage");
  EXPECT_EQ(EmcyCodeName(0x8130), "life guard error or heartbeat error");
  EXPECT_EQ(EmcyCodeName(0x2310), "continuous over-current");
  EXPECT_EQ(EmcyCodeName(0x0000), "error reset or no error");
  EXPECT_EQ(EmcyCodeName(0x7301), "sensor (class)");
  EXPECT_EQ(EmcyCodeName(0x4321), "temperature (class)");
  EXPECT_EQ(EmcyCodeName(0xFF12), "device specific");
  EXPECT_EQ(ErrorRegisterText(0), "none");
  EXPECT_EQ(ErrorRegisterText(0x81), "generic, manufacturer specific");
}

// The CiA 301 remap procedure, byte for byte, for node 2.
TEST(PdoMapping, RpdoAndTpdoWriteSequences) {
  auto r = RpdoMappingWrites(2, 1, {{0x6040, 0, 16}, {0x607A, 0, 32}});
  ASSERT_EQ(r.size(), 7u);
  auto expect = [](const SdoWrite& w, uint16_t index, uint8_t sub, std::vector<uint8_t> data) {
    EXPECT_EQ(w.index, index) << w.what;
    EXPECT_EQ(w.sub, sub) << w.what;
    EXPECT_EQ(w.data, data) << w.what;
  };
  expect(r[0], 0x1400, 1, SdoBytesU32(0x80000202));
  expect(r[1], 0x1400, 2, {255});
  expect(r[2], 0x1600, 0, {0});
  expect(r[3], 0x1600, 1, SdoBytesU32(0x60400010));
  expect(r[4], 0x1600, 2, SdoBytesU32(0x607A0020));
  expect(r[5], 0x1600, 0, {2});
  expect(r[6], 0x1400, 1, SdoBytesU32(0x00000202));
  auto t = TpdoMappingWrites(2, 1, {{0x6041, 0, 16}, {0x6064, 0, 32}}, 255, 10, 50);
  ASSERT_EQ(t.size(), 9u);
  expect(t[0], 0x1800, 1, SdoBytesU32(0x80000182));
  expect(t[1], 0x1800, 2, {255});
  expect(t[2], 0x1800, 3, SdoBytesU16(10));
  EXPECT_TRUE(t[2].optional);
  expect(t[3], 0x1800, 5, SdoBytesU16(50));
  EXPECT_TRUE(t[3].optional);
  expect(t[4], 0x1A00, 0, {0});
  expect(t[5], 0x1A00, 1, SdoBytesU32(0x60410010));
  expect(t[6], 0x1A00, 2, SdoBytesU32(0x60640020));
  expect(t[7], 0x1A00, 0, {2});
  expect(t[8], 0x1800, 1, SdoBytesU32(0x00000182));
  EXPECT_EQ(DefaultTpdoCobId(2, 2), 0x282u);
  EXPECT_EQ(DefaultRpdoCobId(4, 2), 0x502u);
  EXPECT_THROW(RpdoMappingWrites(2, 5, {{0x6040, 0, 16}}), InputError);
  EXPECT_THROW(RpdoMappingWrites(2, 1, {{0x6040, 0, 12}}), InputError);
}

TEST(PdoMapping, SequenceRunsInOrderAndSkipsAbortedOptionalWrites) {
  Wire w;
  SdoClient sdo(2, w.Fn());
  SdoWriteSequence seq(sdo, TpdoMappingWrites(2, 1, {{0x6041, 0, 16}}));
  seq.Start();
  std::vector<std::string> reqs;
  std::chrono::nanoseconds t{0};
  for (int i = 0; i < 20 && !seq.done(); ++i) {
    sdo.Step(t += 1ms);
    for (const auto& f : w.Take()) {
      reqs.push_back(Bytes(f));
      const uint16_t index = GetLe16(f.data.data() + 1);
      const uint8_t sub = f.data[3];
      uint8_t resp[8] = {0x60, f.data[1], f.data[2], sub, 0, 0, 0, 0};
      if (index == 0x1800 && sub == 3) {  // no inhibit time on this drive
        resp[0] = 0x80;
        PutLe32(resp + 4, 0x06090011);
      }
      sdo.OnFrame(CanFrame::Make(0x582, resp));
    }
  }
  ASSERT_TRUE(seq.done());
  EXPECT_FALSE(seq.failed());
  ASSERT_EQ(reqs.size(), 8u);
  EXPECT_EQ(reqs[0], "23 00 18 01 82 01 00 80");
  EXPECT_EQ(reqs[1], "2F 00 18 02 FF 00 00 00");
  EXPECT_EQ(reqs[2], "2B 00 18 03 0A 00 00 00");
  EXPECT_EQ(reqs[3], "2B 00 18 05 32 00 00 00");
  EXPECT_EQ(reqs[4], "2F 00 1A 00 00 00 00 00");
  EXPECT_EQ(reqs[5], "23 00 1A 01 10 00 41 60");
  EXPECT_EQ(reqs[6], "2F 00 1A 00 01 00 00 00");
  EXPECT_EQ(reqs[7], "23 00 18 01 82 01 00 00");
  ASSERT_EQ(seq.warnings().size(), 1u);
  EXPECT_NE(seq.warnings()[0].find("inhibit"), std::string::npos);
}

// Issue #22 defect 2: the consumer time is a few periods plus a margin, so jitter and a single
// lost heartbeat never trip it, and a producer that stops does within the consumer time.
TEST(HeartbeatConsumer, JitterAndSingleLossesDoNotTripAFewPeriodsPlusMargin) {
  const auto period = 100ms;
  const auto consumer = 3 * period + 50ms;  // the turntable's default
  HeartbeatConsumer hb(2, Hb(1000ms, consumer));
  hb.Arm();
  std::mt19937 rng(20);
  std::uniform_int_distribution<int> late_ms(0, 60);  // each heartbeat up to 60 ms late
  std::chrono::nanoseconds t{0};
  std::chrono::nanoseconds next = 10ms;
  int lost = 0;
  for (int k = 0; k < 2000; ++k) {
    const bool drop = k % 7 == 3;  // one in seven lost, never two in a row
    const auto at = next + std::chrono::milliseconds(late_ms(rng));
    for (; t < at; t += 1ms) {
      hb.Step(t);
      ASSERT_FALSE(hb.timed_out()) << "tripped at " << t.count() / 1000000 << " ms (heartbeat " << k << ")";
    }
    if (drop) {
      ++lost;
    } else {
      hb.OnFrame(F(0x702, "05"));
    }
    next += period;
  }
  EXPECT_GT(lost, 250);
  EXPECT_LE(hb.longest_gap(), 2 * period + 60ms + 1ms);
  EXPECT_GE(hb.longest_gap(), 2 * period - 60ms);
  // The producer stops: the consumer trips once the consumer time has passed, not before.
  hb.OnFrame(F(0x702, "05"));
  hb.Step(t);
  const auto last = t;
  for (; t < last + consumer; t += 1ms) {
    hb.Step(t);
    ASSERT_FALSE(hb.timed_out());
  }
  hb.Step(last + consumer);
  EXPECT_TRUE(hb.timed_out());
}

// The same gaps trip the old 1.5 x period: what the audit saw (gaps of 164 and 171 ms).
TEST(HeartbeatConsumer, OneAndAHalfPeriodsTripOnALateHeartbeat) {
  HeartbeatConsumer hb(2, Hb(1000ms, 150ms));
  hb.Arm();
  hb.Step(0ms);
  hb.OnFrame(F(0x702, "05"));
  hb.Step(1ms);
  hb.Step(100ms);
  hb.OnFrame(F(0x702, "05"));
  hb.Step(101ms);
  hb.Step(265ms);  // the next one 164 ms later
  EXPECT_TRUE(hb.timed_out());
}

TEST(HeartbeatProducer, SendsEveryPeriodDropsMissedPeriodsAndNeverThrows) {
  Wire wire;
  bool fail = false;
  HeartbeatProducer p(127, 100ms, [&](const CanFrame& f) {
    if (fail) throw CanOperationError("bus-off", "");
    wire.sent.push_back(f);
  });
  p.Step(0ms);
  EXPECT_TRUE(wire.Take().empty()) << "not started";
  p.Start();
  for (int ms = 0; ms <= 300; ++ms) p.Step(std::chrono::milliseconds(ms));
  auto f = wire.Take();
  ASSERT_EQ(f.size(), 4u);  // 0, 100, 200, 300
  EXPECT_EQ(f[0].id, 0x77Fu);
  EXPECT_EQ(testutil::Bytes(f[0]), "05");
  p.Step(1000ms);  // a stalled caller: one heartbeat, not seven
  EXPECT_EQ(wire.Take().size(), 1u);
  p.Step(1099ms);
  EXPECT_TRUE(wire.Take().empty());
  p.Step(1100ms);
  EXPECT_EQ(wire.Take().size(), 1u) << "the period restarts from the late one";
  fail = true;
  EXPECT_NO_THROW(p.Step(1200ms));
  EXPECT_EQ(p.failed(), 1u);
  fail = false;
  p.Step(1201ms);  // retried at the next step
  EXPECT_EQ(wire.Take().size(), 1u);
  p.Stop();
  p.Step(5000ms);
  EXPECT_TRUE(wire.Take().empty());
  EXPECT_THROW(HeartbeatProducer(0, 100ms, [](const CanFrame&) {}), InputError);
  EXPECT_THROW(HeartbeatProducer(127, 0ms, [](const CanFrame&) {}), InputError);
}

}  // namespace
}  // namespace ngarig::fw
