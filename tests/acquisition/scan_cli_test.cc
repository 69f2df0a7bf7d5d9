// `ngarig scan` through the command line (RunCli in-process): exit codes and a short real-time scan on
// the in-process sim drive with the test camera.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "ngarig/acquisition/session.h"
#include "ngarig/app/cli.h"
#include "ngarig/test/ngarig_cli.h"
#include "ngarig/test/support.h"

namespace ngarig::app {
namespace {

namespace fs = std::filesystem;

using test::Ngarig;

TEST(ScanCli, BadUsageAndBadInputExitTwo) {
  test::TempDir dir;
  const std::string out = (dir / "s").string();
  EXPECT_EQ(Ngarig({"scan", "--out", out}), kExitBadInput);                       // neither --sim nor --can
  EXPECT_EQ(Ngarig({"scan", "--sim", "--can", "can0", "--out", out}), kExitBadInput);
  EXPECT_EQ(Ngarig({"scan", "--can", "can0", "--out", out}), kExitBadInput);      // --can needs --camera
  EXPECT_EQ(Ngarig({"scan", "--sim", "--camera", "test"}), kExitBadInput);        // no --out
  std::ofstream(dir / "bad.yaml") << "scan: {stpes: 3}\n";
  EXPECT_EQ(Ngarig({"scan", "--sim", "--camera", "test", "--out", out, "--config", (dir / "bad.yaml").string()}),
            kExitBadInput);
  EXPECT_EQ(Ngarig({"scan", "--sim", "--camera", "test", "--resume", (dir / "nothing").string()}), kExitBadInput);
  EXPECT_EQ(Ngarig({"scan", "--sim", "--camera", "test:pink@3", "--out", out}), kExitBadInput);
  EXPECT_FALSE(fs::exists(dir / "s"));
}

TEST(ScanCli, AMissingCameraIsAHardwareFaultNamingTheDevice) {
  if (fs::exists("/dev/video9")) GTEST_SKIP() << "/dev/video9 exists here";
  test::TempDir dir;
  testing::internal::CaptureStderr();
  EXPECT_EQ(Ngarig({"scan", "--can", "can0", "--camera", "/dev/video9", "--out", (dir / "s").string()}), kExitHardware);
  const std::string err = testing::internal::GetCapturedStderr();
  EXPECT_NE(err.find("/dev/video9"), std::string::npos) << err;
  EXPECT_NE(err.find("v4l2-ctl --list-devices"), std::string::npos) << err;
}

TEST(ScanCli, ScansTheSimRigInRealTime) {
  test::TempDir dir;
  std::ofstream(dir / "short.yaml") << "scan: {steps: 2, step_deg: 18, extra_settle_ms: 50}\n";
  const std::string out = (dir / "s").string(), cfg = (dir / "short.yaml").string();
  EXPECT_EQ(Ngarig({"scan", "--sim", "--camera", "test", "--out", out, "--config", cfg}), kExitOk);
  const acq::Session s = acq::LoadSession(out);
  EXPECT_EQ(s.status, acq::SessionStatus::kComplete);
  EXPECT_EQ(s.views.size(), 2u);
  EXPECT_EQ(s.rig.kind, "sim");
  EXPECT_GT(fs::file_size(dir / "s/can.log"), 0u);
  // Not over a finished session, nor resuming it.
  EXPECT_EQ(Ngarig({"scan", "--sim", "--camera", "test", "--out", out, "--config", cfg}), kExitBadInput);
  EXPECT_EQ(Ngarig({"scan", "--sim", "--camera", "test", "--resume", out}), kExitBadInput);
}

TEST(ScanCli, ABadFrameStopsTheScanWithExitThree) {
  test::TempDir dir;
  std::ofstream(dir / "short.yaml") << "scan: {steps: 3, step_deg: 18, extra_settle_ms: 20, capture_retries: 1}\n";
  const std::string out = (dir / "s").string();
  EXPECT_EQ(Ngarig({"scan", "--sim", "--camera", "test:black@1x-1", "--out", out, "--config", (dir / "short.yaml").string()}),
            kExitHardware);
  const acq::Session s = acq::LoadSession(out);
  EXPECT_EQ(s.status, acq::SessionStatus::kIncomplete);
  EXPECT_NE(s.incomplete_reason.find("black"), std::string::npos);
  EXPECT_EQ(s.GoodViews(acq::Pass::kObject), 1);
}

// Issue #22: a start that fails before the first session.json (the drive refuses to enable) left a
// folder holding only can.log, which could be neither resumed nor reused. The same command now runs
// again in it, and the failed start's CAN log is kept as can.log.1.
TEST(ScanCli, AFailedStartLeavesAFolderTheSameCommandCanUse) {
  test::TempDir dir;
  std::ofstream(dir / "short.yaml") << "scan: {steps: 2, step_deg: 18, extra_settle_ms: 20}\n";
  std::ofstream(dir / "refuse.json") << R"({"refuse_enable": "fault"})";
  const std::string out = (dir / "s").string(), cfg = (dir / "short.yaml").string();
  EXPECT_EQ(Ngarig({"scan", "--sim", "--camera", "test", "--out", out, "--config", cfg, "--sim-faults",
                    (dir / "refuse.json").string()}),
            kExitHardware);
  EXPECT_FALSE(fs::exists(dir / "s" / "session.json"));
  ASSERT_TRUE(fs::exists(dir / "s" / "can.log"));
  const auto failed_log = fs::file_size(dir / "s" / "can.log");
  EXPECT_TRUE(acq::IsUnstartedSessionFolder(dir / "s"));
  EXPECT_EQ(Ngarig({"scan", "--sim", "--camera", "test", "--out", out, "--config", cfg}), kExitOk);
  EXPECT_EQ(acq::LoadSession(out).status, acq::SessionStatus::kComplete);
  ASSERT_TRUE(fs::exists(dir / "s" / "can.log.1"));
  EXPECT_EQ(fs::file_size(dir / "s" / "can.log.1"), failed_log);
  EXPECT_FALSE(acq::IsUnstartedSessionFolder(dir / "s"));
  // Anything else in the folder still makes it someone's: not reused.
  fs::create_directories(dir / "t");
  std::ofstream(dir / "t" / "notes.txt") << "mine\n";
  EXPECT_FALSE(acq::IsUnstartedSessionFolder(dir / "t"));
  EXPECT_EQ(Ngarig({"scan", "--sim", "--camera", "test", "--out", (dir / "t").string(), "--config", cfg}), kExitBadInput);
}

}  // namespace
}  // namespace ngarig::app
