// The simulated stack's faults file (--sim-faults): the drive's keys at the top level (as before), each
// bus direction, and a timed bus-off of the whole channel.
#include "ngarig/sim/sim_faults.h"

#include <gtest/gtest.h>

#include <chrono>
#include <string>
#include <thread>
#include <vector>

#include "ngarig/firmware_iface/error.h"

namespace ngarig::sim {
namespace {

using fw::VirtualBus;

using namespace std::chrono_literals;

fw::CanFrame Frame() {
  const std::vector<uint8_t> payload = {1};
  return fw::CanFrame::Make(0x123, payload);
}

std::string ErrorOf(const std::string& text) {
  try {
    SimFaults::FromJson(text);
  } catch (const fw::InputError& e) {
    return e.what();
  }
  return "";
}

TEST(SimFaults, ReadsTheDrivesKeysAndEachBusDirection) {
  const SimFaults f = SimFaults::FromJson(R"({"fault_at_ms": 1500, "bus_to_master": {"drop_rate": 0.01, "seed": 7},
      "bus_to_drive": {"delay_ms": 5, "jitter_ms": 2}, "bus_off": {"at_ms": 2000, "for_ms": 300}})");
  ASSERT_TRUE(f.drive.fault_at.has_value());
  EXPECT_EQ(f.drive.fault_at->count(), 1500);
  EXPECT_DOUBLE_EQ(f.bus_to_master.drop_rate, 0.01);
  EXPECT_EQ(f.bus_to_master.seed, 7u);
  EXPECT_EQ(f.bus_to_drive.delay, 5ms);
  EXPECT_EQ(f.bus_to_drive.jitter, 2ms);
  EXPECT_FALSE(f.bus_to_drive.drop_rate > 0);
  ASSERT_TRUE(f.bus_off_at && f.bus_off_for);
  EXPECT_EQ(f.bus_off_at->count(), 2000);
  EXPECT_EQ(f.bus_off_for->count(), 300);
  EXPECT_TRUE(f.Any());
  // Round trip.
  const SimFaults g = SimFaults::FromJson(f.ToJson());
  EXPECT_EQ(g.bus_to_master, f.bus_to_master);
  EXPECT_EQ(g.bus_to_drive, f.bus_to_drive);
  EXPECT_EQ(g.bus_off_at, f.bus_off_at);
  EXPECT_EQ(g.bus_off_for, f.bus_off_for);
  EXPECT_EQ(g.drive.fault_at, f.drive.fault_at);
  // A file of drive faults only (the format before) still reads; an empty one has no fault.
  EXPECT_TRUE(SimFaults::FromJson(R"({"homing_error": true})").drive.homing_error);
  EXPECT_FALSE(SimFaults::FromJson("{}").Any());
}

TEST(SimFaults, NamesWhatIsWrong) {
  EXPECT_NE(ErrorOf(R"({"bus_to_master": {"drop_rate": 2}})").find("bus_to_master"), std::string::npos);
  EXPECT_NE(ErrorOf(R"({"bus_to_drive": {"nope": 1}})").find("nope"), std::string::npos);
  EXPECT_NE(ErrorOf(R"({"bus_to_drive": 3})").find("bus_to_drive"), std::string::npos);
  EXPECT_NE(ErrorOf(R"({"bus_off": {"for_ms": 10}})").find("at_ms"), std::string::npos);
  EXPECT_NE(ErrorOf(R"({"bus_off": {"at_ms": -1}})").find("bus_off.at_ms"), std::string::npos);
  EXPECT_NE(ErrorOf(R"({"bus_off": {"at_ms": 1, "for_ms": 0}})").find("bus_off.for_ms"), std::string::npos);
  EXPECT_NE(ErrorOf(R"({"bus_off": {"at_ms": 1, "when": 2}})").find("bus_off.when"), std::string::npos);
  EXPECT_NE(ErrorOf(R"({"no_such_fault": 1})").find("no_such_fault"), std::string::npos);  // the drive's parser names it
  EXPECT_NE(ErrorOf("[1]").find("object"), std::string::npos);
  EXPECT_NE(ErrorOf(R"({"fault_at_ms": 1e999})").find("JSON"), std::string::npos);
}

// The schedule puts the whole channel into bus-off and out of it again (real time: the order of the
// states is asserted, not how long they took).
TEST(BusOffSchedule, TakesTheChannelDownAndUpAgain) {
  VirtualBus master("sim-faults-test");
  VirtualBus drive("sim-faults-test");
  SimFaults f;
  f.bus_off_at = 20ms;
  f.bus_off_for = 50ms;
  bool saw_down = false, saw_up_after = false;
  {
    BusOffSchedule s(drive, f);
    const auto deadline = std::chrono::steady_clock::now() + 10s;
    while (std::chrono::steady_clock::now() < deadline && !saw_up_after) {
      if (master.bus_off()) {
        saw_down = true;
        EXPECT_THROW(master.Send(Frame()), fw::CanOperationError);
      } else if (saw_down) {
        saw_up_after = true;
      }
      std::this_thread::sleep_for(1ms);
    }
  }
  EXPECT_TRUE(saw_down);
  EXPECT_TRUE(saw_up_after);
  EXPECT_NO_THROW(master.Send(Frame()));
  // Destroyed before its time: nothing happens later (the destructor joins at once).
  SimFaults later;
  later.bus_off_at = 3600s;
  const auto t0 = std::chrono::steady_clock::now();
  { BusOffSchedule s(drive, later); }
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 60s);
  EXPECT_FALSE(master.bus_off());
}

}  // namespace
}  // namespace ngarig::sim
