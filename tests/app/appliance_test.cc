// The appliance loop of `ngarig serve` (app/include/ngarig/app/appliance.h) against a panel on the virtual bus:
// the PanelStart press starts a run, RigStatus frames report busy / done / error, a failed run
// leaves the appliance ready for the next press, a repeated or corrupted frame starts nothing,
// and Abort reaches the running pipeline. Time is a ManualClock; the run is a fake pipeline
// that the test releases.
#include <gtest/gtest.h>

#include <condition_variable>
#include <future>
#include <mutex>

#include "ngarig/app/appliance.h"
#include "ngarig/firmware_iface/clock.h"
#include "ngarig/firmware_iface/gripper_export.h"
#include "ngarig/firmware_iface/virtual_bus.h"
#include "ngarig/test/support.h"

namespace ngarig::app {
namespace {

using namespace std::chrono_literals;
namespace g = fw::gripper;

// A run the test controls: it reports a stage, then waits until released with an outcome.
class FakeRun {
 public:
  RunOutcome operator()(int index, const ProgressFn& progress) {
    progress(g::RigStage::kReconstruct, 40);
    std::unique_lock lk(mu_);
    started_ = index;
    cv_.notify_all();
    cv_.wait(lk, [&] { return released_; });
    released_ = false;
    return outcome_;
  }
  void WaitStarted(int index) {
    std::unique_lock lk(mu_);
    ASSERT_TRUE(cv_.wait_for(lk, 5s, [&] { return started_ == index; }));
  }
  void Release(RunOutcome o) {
    std::lock_guard lk(mu_);
    outcome_ = o;
    released_ = true;
    cv_.notify_all();
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  int started_ = 0;
  bool released_ = false;
  RunOutcome outcome_;
};

class ApplianceTest : public ::testing::Test {
 protected:
  ApplianceTest()
      : panel_("appliance-test"),
        rig_("appliance-test"),
        appliance_(rig_, clock_, [this](int i, const ProgressFn& p) { return run_(i, p); }, [this] { ++aborts_; }) {}

  void Press(uint8_t counter, g::StartCommand cmd = g::StartCommand::kStart) {
    g::PanelStart p;
    p.counter = counter;
    p.command = cmd;
    panel_.Send(g::Encode(p, 1));
  }
  // Polls until the appliance is idle again (the fake run has returned).
  void PollUntilIdle() {
    for (int i = 0; i < 500 && appliance_.busy(); ++i) {
      appliance_.Poll();
      std::this_thread::sleep_for(1ms);
    }
    ASSERT_FALSE(appliance_.busy());
    appliance_.Poll();
  }
  // The status frames the panel has received since the last call.
  std::vector<g::RigStatus> Statuses() {
    std::vector<g::RigStatus> out;
    while (auto f = panel_.Receive(0ns)) {
      g::RigStatus s;
      if (g::Decode(*f, 1, &s) == g::Verdict::kOk) out.push_back(s);
    }
    return out;
  }

  fw::ManualClock clock_;
  fw::VirtualBus panel_, rig_;
  FakeRun run_;
  int aborts_ = 0;
  Appliance appliance_;
};

TEST_F(ApplianceTest, APressRunsThePipelineAndTheStatusGoesBusyThenDone) {
  appliance_.Poll();
  auto s = Statuses();
  ASSERT_EQ(s.size(), 1u);
  EXPECT_EQ(s[0].state, g::RigState::kIdle);
  Press(1);
  appliance_.Poll();
  run_.WaitStarted(1);
  appliance_.Poll();
  s = Statuses();
  ASSERT_FALSE(s.empty());
  EXPECT_EQ(s.back().state, g::RigState::kBusy);
  EXPECT_EQ(s.back().stage, g::RigStage::kReconstruct);
  EXPECT_EQ(s.back().progress_percent, 40);
  run_.Release({0, 6});
  PollUntilIdle();
  s = Statuses();
  ASSERT_FALSE(s.empty());
  EXPECT_EQ(s.back().state, g::RigState::kDone);
  EXPECT_EQ(s.back().axes, 6);
  EXPECT_EQ(appliance_.runs_started(), 1);
  // Counters increase frame by frame, so the panel can tell a new status from a repeated one.
  for (std::size_t i = 1; i < s.size(); ++i) EXPECT_EQ(static_cast<uint8_t>(s[i].counter), static_cast<uint8_t>(s[i - 1].counter + 1));
}

TEST_F(ApplianceTest, AFailedRunReportsItsExitCodeAndTheNextPressWorks) {
  Press(7);
  appliance_.Poll();
  run_.WaitStarted(1);
  run_.Release({3, 0});  // a hardware fault
  PollUntilIdle();
  auto s = Statuses();
  ASSERT_FALSE(s.empty());
  EXPECT_EQ(s.back().state, g::RigState::kError);
  EXPECT_EQ(s.back().error_code, 3 * 256);
  EXPECT_EQ(appliance_.runs_failed(), 1);
  Press(8);
  appliance_.Poll();
  run_.WaitStarted(2);
  run_.Release({0, 4});
  PollUntilIdle();
  s = Statuses();
  ASSERT_FALSE(s.empty());
  EXPECT_EQ(s.back().state, g::RigState::kDone);
  EXPECT_EQ(appliance_.runs_started(), 2);
}

TEST_F(ApplianceTest, ARepeatedOrCorruptedFrameStartsNothing) {
  Press(3);
  appliance_.Poll();
  run_.WaitStarted(1);
  run_.Release({0, 1});
  PollUntilIdle();
  Press(3);  // the same press again (the panel repeats frames)
  g::PanelStart p;
  p.counter = 4;
  fw::CanFrame bad = g::Encode(p, 1);
  bad.data[1] ^= 0x01;  // the checksum no longer matches
  panel_.Send(bad);
  g::PanelStart other;
  other.counter = 5;
  panel_.Send(g::Encode(other, 2));  // another node's panel
  appliance_.Poll();
  EXPECT_FALSE(appliance_.busy());
  EXPECT_EQ(appliance_.runs_started(), 1);
}

TEST_F(ApplianceTest, AbortDuringARunReachesThePipelineAndStartIsIgnoredWhileBusy) {
  Press(1);
  appliance_.Poll();
  run_.WaitStarted(1);
  Press(2);  // start while busy: ignored
  Press(3, g::StartCommand::kAbort);
  appliance_.Poll();
  EXPECT_EQ(aborts_, 1);
  run_.Release({1, 0});
  PollUntilIdle();
  EXPECT_EQ(appliance_.runs_started(), 1);
  Press(4, g::StartCommand::kAbort);  // abort while idle: nothing to stop
  appliance_.Poll();
  EXPECT_EQ(aborts_, 1);
}

TEST_F(ApplianceTest, StatusIsRepeatedEveryPeriodAndOnEveryChange) {
  appliance_.Poll();
  EXPECT_EQ(Statuses().size(), 1u);
  appliance_.Poll();
  EXPECT_TRUE(Statuses().empty());  // nothing changed, the period has not passed
  clock_.Advance(499ms);
  appliance_.Poll();
  EXPECT_TRUE(Statuses().empty());
  clock_.Advance(1ms);
  appliance_.Poll();
  EXPECT_EQ(Statuses().size(), 1u);
}

TEST(ApplianceOptions, CheckNamesTheField) {
  ApplianceOptions o;
  o.node = 9;
  EXPECT_THROW(o.Check(), std::invalid_argument);
  o.node = 1;
  o.status_period = 1ms;
  EXPECT_THROW(o.Check(), std::invalid_argument);
}

}  // namespace
}  // namespace ngarig::app
