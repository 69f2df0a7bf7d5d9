// `ngarig serve` end to end in this process (issue #17): the real command on a panel on the in-process
// virtual bus (--panel-can virtual:NAME) and the embedded sim rig. A press starts a run; Abort during the
// scan cancels that run through its own token: the motor stopped on the wire (the drive's last statusword
// in the run's can.log has the power stage off), the session kept and resumable, the status frame says
// error; the next press runs again; SIGINT during a run cancels it and serve exits 0 after it.
#include <gtest/gtest.h>

#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <future>
#include <optional>
#include <set>
#include <thread>

#include "ngarig/acquisition/session.h"
#include "ngarig/app/cli.h"
#include "ngarig/firmware_iface/candump_log.h"
#include "ngarig/firmware_iface/cia402.h"
#include "ngarig/firmware_iface/gripper_export.h"
#include "ngarig/firmware_iface/virtual_bus.h"
#include "ngarig/test/support.h"

namespace ngarig::app {
namespace {

namespace fs = std::filesystem;
namespace g = fw::gripper;
using namespace std::chrono_literals;

class Panel {
 public:
  explicit Panel(const std::string& channel) : bus_(channel) {}
  void Press(uint8_t counter, g::StartCommand cmd) {
    g::PanelStart p;
    p.counter = counter;
    p.command = cmd;
    bus_.Send(g::Encode(p, 1));
  }
  // Waits (bounded) for a status frame with `state`; returns it.
  std::optional<g::RigStatus> WaitFor(g::RigState state, std::chrono::seconds limit = 120s) {
    const auto end = std::chrono::steady_clock::now() + limit;
    while (std::chrono::steady_clock::now() < end)
      if (auto f = bus_.Receive(20ms)) {
        g::RigStatus s;
        if (g::Decode(*f, 1, &s) == g::Verdict::kOk && s.state == state) return s;
      }
    return std::nullopt;
  }

 private:
  fw::VirtualBus bus_;
};

// The run folder under `root` whose session has at least `views` good object views (bounded wait).
std::optional<fs::path> WaitForViews(const fs::path& root, int views, const std::set<fs::path>& not_these) {
  const auto end = std::chrono::steady_clock::now() + 120s;
  while (std::chrono::steady_clock::now() < end) {
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(root, ec)) {
      if (not_these.count(e.path())) continue;
      try {
        if (acq::LoadSession(e.path()).GoodViews(acq::Pass::kObject) >= views) return e.path();
      } catch (const std::exception&) {
      }
    }
    std::this_thread::sleep_for(5ms);
  }
  return std::nullopt;
}

// The drive was enabled during the run and its last statusword on the wire has the power stage off.
void ExpectStoppedOnTheWire(const fs::path& session) {
  bool enabled = false;
  std::optional<uint16_t> last;
  for (const auto& rec : fw::ReadCandumpLog(session / "can.log"))
    if (auto sw = fw::StatuswordInFrame(rec.frame, 1)) {
      last = sw;
      enabled = enabled || fw::DecodeStatusword(*sw) == fw::DriveState::kOperationEnabled;
    }
  EXPECT_TRUE(enabled) << session;
  ASSERT_TRUE(last) << session;
  EXPECT_TRUE(fw::PowerStageOff(*last)) << session << ": " << fw::DescribeStatusword(*last);
}

TEST(Serve, AbortStopsTheScanTheNextPressRunsAndSigintEndsServeAfterItsRun) {
  test::TempDir dir;
  const fs::path root = dir.path() / "runs", cfg = dir.path() / "rig.yaml";
  std::ofstream(cfg) << "scan: {steps: 8, extra_settle_ms: 50, background_pass: false}\nexport: {target: none}\n";
  const std::string channel = "serve-test-" + std::to_string(::getpid());
  Panel panel(channel);
  auto served = std::async(std::launch::async, [&] {
    return RunCli({"ngarig", "serve", "--sim", "--panel-can", "virtual:" + channel, "--out-root", root.string(),
                   "--config", cfg.string()});
  });
  ASSERT_TRUE(panel.WaitFor(g::RigState::kIdle, 30s)) << "serve never reported idle";

  // 1. Start, then Abort once the scan has two views: the run ends in error (exit 1), the motor stopped.
  panel.Press(1, g::StartCommand::kStart);
  const auto first = WaitForViews(root, 2, {});
  ASSERT_TRUE(first);
  panel.Press(2, g::StartCommand::kAbort);
  const auto error = panel.WaitFor(g::RigState::kError);
  ASSERT_TRUE(error) << "no error status after Abort";
  const acq::Session s1 = acq::LoadSession(*first);
  EXPECT_EQ(s1.status, acq::SessionStatus::kIncomplete);
  EXPECT_LT(s1.GoodViews(acq::Pass::kObject), 8);
  ExpectStoppedOnTheWire(*first);

  // 2. The next press runs again; SIGINT during its scan cancels it, and serve exits 0 after the run.
  panel.Press(3, g::StartCommand::kStart);
  const auto second = WaitForViews(root, 2, {*first});
  ASSERT_TRUE(second);
  std::raise(SIGINT);
  ASSERT_EQ(served.wait_for(120s), std::future_status::ready) << "serve did not end after SIGINT";
  EXPECT_EQ(served.get(), kExitOk);
  const acq::Session s2 = acq::LoadSession(*second);
  EXPECT_EQ(s2.status, acq::SessionStatus::kIncomplete);
  ExpectStoppedOnTheWire(*second);
  // serve gave the signal back: SIGINT's disposition is what it was before (the test runner's default).
  struct sigaction now {};
  sigaction(SIGINT, nullptr, &now);
  EXPECT_EQ(now.sa_handler, SIG_DFL);
}

}  // namespace
}  // namespace ngarig::app
