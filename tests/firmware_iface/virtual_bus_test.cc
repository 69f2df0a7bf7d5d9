#include "ngarig/firmware_iface/virtual_bus.h"

#include <gtest/gtest.h>

#include <thread>

#include "ngarig/firmware_iface/error.h"
#include "ngarig/firmware_iface/open_can_bus.h"
#include "ngarig/test/support.h"
#include "ngarig/test/virtual_bus_checks.h"

namespace ngarig::fw {
namespace {

using namespace std::chrono_literals;

const test::PostTestCheck kNoLeakedBuses("virtual CAN buses", test::VirtualBusesStillOpen);

fw::CanFrame Frame(uint32_t id, uint8_t b0 = 0) {
  const uint8_t d[] = {b0, 2, 3};
  return fw::CanFrame::Make(id, d);
}

TEST(VirtualBus, DeliversToEveryoneButTheSender) {
  VirtualBus a("t1"), b("t1"), c("t1");
  a.Send(Frame(0x123, 7));
  auto fb = b.Receive(100ms);
  auto fc = c.Receive(100ms);
  ASSERT_TRUE(fb);
  ASSERT_TRUE(fc);
  EXPECT_EQ(*fb, Frame(0x123, 7));
  EXPECT_EQ(*fc, Frame(0x123, 7));
  EXPECT_GT(fb->timestamp.count(), 0);
  EXPECT_FALSE(a.Receive(0ms));
}

TEST(VirtualBus, ChannelsAreSeparate) {
  VirtualBus a("t-left"), b("t-right");
  a.Send(Frame(0x100));
  EXPECT_FALSE(b.Receive(10ms));
}

TEST(VirtualBus, FiltersAreAppliedByReceive) {
  VirtualBus a("t2"), b("t2");
  b.SetFilters({fw::CanFilter{0x580, 0x780}});  // SDO responses of any node
  a.Send(Frame(0x181));
  a.Send(Frame(0x582, 9));
  auto f = b.Receive(100ms);
  ASSERT_TRUE(f);
  EXPECT_EQ(f->id, 0x582u);
  EXPECT_FALSE(b.Receive(0ms));
}

// Receive(0) must still find an accepted frame queued behind frames the filters reject.
TEST(VirtualBus, PollingReceiveLooksPastRejectedFrames) {
  VirtualBus a("t2b"), b("t2b");
  b.SetFilters({fw::CanFilter{0x582, 0x7FF}});
  a.Send(Frame(0x181));
  a.Send(Frame(0x182));
  a.Send(Frame(0x582, 4));
  auto f = b.Receive(std::chrono::nanoseconds{0});
  ASSERT_TRUE(f);
  EXPECT_EQ(f->id, 0x582u);
}

TEST(VirtualBus, ErrorFramesOnlyWhenTheirClassIsInTheMask) {
  VirtualBus a("t3"), b("t3");
  fw::CanFrame err;
  err.error = true;
  err.id = fw::CanErrorMask::kBusOff;
  err.dlc = 8;
  a.Send(err);
  EXPECT_FALSE(b.Receive(10ms));
  b.SetErrorMask(fw::CanErrorMask::kDefault);
  a.Send(err);
  auto f = b.Receive(100ms);
  ASSERT_TRUE(f);
  EXPECT_TRUE(f->error);
}

TEST(VirtualBus, BoundedQueueCountsOverruns) {
  VirtualBusOptions o;
  o.queue_capacity = 4;
  VirtualBus a("t4"), b("t4", o);
  for (int i = 0; i < 10; ++i) a.Send(Frame(0x200 + i));
  EXPECT_EQ(b.queued(), 4u);
  EXPECT_EQ(b.overruns(), 6u);
  EXPECT_EQ(b.Receive(0ms)->id, 0x200u);  // oldest kept, newest dropped
}

TEST(VirtualBus, ReceiveTimesOutAndWakesOnSend) {
  VirtualBus a("t5"), b("t5");
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_FALSE(b.Receive(20ms));
  EXPECT_GE(std::chrono::steady_clock::now() - t0, 20ms);
  std::thread sender([&] {
    std::this_thread::sleep_for(5ms);
    a.Send(Frame(0x300));
  });
  auto f = b.Receive(2s);
  sender.join();
  ASSERT_TRUE(f);
  EXPECT_EQ(f->id, 0x300u);
}

TEST(VirtualBus, RegistryEmptiesWithTheLastParticipant) {
  {
    VirtualBus a("t6");
    auto live = LiveVirtualChannels();
    EXPECT_NE(std::find(live.begin(), live.end(), "t6"), live.end());
  }
  auto live = LiveVirtualChannels();
  EXPECT_EQ(std::find(live.begin(), live.end(), "t6"), live.end());
}

TEST(VirtualBus, RejectsBadOptions) {
  VirtualBusOptions o;
  o.queue_capacity = 0;
  EXPECT_THROW(VirtualBus("t7", o), fw::InputError);
  EXPECT_THROW(VirtualBus(""), fw::InputError);
}

// OpenCanBus: "virtual:NAME" is the in-process channel NAME (every endpoint on it hears the others), an
// empty name is bad input, and a SocketCAN interface that does not exist is a hardware error (exit 3).
TEST(OpenCanBus, NamesTheVirtualChannelOrASocketCanInterface) {
  auto a = OpenCanBus("virtual:open-can-bus-test"), b = OpenCanBus("virtual:open-can-bus-test");
  CanFrame f;
  f.id = 0x123;
  f.dlc = 1;
  a->Send(f);
  const auto got = b->Receive(std::chrono::milliseconds(100));
  ASSERT_TRUE(got);
  EXPECT_EQ(got->id, 0x123u);
  EXPECT_THROW(OpenCanBus("virtual:"), InputError);
  EXPECT_THROW(OpenCanBus(""), InputError);
  EXPECT_THROW(OpenCanBus("ngnocan9"), HardwareError);  // no such interface (and no CAN in this kernel)
  EXPECT_THROW(OpenCanBus("a-name-too-long-for-linux"), InputError);
}

}  // namespace
}  // namespace ngarig::fw
