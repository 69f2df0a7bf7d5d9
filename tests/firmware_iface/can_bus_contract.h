#pragma once
// The contract every fw::CanBus backend keeps, as one value-parameterized GoogleTest suite.
// A backend's test file includes this header once and instantiates the suite with a factory
// that makes two endpoints on the same bus:
//
//   using ngarig::test::CanBusContract;
//   INSTANTIATE_TEST_SUITE_P(VirtualBus, CanBusContract, ::testing::Values(MyBackend()));
//
// Instantiated for fw::VirtualBus (tests/sim/virtual_bus_contract_test.cc, label unit) and for
// fw::SocketCanBus on a vcan (tests/vcan/socketcan_bus_test.cc, label vcan).
#include <gtest/gtest.h>
#include <poll.h>

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <ostream>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "ngarig/firmware_iface/can_bus.h"
#include "ngarig/firmware_iface/error.h"
#include "ngarig/test/support.h"

namespace ngarig::test {

struct CanBusEndpoints {
  std::shared_ptr<void> owner;  // whatever a and b need (destroyed after them)
  std::unique_ptr<fw::CanBus> a;
  std::unique_ptr<fw::CanBus> b;
};

struct CanBusBackend {
  std::string name;  // the instantiation's test-name suffix
  // Empty when the backend can run here; otherwise why not (the test is skipped with it).
  std::function<std::string()> unavailable = [] { return std::string(); };
  // Two endpoints on one bus, each seeing what the other sends. Error frames must be sendable
  // (the suite injects them to test the error mask).
  std::function<CanBusEndpoints()> make;
  // Closes one endpoint (after which Send and Receive throw CanOperationError, PollFd is -1).
  std::function<void(fw::CanBus&)> close;
  // How long to wait for a frame that must arrive (generous: the vcan suite may run emulated).
  std::chrono::milliseconds arrive_timeout{5000};
};

// GoogleTest prints the parameter as its name; ctest (gtest_discover_tests) then names the
// tests ".../CanBusContract.Test/<name>" (a custom name generator would break CMake's parsing).
inline void PrintTo(const CanBusBackend& b, std::ostream* os) { *os << b.name; }

class CanBusContract : public ::testing::TestWithParam<CanBusBackend> {
 protected:
  void SetUp() override {
    if (const std::string why = GetParam().unavailable(); !why.empty()) GTEST_SKIP() << why;
    ep_ = GetParam().make();
    ASSERT_TRUE(ep_.a && ep_.b);
  }
  fw::CanBus& a() { return *ep_.a; }
  fw::CanBus& b() { return *ep_.b; }
  std::chrono::milliseconds wait() const { return GetParam().arrive_timeout; }

  static fw::CanFrame Data(uint32_t id, std::vector<uint8_t> payload, bool extended = false) {
    return fw::CanFrame::Make(id, payload, extended);
  }
  static fw::CanFrame Error(uint32_t cls) {
    fw::CanFrame f;
    f.error = true;
    f.id = cls;
    f.dlc = 8;
    return f;
  }
  // Receives the next frame on `bus`, failing the test if none arrives in time.
  fw::CanFrame Next(fw::CanBus& bus) {
    auto f = bus.Receive(wait());
    if (!f) {
      ADD_FAILURE() << "no frame arrived on " << bus.Name() << " within " << wait().count() << " ms";
      return {};
    }
    return *f;
  }

  CanBusEndpoints ep_;
};

inline std::string Describe(const fw::CanFrame& f) { return fw::FormatFrameText(f); }

// Every id width, DLC 0..8 with random payloads, RTR frames: what is sent is what arrives, in order.
TEST_P(CanBusContract, SendReceiveIsByteExactAndInOrder) {
  auto rng = Rng(401);
  std::vector<fw::CanFrame> frames;
  for (uint8_t dlc = 0; dlc <= 8; ++dlc) {
    std::vector<uint8_t> p(dlc);
    for (auto& x : p) x = static_cast<uint8_t>(rng());
    frames.push_back(Data(static_cast<uint32_t>(rng() % 0x800), p));
    frames.push_back(Data(static_cast<uint32_t>(rng() % 0x20000000), p, true));
  }
  frames.push_back(Data(0x000, {}));
  frames.push_back(Data(0x7FF, {0xFF, 0x00, 0xFF, 0x00, 0xFF, 0x00, 0xFF, 0x00}));
  frames.push_back(Data(0x00000000, {0x01}, true));
  frames.push_back(Data(0x1FFFFFFF, {0xA5}, true));
  fw::CanFrame rtr = Data(0x602, {});
  rtr.rtr = true;
  frames.push_back(rtr);
  rtr.dlc = 4;  // RTR with a requested length
  frames.push_back(rtr);
  fw::CanFrame ertr = Data(0x18DA10F1, {}, true);
  ertr.rtr = true;
  frames.push_back(ertr);

  for (const auto& f : frames) a().Send(f);
  for (const auto& sent : frames) {
    const fw::CanFrame got = Next(b());
    EXPECT_EQ(got, sent) << "sent " << Describe(sent) << ", got " << Describe(got);
    EXPECT_EQ(got.id, sent.id);
    EXPECT_EQ(got.extended, sent.extended);
    EXPECT_EQ(got.rtr, sent.rtr);
    EXPECT_FALSE(got.error);
    EXPECT_EQ(got.dlc, sent.dlc);
  }
  // And the other way round.
  const auto back = Data(0x581, {0x43, 0x41, 0x60, 0x00, 0x37, 0x06, 0x00, 0x00});
  b().Send(back);
  EXPECT_EQ(Next(a()), back);
}

// A sender does not see its own frames (receive-own-messages is off); the next frame it gets is
// the peer's.
TEST_P(CanBusContract, SenderDoesNotReceiveItsOwnFrames) {
  const auto mine = Data(0x201, {1, 2});
  const auto theirs = Data(0x181, {3, 4});
  a().Send(mine);
  EXPECT_EQ(Next(b()), mine);
  b().Send(theirs);
  EXPECT_EQ(Next(a()), theirs);
}

// Filters select by id under the mask and by id width; a frame matching any filter passes.
// Rejected frames are proven absent by a sentinel sent after them (no waiting for nothing).
TEST_P(CanBusContract, FiltersSelectByIdMaskAndIdWidth) {
  b().SetFilters({fw::CanFilter{0x580, 0x780, false},            // SDO responses of any node
                  fw::CanFilter{0x18FF0000, 0x1FFF0000, true},   // a J1939-style extended range
                  fw::CanFilter{0x7FE, 0x7FF, false}});          // the sentinel
  const auto sdo = Data(0x582, {0x4B});
  const auto ext = Data(0x18FF1234, {0x01}, true);
  const auto sentinel = Data(0x7FE, {0xEE});
  a().Send(Data(0x181, {1}));              // wrong id
  a().Send(Data(0x582, {2}, true));        // right bits, wrong width (extended)
  a().Send(sdo);
  a().Send(Data(0x18FE1234, {3}, true));   // outside the extended range
  a().Send(Data(0x0FF, {4}));              // standard, bits under the extended mask differ
  a().Send(ext);
  a().Send(sentinel);
  EXPECT_EQ(Next(b()), sdo);
  EXPECT_EQ(Next(b()), ext);
  EXPECT_EQ(Next(b()), sentinel);
  EXPECT_EQ(b().filters().size(), 3u);

  // An empty list accepts every data frame again.
  b().SetFilters({});
  const auto any = Data(0x181, {5});
  a().Send(any);
  EXPECT_EQ(Next(b()), any);
}

// Error frames are delivered when their class is in the mask, whatever the filters.
TEST_P(CanBusContract, ErrorFramesOnlyWhenTheirClassIsInTheMask) {
  const auto sentinel = Data(0x7FE, {0xEE});
  b().SetErrorMask(0);
  a().Send(Error(fw::CanErrorMask::kController));
  a().Send(sentinel);
  EXPECT_EQ(Next(b()), sentinel) << "an error frame was delivered with an empty error mask";

  b().SetFilters({fw::CanFilter{0x7FE, 0x7FF, false}});  // filters do not apply to error frames
  b().SetErrorMask(fw::CanErrorMask::kController | fw::CanErrorMask::kNoAck);
  EXPECT_EQ(b().error_mask(), fw::CanErrorMask::kController | fw::CanErrorMask::kNoAck);
  a().Send(Error(fw::CanErrorMask::kProtocol));   // not in the mask
  a().Send(Error(fw::CanErrorMask::kController));
  a().Send(sentinel);
  const fw::CanFrame e = Next(b());
  EXPECT_TRUE(e.error);
  EXPECT_EQ(e.id, fw::CanErrorMask::kController);
  EXPECT_EQ(e.dlc, 8);
  EXPECT_EQ(Next(b()), sentinel);
}

TEST_P(CanBusContract, ReceiveReturnsNulloptWhenTheTimeoutPasses) {
  using namespace std::chrono_literals;
  EXPECT_FALSE(b().Receive(0ms));
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_FALSE(b().Receive(30ms));
  const auto took = std::chrono::steady_clock::now() - t0;
  EXPECT_GE(took, 30ms);
  EXPECT_LT(took, 30ms + wait());
}

TEST_P(CanBusContract, ReceiveWakesWhenAFrameArrives) {
  using namespace std::chrono_literals;
  const auto f = Data(0x300, {9});
  std::thread sender([&] {
    std::this_thread::sleep_for(5ms);  // let the receiver block first
    a().Send(f);
  });
  auto got = b().Receive(wait());
  sender.join();
  ASSERT_TRUE(got);
  EXPECT_EQ(*got, f);
}

// Receive timestamps are wall-clock (since the Unix epoch), non-zero and never decrease.
TEST_P(CanBusContract, TimestampsAreWallClockAndNonDecreasing) {
  for (uint8_t i = 0; i < 8; ++i) a().Send(Data(0x100 + i, {i}));
  std::chrono::nanoseconds prev{0};
  for (int i = 0; i < 8; ++i) {
    const fw::CanFrame f = Next(b());
    const auto now = std::chrono::system_clock::now().time_since_epoch();
    EXPECT_GT(f.timestamp.count(), 0);
    EXPECT_LT(std::chrono::abs(now - f.timestamp), std::chrono::minutes(1)) << "not wall-clock time";
    EXPECT_GE(f.timestamp, prev) << "timestamp went backwards at frame " << i;
    prev = f.timestamp;
  }
}

// PollFd is -1 or a descriptor that is readable exactly while a frame waits.
TEST_P(CanBusContract, PollFdIsReadableWhileAFrameWaits) {
  const int fd = b().PollFd();
  if (fd < 0) {
    EXPECT_EQ(fd, -1);
    return;  // allowed: the backend has no descriptor
  }
  pollfd p{fd, POLLIN, 0};
  EXPECT_EQ(::poll(&p, 1, 0), 0) << "readable with nothing queued";
  const auto f = Data(0x123, {1, 2, 3});
  a().Send(f);
  p.revents = 0;
  ASSERT_EQ(::poll(&p, 1, static_cast<int>(wait().count())), 1);
  EXPECT_TRUE(p.revents & POLLIN);
  auto got = b().Receive(std::chrono::nanoseconds{0});
  ASSERT_TRUE(got) << "PollFd was readable but Receive(0) found nothing";
  EXPECT_EQ(*got, f);
  p.revents = 0;
  EXPECT_EQ(::poll(&p, 1, 0), 0) << "still readable after the only frame was received";
}

TEST_P(CanBusContract, ClosedEndpointThrowsAndThePeerCarriesOn) {
  using namespace std::chrono_literals;
  GetParam().close(a());
  EXPECT_EQ(a().PollFd(), -1);
  EXPECT_THROW(a().Send(Data(0x100, {1})), fw::CanOperationError);
  EXPECT_THROW(a().Receive(0ms), fw::CanOperationError);
  EXPECT_NO_THROW(b().Send(Data(0x101, {2})));
  EXPECT_FALSE(b().Receive(0ms));
  GetParam().close(a());  // closing twice is harmless
}

}  // namespace ngarig::test
