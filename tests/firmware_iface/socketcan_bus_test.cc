// SocketCanBus without a CAN interface: options, the back-off schedule, and the errors it
// gives when this machine cannot open CAN (no AF_CAN in the kernel, or no such interface).
// The tests with a real interface are in tests/vcan/socketcan_bus_test.cc (label vcan).
#include "ngarig/firmware_iface/socketcan_bus.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "ngarig/firmware_iface/backoff.h"
#include "ngarig/firmware_iface/error.h"

namespace ngarig::fw {
namespace {

using namespace std::chrono_literals;

bool Contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

// Whatever this machine lacks (AF_CAN here; the interface on a machine with CAN), the error is
// a CanInitError that names the interface, keeps the errno and says what to do.
TEST(SocketCanBus, OpeningWithoutCanOrInterfaceThrowsAHelpfulCanInitError) {
  SocketCanOptions o;
  o.interface = "ngarig-none0";
  try {
    SocketCanBus bus(o);
    FAIL() << "opened a bus on a non-existent interface";
  } catch (const CanInitError& e) {
    const std::string what = e.what();
    const bool no_can = Contains(what, "kernel lacks CAN");
    const bool no_iface = Contains(what, "no such interface");
    EXPECT_TRUE(no_can || no_iface) << what;
    EXPECT_TRUE(Contains(what, "ngarig-none0")) << what;
    EXPECT_NE(e.err_no(), 0);
    if (no_can) {
      EXPECT_TRUE(Contains(e.hint(), "modprobe can-raw")) << e.hint();
      EXPECT_TRUE(Contains(e.hint(), "run-vcan-suite")) << e.hint();
    } else {
      EXPECT_TRUE(Contains(e.hint(), "ip link set ngarig-none0 up type can bitrate")) << e.hint();
      EXPECT_TRUE(Contains(e.hint(), "modprobe vcan")) << e.hint();
    }
    std::cout << "[ this machine ] " << what << "\n  hint: " << e.hint() << "\n";
  }
}

TEST(SocketCanBus, DefaultOptionsAreValid) {
  SocketCanOptions o;
  EXPECT_NO_THROW(o.Check());
  EXPECT_EQ(o.interface, "can0");
  EXPECT_FALSE(o.receive_own_messages);
  EXPECT_EQ(o.error_mask, CanErrorMask::kDefault);
  EXPECT_EQ(o.send_backoff_budget, 50ms);
  EXPECT_EQ(o.bus_off_policy, BusOffPolicy::kManual);
  EXPECT_FALSE(o.allow_error_frame_send);
}

TEST(SocketCanBus, CheckRejectsBadOptionsNamingTheField) {
  auto expect_bad = [](SocketCanOptions o, const std::string& field) {
    try {
      o.Check();
      ADD_FAILURE() << field << " accepted";
    } catch (const InputError& e) {
      EXPECT_TRUE(Contains(e.what(), field)) << e.what();
    }
    EXPECT_THROW(SocketCanBus{o}, InputError);  // checked before any socket is opened
  };
  SocketCanOptions o;
  o.interface = "";
  expect_bad(o, "interface");
  o.interface = "a-name-of-16-chr";
  expect_bad(o, "interface");
  o.interface = "can 0";
  expect_bad(o, "interface");
  o = {};
  o.error_mask = 0x20000000;
  expect_bad(o, "error_mask");
  o = {};
  o.send_backoff_budget = -1ms;
  expect_bad(o, "send_backoff_budget");
  o.send_backoff_budget = 10001ms;
  expect_bad(o, "send_backoff_budget");
  o = {};
  o.send_backoff_initial = 0us;
  expect_bad(o, "send_backoff_initial");
  o.send_backoff_initial = 51ms;
  expect_bad(o, "send_backoff_initial");
  o = {};
  o.send_backoff_budget = 0ms;  // no retries at all is fine
  EXPECT_NO_THROW(o.Check());
}

TEST(Backoff, DoublesUntilTheBudgetAndTrimsTheLastDelay) {
  Backoff b(100us, 1ms);
  std::vector<std::chrono::nanoseconds> d;
  while (auto x = b.Next()) d.push_back(*x);
  const std::vector<std::chrono::nanoseconds> want = {100us, 200us, 400us, 300us};
  EXPECT_EQ(d, want);
  EXPECT_EQ(b.spent(), 1ms);
  EXPECT_EQ(b.retries(), 4);
  EXPECT_FALSE(b.Next());
}

TEST(Backoff, DefaultSendBudgetTakesNineRetries) {
  Backoff b(100us, 50ms);  // 0.1+0.2+…+12.8 = 25.5 ms, then 24.5 ms
  int n = 0;
  while (b.Next()) ++n;
  EXPECT_EQ(n, 9);
  EXPECT_EQ(b.spent(), 50ms);
}

TEST(Backoff, ZeroBudgetMeansNoRetry) {
  Backoff b(100us, 0ms);
  EXPECT_FALSE(b.Next());
}

TEST(SocketCanBus, StateNamesMatchTheKernelsWording) {
  EXPECT_EQ(ToString(CanState::kErrorActive), "error-active");
  EXPECT_EQ(ToString(CanState::kBusOff), "bus-off");
  EXPECT_EQ(ToString(CanState::kStopped), "stopped");
}

}  // namespace
}  // namespace ngarig::fw
