// vcan/SocketCan*: fw::SocketCanBus on a real SocketCAN interface (a vcan): the CanBus contract
// (tests/firmware_iface/can_bus_contract.h), bus-off tracking from error frames, the recovery
// error on a vcan, and replaying a LoggingCanBus log with canplayer.
//
// The interface is named by NGARIG_VCAN_IFACE (default vcan0); tests/vcan/run-vcan-suite
// provides it (natively or in a QEMU VM). Without it every test here GTEST_SKIPs loudly.
#include <gtest/gtest.h>

#include <cstdlib>
#include <memory>
#include <string>

#include "../firmware_iface/can_bus_contract.h"
#include "ngarig/firmware_iface/candump_log.h"
#include "ngarig/firmware_iface/error.h"
#include "ngarig/firmware_iface/socketcan_bus.h"
#include "ngarig/test/child_process.h"

namespace ngarig::fw {
namespace {

using namespace std::chrono_literals;

SocketCanOptions VcanOptions() {
  SocketCanOptions o;
  o.interface = test::VcanIface();
  o.allow_error_frame_send = true;  // the tests inject controller errors
  return o;
}

std::string Unavailable() {
  try {
    SocketCanBus probe(VcanOptions());
    return {};
  } catch (const CanInitError& e) {
    return "\n"
           "########################################################################\n"
           "##  vcan TEST SKIPPED, NOT PASSED: " + std::string(e.what()) + "\n"
           "##  Run the vcan suite through the harness, which provides the interface:\n"
           "##      tests/vcan/run-vcan-suite <build-dir>\n"
           "########################################################################";
  }
}

test::CanBusBackend SocketCanBackend() {
  test::CanBusBackend b;
  b.name = "socketcan";
  b.unavailable = Unavailable;
  b.make = [] {
    test::CanBusEndpoints ep;
    ep.a = std::make_unique<SocketCanBus>(VcanOptions());
    ep.b = std::make_unique<SocketCanBus>(VcanOptions());
    return ep;
  };
  b.close = [](CanBus& bus) { dynamic_cast<SocketCanBus&>(bus).Close(); };
  return b;
}

using test::CanBusContract;
INSTANTIATE_TEST_SUITE_P(Vcan, CanBusContract, ::testing::Values(SocketCanBackend()));

class SocketCanVcan : public ::testing::Test {
 protected:
  void SetUp() override {
    if (const std::string why = Unavailable(); !why.empty()) GTEST_SKIP() << why;
    a_ = std::make_unique<SocketCanBus>(VcanOptions());
    b_ = std::make_unique<SocketCanBus>(VcanOptions());
  }
  static CanFrame Error(uint32_t cls) {
    CanFrame f;
    f.error = true;
    f.id = cls;
    f.dlc = 8;
    return f;
  }
  CanFrame Next(CanBus& bus) {
    auto f = bus.Receive(5s);
    if (!f) {
      ADD_FAILURE() << "no frame on " << bus.Name();
      return {};
    }
    return *f;
  }
  std::unique_ptr<SocketCanBus> a_, b_;
};

TEST_F(SocketCanVcan, BusOffErrorFrameBlocksSendAndAVcanCannotBeRestarted) {
  EXPECT_FALSE(b_->bus_off());
  a_->Send(Error(CanErrorMask::kBusOff));
  const CanFrame e = Next(*b_);
  EXPECT_TRUE(e.error);
  EXPECT_EQ(e.id, CanErrorMask::kBusOff);
  EXPECT_TRUE(b_->bus_off());
  try {
    b_->Send(CanFrame::Make(0x602, std::vector<uint8_t>{0x40}));
    FAIL() << "Send while bus-off did not throw";
  } catch (const CanOperationError& err) {
    EXPECT_NE(std::string(err.what()).find("bus-off on " + test::VcanIface()), std::string::npos) << err.what();
  }
  // A vcan has no controller state and cannot be restarted: the error says so and what to do.
  EXPECT_FALSE(b_->State().has_value());
  try {
    b_->TryRecover();
    FAIL() << "TryRecover succeeded on a vcan";
  } catch (const CanOperationError& err) {
    const std::string what = err.what();
    EXPECT_NE(what.find("bus-off on " + test::VcanIface() + ": restart failed"), std::string::npos) << what;
    EXPECT_NE(err.hint().find("ip link set " + test::VcanIface() + " type can restart"), std::string::npos) << err.hint();
    EXPECT_NE(err.hint().find("wiring/termination/bitrate"), std::string::npos) << err.hint();
  }
  EXPECT_TRUE(b_->bus_off());
  // The controller's "restarted" error frame (e.g. from the kernel's restart-ms) clears it.
  a_->Send(Error(CanErrorMask::kRestarted));
  EXPECT_EQ(Next(*b_).id, CanErrorMask::kRestarted);
  EXPECT_FALSE(b_->bus_off());
  const auto f = CanFrame::Make(0x602, std::vector<uint8_t>{0x40});
  b_->Send(f);
  EXPECT_EQ(Next(*a_), f);
}

TEST_F(SocketCanVcan, BusOffIsTrackedEvenWhenTheMaskLeavesItOut) {
  b_->SetErrorMask(0);
  a_->Send(Error(CanErrorMask::kBusOff));
  const auto sentinel = CanFrame::Make(0x7FE, std::vector<uint8_t>{0xEE});
  a_->Send(sentinel);
  EXPECT_EQ(Next(*b_), sentinel) << "the bus-off frame must not be delivered with an empty mask";
  EXPECT_TRUE(b_->bus_off());
}

TEST_F(SocketCanVcan, AutoRestartPolicyTriesToRecoverOnSend) {
  SocketCanOptions o = VcanOptions();
  o.bus_off_policy = BusOffPolicy::kAutoRestart;
  SocketCanBus c(o);
  a_->Send(Error(CanErrorMask::kBusOff));
  EXPECT_EQ(Next(c).id, CanErrorMask::kBusOff);
  try {
    c.Send(CanFrame::Make(0x100, std::vector<uint8_t>{}));
    FAIL() << "auto-restart cannot succeed on a vcan";
  } catch (const CanOperationError& err) {
    EXPECT_NE(std::string(err.what()).find("restart failed"), std::string::npos) << err.what();
  }
}

TEST_F(SocketCanVcan, ErrorFramesAreRefusedUnlessAllowed) {
  SocketCanOptions o = VcanOptions();
  o.allow_error_frame_send = false;
  SocketCanBus c(o);
  EXPECT_THROW(c.Send(Error(CanErrorMask::kController)), InputError);
}

TEST_F(SocketCanVcan, ReceiveOwnMessagesWhenAsked) {
  SocketCanOptions o = VcanOptions();
  o.receive_own_messages = true;
  SocketCanBus c(o);
  const auto f = CanFrame::Make(0x321, std::vector<uint8_t>{7});
  c.Send(f);
  EXPECT_EQ(Next(c), f);
  EXPECT_EQ(Next(*b_), f);
}

TEST_F(SocketCanVcan, MissingInterfaceSaysNoSuchInterface) {
  SocketCanOptions o;
  o.interface = "ngarig-none0";
  try {
    SocketCanBus c(o);
    FAIL();
  } catch (const CanInitError& e) {
    EXPECT_NE(std::string(e.what()).find("no such interface"), std::string::npos) << e.what();
  }
}

// What LoggingCanBus writes replays with can-utils: `canplayer -I FILE` puts the same frames
// back on the interface.
TEST_F(SocketCanVcan, LogReplaysWithCanplayer) {
  if (std::system("command -v canplayer >/dev/null 2>&1") != 0) GTEST_SKIP() << "canplayer (can-utils) not installed";
  test::TempDir dir;
  const auto path = dir / "can.log";
  std::vector<CanFrame> frames;
  for (uint8_t i = 0; i < 5; ++i) frames.push_back(CanFrame::Make(0x200 + i, std::vector<uint8_t>{i, 0xA5}));
  frames.push_back(CanFrame::Make(0x18FF0001, std::vector<uint8_t>{1, 2, 3, 4, 5, 6, 7, 8}, true));
  {
    CandumpLogger log(path);
    LoggingCanBus logged(*a_, log);
    for (const auto& f : frames) logged.Send(f);
  }
  for (const auto& f : frames) EXPECT_EQ(Next(*b_), f);  // the originals
  const std::string cmd = "canplayer -I '" + path.string() + "'";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  for (const auto& f : frames) EXPECT_EQ(Next(*b_), f) << "replayed";
  const auto recs = ReadCandumpLog(path);
  ASSERT_EQ(recs.size(), frames.size());
  EXPECT_EQ(recs[0].iface, test::VcanIface());
}

}  // namespace
}  // namespace ngarig::fw
