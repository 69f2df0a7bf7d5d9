// The scan controller with the fake stage and the test camera, in-process on a ManualClock (instant):
// a full scan, every fault (drive fault, hang, reboot, black/frozen/blurred/wrong-size frames, camera
// gone, disk full, SIGINT at a random view), resume after each, and replay of a recorded session.
#include "ngarig/acquisition/scan_controller.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <csignal>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <random>

#include "failing_fs.h"
#include "ngarig/acquisition/errors.h"
#include "ngarig/acquisition/recorded_camera.h"
#include "ngarig/firmware_iface/error.h"
#include "ngarig/test/support.h"
#include "scan_fixture.h"

namespace ngarig::acq {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
using testing::FakeRig;
using testing::Options;
using testing::ReadBytes;

// The two sessions hold the same views: same indices, angles, attempts, and byte-identical frames.
void ExpectSameViews(const fs::path& a, const fs::path& b) {
  const Session sa = LoadSession(a), sb = LoadSession(b);
  ASSERT_EQ(sa.views.size(), sb.views.size());
  ASSERT_EQ(sa.background.size(), sb.background.size());
  auto same = [&](const ViewRecord& x, const ViewRecord& y) {
    EXPECT_EQ(x.index, y.index);
    EXPECT_EQ(x.status, y.status);
    EXPECT_EQ(x.file, y.file);
    EXPECT_EQ(x.commanded_deg, y.commanded_deg);
    EXPECT_EQ(x.reported_deg, y.reported_deg);
    EXPECT_EQ(x.sharpness, y.sharpness);
    EXPECT_EQ(x.width_px, y.width_px);
    const std::string fa = ReadBytes(a / x.file), fb = ReadBytes(b / y.file);
    EXPECT_FALSE(fa.empty());
    EXPECT_TRUE(fa == fb) << x.file << " differs";
  };
  for (size_t i = 0; i < sa.views.size(); ++i) same(sa.views[i], sb.views[i]);
  for (size_t i = 0; i < sa.background.size(); ++i) same(sa.background[i], sb.background[i]);
}

// An uninterrupted reference scan into `out`.
void ReferenceScan(const fs::path& out, ScanOptions o = {}) {
  FakeRig rig;
  o.out_dir = out;
  rig.Controller(o).Run();
}

TEST(ScanController, ScansTwentyViewsAndReturnsToZero) {
  test::TempDir dir;
  FakeRig rig;
  std::vector<ScanProgress> progress;
  ScanHooks hooks = FakeRig::Hooks();
  hooks.on_view = [&](const ScanProgress& p) { progress.push_back(p); };
  const auto t0 = rig.clock.Now();
  const ScanResult r = rig.Controller(Options(dir / "s"), hooks).Run();
  EXPECT_EQ(r.views_captured, 20);
  EXPECT_TRUE(r.homed);
  EXPECT_EQ(rig.stage->homings(), 1);
  EXPECT_EQ(rig.stage->moves(), 21);  // 20 views + the return to 0
  EXPECT_DOUBLE_EQ(rig.stage->PositionDeg(), 0.0);
  EXPECT_FALSE(rig.camera->IsOpen());
  ASSERT_EQ(progress.size(), 20u);
  for (int k = 0; k < 20; ++k) {
    EXPECT_EQ(progress[k].index, k);
    EXPECT_DOUBLE_EQ(progress[k].commanded_deg, 18.0 * k);
    EXPECT_NEAR(progress[k].reported_deg, 18.0 * k, 1e-9);
  }
  // On the ManualClock the scan's time is the drive's motion plus the extra settles, exactly.
  EXPECT_EQ(rig.clock.Now() - t0, rig.stage->motion_time() + 21 * 200ms);
  EXPECT_EQ(r.elapsed, rig.clock.Now() - t0);
  EXPECT_EQ(r.settle_time, 21 * 200ms);  // 20 views and the return to 0
  EXPECT_EQ(r.home_time + r.move_time, rig.stage->motion_time());

  const Session s = LoadSession(dir / "s", {.check_files = true, .decode_images = true});
  EXPECT_EQ(s.status, SessionStatus::kComplete);
  EXPECT_EQ(s.producer, "ngarig test");
  EXPECT_EQ(s.rig.steps, 20);
  EXPECT_EQ(s.camera.backend, "test");
  EXPECT_EQ(s.can_log, "can.log");
  ASSERT_EQ(s.views.size(), 20u);
  for (const auto& v : s.views) {
    EXPECT_EQ(v.status, ViewStatus::kOk);
    EXPECT_EQ(v.attempts, 1);
    EXPECT_TRUE(fs::exists(dir / "s" / v.meta_file));
    EXPECT_LE(*v.t_move_ns, *v.t_reached_ns);
    EXPECT_EQ(*v.t_settled_ns - *v.t_reached_ns, 200'000'000);
    EXPECT_GT(*v.sharpness, 0);
  }
  const auto meta = nlohmann::json::parse(ReadBytes(dir / "s" / s.views[5].meta_file));
  EXPECT_EQ(meta["commanded_deg"], 90.0);
  EXPECT_EQ(meta["camera_settings"]["backend"], "test");
}

TEST(ScanController, OptionsAndDevicesAreCheckedBeforeAnyMove) {
  test::TempDir dir;
  {
    FakeRig rig;
    ScanOptions o = Options(dir / "a");
    o.steps = 0;
    EXPECT_THROW(rig.Controller(o).Run(), InputError);
    EXPECT_EQ(rig.stage->moves() + rig.stage->homings(), 0);
  }
  {
    TestCameraOptions co;
    co.fail_open = true;
    FakeRig rig({}, co);
    EXPECT_THROW(rig.Controller(Options(dir / "b")).Run(), CameraError);
    EXPECT_EQ(rig.stage->moves() + rig.stage->homings(), 0);
    EXPECT_FALSE(fs::exists(dir / "b"));
  }
  {
    FakeStageOptions so;
    so.fail_connect = true;
    FakeRig rig(so);
    EXPECT_THROW(rig.Controller(Options(dir / "c")).Run(), fw::HardwareError);
    EXPECT_FALSE(rig.camera->IsOpen());
  }
  {
    fs::create_directories(dir / "d");
    std::ofstream(dir / "d/something") << "x";
    FakeRig rig;
    try {
      rig.Controller(Options(dir / "d")).Run();
      ADD_FAILURE();
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("--resume"), std::string::npos);
    }
    EXPECT_EQ(rig.stage->moves(), 0);
  }
}

TEST(ScanController, TakesTheCurrentPositionAsZeroWhenAsked) {
  test::TempDir dir;
  FakeStageOptions so;
  so.start_deg = 100;
  FakeRig rig(so);
  ScanOptions o = Options(dir / "s");
  o.homing = Homing::kCurrentIsZero;
  o.steps = 4;
  o.step_deg = 90;
  rig.Controller(o).Run();
  EXPECT_EQ(rig.stage->homings(), 0);
  EXPECT_DOUBLE_EQ(rig.stage->PositionDeg(), 100.0);
  const Session s = LoadSession(dir / "s");
  EXPECT_EQ(s.rig.homing, "current");
  EXPECT_DOUBLE_EQ(s.rig.zero_offset_deg, 100.0);
  EXPECT_DOUBLE_EQ(*s.views[3].reported_deg, 270.0);
}

TEST(ScanController, ADriveFaultStopsTheScanAndResumeFinishesIt) {
  test::TempDir dir;
  ReferenceScan(dir / "ref");
  FakeStageOptions so;
  so.fault_at_move = 7;
  FakeRig rig(so);
  try {
    rig.Controller(Options(dir / "s")).Run();
    ADD_FAILURE() << "the fault did not stop the scan";
  } catch (const fw::HardwareError& e) {
    EXPECT_EQ(ExitCodeFor(e), 3);
    EXPECT_NE(std::string(e.what()).find("drive fault"), std::string::npos);
  }
  EXPECT_GE(rig.stage->stops(), 1) << "the drive was not stopped";
  EXPECT_FALSE(rig.camera->IsOpen());
  Session s = LoadSession(dir / "s");
  EXPECT_EQ(s.status, SessionStatus::kIncomplete);
  EXPECT_NE(s.incomplete_reason.find("drive fault"), std::string::npos);
  EXPECT_EQ(s.GoodViews(Pass::kObject), 7);
  // After a fault reset the same drive (position kept) continues; no re-homing.
  const double at = rig.stage->PositionDeg();
  FakeStageOptions restarted;
  restarted.start_deg = at;
  rig.Rebuild(restarted);
  const ScanResult r = rig.Controller(Options(dir / "s")).Resume();
  EXPECT_TRUE(r.resumed);
  EXPECT_FALSE(r.homed);
  EXPECT_EQ(r.views_skipped, 7);
  EXPECT_EQ(r.views_captured, 13);
  s = LoadSession(dir / "s");
  EXPECT_EQ(s.status, SessionStatus::kComplete);
  EXPECT_EQ(s.runs, 2);
  EXPECT_EQ(s.views[6].run, 0);
  EXPECT_EQ(s.views[7].run, 1);
  ExpectSameViews(dir / "ref", dir / "s");
}

TEST(ScanController, AHangingMoveTimesOut) {
  test::TempDir dir;
  FakeStageOptions so;
  so.hang_at_move = 4;
  FakeRig rig(so);
  ScanOptions o = Options(dir / "s");
  o.move_timeout_s = 5;
  const auto t0 = rig.clock.Now();
  try {
    rig.Controller(o).Run();
    ADD_FAILURE();
  } catch (const fw::CanTimeoutError& e) {
    EXPECT_NE(std::string(e.what()).find("view 4"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("did not reach 72.000 deg within 5 s"), std::string::npos) << e.what();
  }
  EXPECT_LT(rig.clock.Now() - t0, 30s);
  EXPECT_GE(rig.stage->stops(), 1);
  EXPECT_EQ(LoadSession(dir / "s").GoodViews(Pass::kObject), 4);
}

TEST(ScanController, ARefusedMoveIsAHardwareFault) {
  test::TempDir dir;
  FakeStageOptions so;
  so.reject_at_move = 2;
  FakeRig rig(so);
  EXPECT_THROW(rig.Controller(Options(dir / "s")).Run(), fw::HardwareError);
  EXPECT_EQ(LoadSession(dir / "s").status, SessionStatus::kIncomplete);
}

TEST(ScanController, AfterADriveRebootResumeReHomes) {
  test::TempDir dir;
  ReferenceScan(dir / "ref");
  FakeStageOptions so;
  so.reboot_at_move = 11;
  FakeRig rig(so);
  EXPECT_THROW(rig.Controller(Options(dir / "s")).Run(), fw::HardwareError);
  EXPECT_TRUE(rig.stage->PositionLost());
  EXPECT_EQ(LoadSession(dir / "s").GoodViews(Pass::kObject), 11);
  // A new process: the drive reports a position unrelated to where the scan left it.
  FakeStageOptions after;
  after.position_lost = true;
  after.start_deg = 0;
  rig.Rebuild(after);
  const ScanResult r = rig.Controller(Options(dir / "s")).Resume();
  EXPECT_TRUE(r.homed);
  EXPECT_EQ(rig.stage->homings(), 1);
  ExpectSameViews(dir / "ref", dir / "s");
}

TEST(ScanController, ADriveFoundElsewhereOnResumeCountsAsLostPosition) {
  test::TempDir dir;
  FakeStageOptions so;
  so.fault_at_move = 5;
  FakeRig rig(so);
  EXPECT_THROW(rig.Controller(Options(dir / "s")).Run(), fw::HardwareError);
  FakeStageOptions moved;
  moved.start_deg = 200;  // someone turned the plate, or the counter restarted; the drive does not know
  rig.Rebuild(moved);
  EXPECT_TRUE(rig.Controller(Options(dir / "s")).Resume().homed);
}

TEST(ScanController, LostPositionWithoutHomingCannotBeResumed) {
  test::TempDir dir;
  FakeStageOptions so;
  so.reboot_at_move = 3;
  FakeRig rig(so);
  ScanOptions o = Options(dir / "s");
  o.homing = Homing::kCurrentIsZero;
  EXPECT_THROW(rig.Controller(o).Run(), fw::HardwareError);
  FakeStageOptions after;
  after.position_lost = true;
  rig.Rebuild(after);
  try {
    rig.Controller(Options(dir / "s")).Resume();
    ADD_FAILURE();
  } catch (const fw::HardwareError& e) {
    EXPECT_NE(std::string(e.what()).find("lost its position"), std::string::npos) << e.what();
  }
  EXPECT_EQ(rig.stage->moves(), 0);
}

struct FrameFaultCase {
  const char* fault;
  const char* check;
  int view;
};

class FrameFaults : public ::testing::TestWithParam<FrameFaultCase> {};

TEST_P(FrameFaults, ABadFrameIsRetriedThenStopsTheScanNamingViewAndCheck) {
  const FrameFaultCase c = GetParam();
  test::TempDir dir;
  TestCameraOptions co;
  co.faults = {CameraFault::Parse(c.fault)};
  FakeRig rig({}, co);
  ScanOptions o = Options(dir / "s");
  o.capture_retries = 2;
  try {
    rig.Controller(o).Run();
    ADD_FAILURE() << "accepted " << c.fault;
  } catch (const FrameCheckError& e) {
    EXPECT_EQ(e.check(), c.check);
    EXPECT_EQ(e.view(), c.view);
    EXPECT_EQ(ExitCodeFor(e), 3);
    EXPECT_NE(std::string(e.what()).find(fmt::format("view {}", c.view)), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(fmt::format("the {} check failed on all 3 attempts", c.check)),
              std::string::npos)
        << e.what();
  }
  EXPECT_EQ(rig.camera->captures(), c.view + 3);
  EXPECT_GE(rig.stage->stops(), 1);
  const Session s = LoadSession(dir / "s");
  EXPECT_EQ(s.status, SessionStatus::kIncomplete);
  EXPECT_NE(s.incomplete_reason.find(c.check), std::string::npos);
  EXPECT_EQ(s.GoodViews(Pass::kObject), c.view);
}

INSTANTIATE_TEST_SUITE_P(ScanController, FrameFaults,
                         ::testing::Values(FrameFaultCase{"black@3x-1", "black", 3},
                                           FrameFaultCase{"saturated@2x-1", "saturated", 2},
                                           FrameFaultCase{"frozen@4x-1", "frozen", 4},
                                           FrameFaultCase{"blurred@6x-1", "blurred", 6},
                                           FrameFaultCase{"wrong_size@1x-1", "size", 1}),
                         [](const ::testing::TestParamInfo<FrameFaultCase>& p) { return std::string(p.param.check); });

TEST(ScanController, ATransientBadFrameIsRetriedAndTheScanGoesOn) {
  test::TempDir dir;
  ReferenceScan(dir / "ref");
  TestCameraOptions co;
  co.faults = {CameraFault::Parse("black@3x2"), CameraFault::Parse("frozen@8x1")};
  FakeRig rig({}, co);
  rig.Controller(Options(dir / "s")).Run();
  const Session s = LoadSession(dir / "s");
  EXPECT_EQ(s.status, SessionStatus::kComplete);
  EXPECT_EQ(s.views[3].attempts, 3);
  EXPECT_EQ(s.views[8].attempts, 2);
  EXPECT_EQ(s.views[4].attempts, 1);
  ExpectSameViews(dir / "ref", dir / "s");
}

TEST(ScanController, AnUnpluggedCameraStopsTheScanAndResumeFinishesIt) {
  test::TempDir dir;
  ReferenceScan(dir / "ref");
  TestCameraOptions co;
  co.faults = {CameraFault::Parse("unplugged@9")};
  FakeRig rig({}, co);
  try {
    rig.Controller(Options(dir / "s")).Run();
    ADD_FAILURE();
  } catch (const CameraError& e) {
    EXPECT_EQ(ExitCodeFor(e), 3);
    EXPECT_NE(std::string(e.what()).find("unplugged"), std::string::npos);
  }
  EXPECT_NE(LoadSession(dir / "s").incomplete_reason.find("unplugged"), std::string::npos);
  // Still unplugged: the resume fails at once, before any move.
  const int moves = rig.stage->moves();
  EXPECT_THROW(rig.Controller(Options(dir / "s")).Resume(), CameraError);
  EXPECT_EQ(rig.stage->moves(), moves);
  rig.camera->Replug();
  rig.Controller(Options(dir / "s")).Resume();
  ExpectSameViews(dir / "ref", dir / "s");
}

TEST(ScanController, AFullDiskFailsTheJobAndLosesNothingWritten) {
  test::TempDir dir;
  ReferenceScan(dir / "ref");
  // Enough room for a few views: the failure lands in the middle of a frame write.
  const size_t view_bytes = fs::file_size(dir / "ref/frames/view_000.png");
  testing::FullDisk disk(6 * view_bytes);
  FakeRig rig;
  try {
    rig.Controller(Options(dir / "s"), FakeRig::Hooks(), &disk).Run();
    ADD_FAILURE() << "the full disk went unnoticed";
  } catch (const StorageError& e) {
    EXPECT_EQ(ExitCodeFor(e), 1);
    EXPECT_EQ(e.err_no(), ENOSPC);
    EXPECT_NE(std::string(e.what()).find("ENOSPC"), std::string::npos) << e.what();
  }
  EXPECT_GE(rig.stage->stops(), 1);
  // session.json is the last good state (it could not be rewritten as incomplete: the disk is full).
  const Session s = LoadSession(dir / "s", {.check_files = true, .decode_images = true});
  const int good = s.GoodViews(Pass::kObject);
  EXPECT_GT(good, 0);
  EXPECT_LT(good, 20);
  for (const auto& e : fs::directory_iterator(dir / "s/frames"))
    EXPECT_EQ(e.path().filename().string().find(".tmp-"), std::string::npos) << e.path();
  // Space freed: resume completes it, equal to the uninterrupted scan.
  FakeStageOptions same;
  same.start_deg = rig.stage->PositionDeg();
  rig.Rebuild(same);
  rig.Controller(Options(dir / "s")).Resume();
  ExpectSameViews(dir / "ref", dir / "s");
}

// The CAN log beside the session could not be written (ngarig scan's check_storage hook): the scan
// stops as on a failed frame write: StorageError (exit 1), motor stopped, session incomplete with the
// reason and the hint, and resume completes it. Also when the log fails after the last view.
TEST(ScanController, AFailedLogBesideTheSessionStopsTheScanResumably) {
  for (const int fail_after : {6, 20}) {
    SCOPED_TRACE("the log fails after view " + std::to_string(fail_after));
    test::TempDir dir;
    ReferenceScan(dir / "ref");
    FakeRig rig;
    bool log_failed = false;
    ScanHooks hooks = FakeRig::Hooks();
    hooks.on_view = [&](const ScanProgress& p) {
      if (p.index + 1 == fail_after) log_failed = true;
    };
    hooks.check_storage = [&] {
      if (log_failed) throw StorageError("writing the CAN log failed: File too large", "free disk space, then resume");
    };
    try {
      rig.Controller(Options(dir / "s"), hooks).Run();
      ADD_FAILURE() << "the failed log went unnoticed";
    } catch (const StorageError& e) {
      EXPECT_EQ(ExitCodeFor(e), 1);
    }
    EXPECT_GE(rig.stage->stops(), 1);
    const Session s = LoadSession(dir / "s", {.check_files = true, .decode_images = true});
    EXPECT_EQ(s.status, SessionStatus::kIncomplete);
    EXPECT_NE(s.incomplete_reason.find("CAN log"), std::string::npos) << s.incomplete_reason;
    EXPECT_NE(s.incomplete_reason.find("free disk space"), std::string::npos) << s.incomplete_reason;
    EXPECT_EQ(s.GoodViews(Pass::kObject), fail_after);
    FakeStageOptions same;
    same.start_deg = rig.stage->PositionDeg();
    rig.Rebuild(same);
    rig.Controller(Options(dir / "s")).Resume();
    ExpectSameViews(dir / "ref", dir / "s");
  }
}

TEST(ScanController, SigintAtARandomViewThenResumeEqualsAnUninterruptedScan) {
  test::TempDir dir;
  ReferenceScan(dir / "ref");
  auto rng = test::Rng(5);
  const int k = static_cast<int>(rng() % 18) + 1;  // 1..18
  SCOPED_TRACE("SIGINT after view " + std::to_string(k));
  FakeRig rig;
  {
    SignalCancellation signals;
    ScanHooks hooks = FakeRig::Hooks();
    hooks.cancel_requested = [&] { return signals.Poll(); };
    hooks.on_view = [&](const ScanProgress& p) {
      if (p.index == k) std::raise(SIGINT);
    };
    try {
      rig.Controller(Options(dir / "s"), hooks).Run();
      ADD_FAILURE() << "SIGINT did not stop the scan";
    } catch (const ScanCancelled& e) {
      EXPECT_EQ(ExitCodeFor(e), 1);
      EXPECT_NE(std::string(e.what()).find("SIGINT"), std::string::npos);
    }
    EXPECT_EQ(signals.signal(), SIGINT);
  }
  EXPECT_GE(rig.stage->stops(), 1);
  Session s = LoadSession(dir / "s");
  EXPECT_EQ(s.status, SessionStatus::kIncomplete);
  EXPECT_NE(s.incomplete_reason.find("interrupted by SIGINT"), std::string::npos);
  EXPECT_EQ(s.GoodViews(Pass::kObject), k + 1);
  FakeStageOptions same;
  same.start_deg = rig.stage->PositionDeg();
  rig.Rebuild(same);
  const ScanResult r = rig.Controller(Options(dir / "s")).Resume();
  EXPECT_FALSE(r.homed);
  EXPECT_EQ(r.views_skipped, k + 1);
  ExpectSameViews(dir / "ref", dir / "s");
  EXPECT_THROW(rig.Controller(Options(dir / "s")).Resume(), InputError) << "a complete session cannot be resumed";
}

TEST(ScanController, CancelDuringTheSettleWaitStopsPromptly) {
  test::TempDir dir;
  FakeRig rig;
  ScanOptions o = Options(dir / "s");
  o.extra_settle_ms = 5000;
  int polls = 0;
  ScanHooks hooks = FakeRig::Hooks();
  hooks.cancel_requested = [&]() -> std::optional<std::string> {
    return ++polls > 40 ? std::optional<std::string>("cancelled by the test") : std::nullopt;
  };
  EXPECT_THROW(rig.Controller(o, hooks).Run(), ScanCancelled);
  EXPECT_LT(LoadSession(dir / "s").GoodViews(Pass::kObject), 2);
}

TEST(ScanController, BackgroundPassComesFirstWithAPromptBetween) {
  test::TempDir dir;
  TestCameraOptions co;
  co.object_present = false;
  FakeRig rig({}, co);
  ScanOptions o = Options(dir / "s");
  o.background_pass = true;
  o.steps = 5;
  o.step_deg = 72;
  int prompts = 0;
  ScanHooks hooks = FakeRig::Hooks();
  hooks.between_passes = [&](const fs::path& session) {
    ++prompts;
    EXPECT_EQ(session, dir / "s");
    EXPECT_DOUBLE_EQ(rig.stage->PositionDeg(), 0.0);
    EXPECT_EQ(LoadSession(session).GoodViews(Pass::kBackground), 5);
    rig.camera->SetObjectPresent(true);
  };
  rig.Controller(o, hooks).Run();
  EXPECT_EQ(prompts, 1);
  const Session s = LoadSession(dir / "s");
  ASSERT_EQ(s.background.size(), 5u);
  ASSERT_EQ(s.views.size(), 5u);
  EXPECT_TRUE(fs::exists(dir / "s/background/view_004.png"));
  EXPECT_NE(ReadBytes(dir / "s/background/view_002.png"), ReadBytes(dir / "s/frames/view_002.png"));
}

TEST(ScanController, ResumeInTheBackgroundPassPromptsOnceTheObjectPassStarts) {
  test::TempDir dir;
  TestCameraOptions co;
  co.object_present = false;
  FakeStageOptions so;
  so.fault_at_move = 2;  // during the background pass
  FakeRig rig(so, co);
  ScanOptions o = Options(dir / "s");
  o.background_pass = true;
  o.steps = 4;
  o.step_deg = 90;
  int prompts = 0;
  ScanHooks hooks = FakeRig::Hooks();
  hooks.between_passes = [&](const fs::path&) {
    ++prompts;
    rig.camera->SetObjectPresent(true);
  };
  EXPECT_THROW(rig.Controller(o, hooks).Run(), fw::HardwareError);
  EXPECT_EQ(prompts, 0);
  FakeStageOptions same;
  same.start_deg = rig.stage->PositionDeg();
  rig.Rebuild(same, co);
  ScanOptions plain = Options(dir / "s");  // geometry and passes come from the session
  rig.Controller(plain, hooks).Resume();
  EXPECT_EQ(prompts, 1);
  const Session s = LoadSession(dir / "s");
  EXPECT_EQ(s.GoodViews(Pass::kBackground), 4);
  EXPECT_EQ(s.GoodViews(Pass::kObject), 4);
}

TEST(ScanController, ReplayingARecordedSessionReproducesItsFramesBitForBit) {
  test::TempDir dir;
  ReferenceScan(dir / "ref");
  FakeRig rig;
  RecordedCamera replay(dir / "ref", rig.clock);
  ScanController c(Options(dir / "replay"), RigDescription{"recorded", "", "fake"}, *rig.stage, replay, rig.Env(),
                   FakeRig::Hooks());
  c.Run();
  ExpectSameViews(dir / "ref", dir / "replay");
  const Session s = LoadSession(dir / "replay");
  EXPECT_EQ(s.camera.backend, "recorded");
  EXPECT_EQ(s.rig.kind, "recorded");
}

TEST(ScanController, ResumeRefusesAnotherCameraSize) {
  test::TempDir dir;
  FakeStageOptions so;
  so.fault_at_move = 3;
  FakeRig rig(so);
  EXPECT_THROW(rig.Controller(Options(dir / "s")).Run(), fw::HardwareError);
  TestCameraOptions bigger;
  bigger.width_px = 640;
  bigger.height_px = 480;
  rig.Rebuild({}, bigger);
  try {
    rig.Controller(Options(dir / "s")).Resume();
    ADD_FAILURE();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("640x480"), std::string::npos) << e.what();
  }
  EXPECT_EQ(rig.stage->moves(), 0);
}

TEST(ScanController, WritingInLineGivesTheSameSessionAndTheSameFaultHandling) {
  test::TempDir dir;
  ReferenceScan(dir / "ref");
  ScanOptions o = Options(dir / "sync");
  o.overlap_writes = false;
  FakeRig rig;
  rig.Controller(o).Run();
  ExpectSameViews(dir / "ref", dir / "sync");
  // A full disk with in-line writes: the view being written is not in the session.
  testing::FullDisk disk(3 * fs::file_size(dir / "ref/frames/view_000.png"));
  FakeRig rig2;
  ScanOptions o2 = Options(dir / "full");
  o2.overlap_writes = false;
  EXPECT_THROW(rig2.Controller(o2, FakeRig::Hooks(), &disk).Run(), StorageError);
  const Session s = LoadSession(dir / "full", {.check_files = true, .decode_images = true});
  EXPECT_GT(s.GoodViews(Pass::kObject), 0);
  EXPECT_LT(s.GoodViews(Pass::kObject), 5);
}

TEST(ScanController, ExitCodes) {
  EXPECT_EQ(ExitCodeFor(InputError("x")), 2);
  EXPECT_EQ(ExitCodeFor(fw::InputError("x")), 2);
  EXPECT_EQ(ExitCodeFor(CameraError("x", "y")), 3);
  EXPECT_EQ(ExitCodeFor(fw::CanTimeoutError("x", "y")), 3);
  EXPECT_EQ(ExitCodeFor(StorageError("x", "y", ENOSPC)), 1);
  EXPECT_EQ(ExitCodeFor(ScanCancelled("x")), 1);
}

}  // namespace
}  // namespace ngarig::acq
