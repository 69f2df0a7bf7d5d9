// The scan on the real stack: fw::Turntable (CANopen + CiA 402) driving sim::SimDrive over an in-process
// VirtualBus, on a ManualClock advanced 1 ms per idle (deterministic, instant), with the CAN traffic
// logged to the session's can.log, and a camera rendering at the drive's ACTUAL shaft angle at capture
// time. Faults: a drive fault mid-scan, heartbeat loss, a reboot, SIGINT at a random view; each resumed.
#include <gtest/gtest.h>

#include <csignal>
#include <filesystem>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "ngarig/acquisition/errors.h"
#include "ngarig/acquisition/scan_controller.h"
#include "ngarig/acquisition/test_camera.h"
#include "ngarig/acquisition/turntable_stage.h"
#include "ngarig/firmware_iface/candump_log.h"
#include "ngarig/firmware_iface/canopen_error.h"
#include "ngarig/firmware_iface/turntable.h"
#include "ngarig/sim/sim_camera_adapter.h"
#include "ngarig/sim/sim_drive.h"
#include "ngarig/firmware_iface/virtual_bus.h"
#include "ngarig/test/support.h"
#include "ngarig/test/virtual_bus_checks.h"
#include "scan_fixture.h"

namespace ngarig::acq {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
using testing::ReadBytes;

const test::PostTestCheck kNoLeakedBuses("virtual CAN buses", test::VirtualBusesStillOpen);

std::string UniqueChannel() {
  static int n = 0;
  return "scan-stack-" + std::to_string(++n);
}

// The drive side of the rig: lives across "process restarts" of the master side.
struct SimDriveSide {
  fw::ManualClock clock{std::chrono::seconds(10)};
  std::string channel = UniqueChannel();
  fw::VirtualBus bus{channel};
  sim::SimDrive drive;
  explicit SimDriveSide(sim::SimDriveOptions o) : drive(bus, clock, std::move(o)) { drive.PowerOn(); }
  void Tick() {
    clock.Advance(1ms);
    drive.Poll();
  }
  void Sleep(std::chrono::nanoseconds d) {
    for (; d >= 1ms; d -= 1ms) Tick();
    if (d > 0ns) {
      clock.Advance(d);
      drive.Poll();
    }
  }
};

// The master side, as one `ngarig scan` process: bus, can.log, turntable, stage, camera.
struct MasterSide {
  SimDriveSide& d;
  fw::VirtualBus bus;
  std::unique_ptr<fw::CandumpLogger> logger;
  std::unique_ptr<fw::LoggingCanBus> logged;
  std::unique_ptr<fw::Turntable> turntable;
  std::unique_ptr<TurntableStage> stage;
  std::unique_ptr<TestCamera> camera;

  MasterSide(SimDriveSide& drive_side, const fs::path& session, bool append) : d(drive_side), bus(d.channel) {
    fs::create_directories(session);
    fw::CandumpLoggerOptions lo;
    lo.append = append;
    logger = std::make_unique<fw::CandumpLogger>(session / "can.log", lo);
    fw::LoggingCanBusOptions bo;
    bo.log_iface = "simcan0";
    logged = std::make_unique<fw::LoggingCanBus>(bus, *logger, bo);
    turntable = std::make_unique<fw::Turntable>(*logged, d.clock, fw::TurntableOptions{}, [this] { d.Tick(); });
    stage = std::make_unique<TurntableStage>(*turntable, "sim drive");
    camera = std::make_unique<TestCamera>(TestCameraOptions{}, [this] { return d.drive.ShaftDeg(); }, d.clock);
  }
  // Time passes for the drive and for ngarig's heartbeat (the turntable's loop does not run).
  void Sleep(std::chrono::nanoseconds t) {
    for (; t >= 1ms; t -= 1ms) {
      d.Tick();
      turntable->Service();
    }
    d.Sleep(t);
  }
  ScanController Controller(const fs::path& out, ScanHooks hooks = testing::FakeRig::Hooks()) {
    ScanEnvironment env;
    env.clock = &d.clock;
    env.sleep = [this](std::chrono::nanoseconds t) { Sleep(t); };
    env.producer = "ngarig test";
    ScanOptions o;
    o.out_dir = out;
    return ScanController(o, RigDescription{"sim", "simcan0", "sim drive"}, *stage, *camera, env, std::move(hooks));
  }
};

void ExpectSameFrames(const fs::path& a, const fs::path& b) {
  const Session sa = LoadSession(a), sb = LoadSession(b);
  ASSERT_EQ(sa.views.size(), sb.views.size());
  for (size_t i = 0; i < sa.views.size(); ++i) {
    EXPECT_EQ(sa.views[i].commanded_deg, sb.views[i].commanded_deg);
    EXPECT_NEAR(*sa.views[i].reported_deg, *sb.views[i].reported_deg, 0.002);
    EXPECT_TRUE(ReadBytes(a / sa.views[i].file) == ReadBytes(b / sb.views[i].file)) << sa.views[i].file << " differs";
  }
}

void Reference(const fs::path& out) {
  SimDriveSide d(sim::SimDriveOptions{});
  MasterSide m(d, out, false);
  m.Controller(out).Run();
}

TEST(ScanSimStack, ScansOverCanopenWithTheCanTrafficLogged) {
  test::TempDir dir;
  SimDriveSide d(sim::SimDriveOptions{});
  const fs::path out = dir / "s";
  const auto t0 = d.clock.Now();
  ScanResult r;
  {
    MasterSide m(d, out, false);
    r = m.Controller(out).Run();
    EXPECT_EQ(r.views_captured, 20);
    EXPECT_NEAR(m.stage->PositionDeg(), 0.0, 0.01);
  }
  const Session s = LoadSession(out, {.check_files = true, .decode_images = true});
  EXPECT_EQ(s.status, SessionStatus::kComplete);
  ASSERT_EQ(s.views.size(), 20u);
  for (const auto& v : s.views) EXPECT_NEAR(*v.reported_deg, *v.commanded_deg, 0.01) << v.index;
  // The camera saw the table where the drive really was: within the drive's position window.
  EXPECT_NEAR(d.drive.ShaftDeg(), 0.0, 0.01);
  const auto log = fw::ReadCandumpLog(out / "can.log");
  EXPECT_GT(log.size(), 500u);
  bool setpoint_seen = false;
  for (const auto& rec : log) setpoint_seen = setpoint_seen || (rec.frame.id == 0x201);  // RPDO1 of node 1
  EXPECT_TRUE(setpoint_seen);
  EXPECT_EQ(s.can_log, "can.log");
  // Simulated time: the drive's motion plus the settles (and CANopen set-up), all on the ManualClock.
  EXPECT_GT(d.clock.Now() - t0, 20 * 200ms);
  EXPECT_EQ(r.settle_time, 21 * 200ms);
}

TEST(ScanSimStack, ADriveFaultMidScanIsAHardwareFaultAndResumeEqualsAnUninterruptedScan) {
  test::TempDir dir;
  Reference(dir / "ref");
  sim::SimDriveOptions o;
  o.faults.fault_at_position_counts = 5 * 10240 + 5120;  // on the way from view 5 to view 6 (99 deg)
  SimDriveSide d(o);
  const fs::path out = dir / "s";
  {
    MasterSide m(d, out, false);
    try {
      m.Controller(out).Run();
      ADD_FAILURE() << "the drive fault went unnoticed";
    } catch (const fw::HardwareError& e) {
      EXPECT_EQ(ExitCodeFor(e), 3);
      EXPECT_NE(dynamic_cast<const fw::DriveFaultError*>(&e), nullptr) << e.what();
    }
    const Session s = LoadSession(out);
    EXPECT_EQ(s.status, SessionStatus::kIncomplete);
    EXPECT_EQ(s.GoodViews(Pass::kObject), 6);
    EXPECT_NE(d.drive.State(), sim::Cia402State::kOperationEnabled) << "the motor was left enabled";
  }
  {
    MasterSide m(d, out, true);  // a new `ngarig scan --resume`: Connect() resets the drive's fault
    const ScanResult r = m.Controller(out).Resume();
    EXPECT_FALSE(r.homed);
    EXPECT_EQ(r.views_captured, 14);
  }
  EXPECT_EQ(LoadSession(out).status, SessionStatus::kComplete);
  ExpectSameFrames(dir / "ref", out);
}

TEST(ScanSimStack, HeartbeatLossStopsTheScan) {
  test::TempDir dir;
  sim::SimDriveOptions o;
  o.faults.heartbeat_stops_at = 6000ms;
  SimDriveSide d(o);
  MasterSide m(d, dir / "s", false);
  try {
    m.Controller(dir / "s").Run();
    ADD_FAILURE();
  } catch (const fw::HeartbeatTimeoutError& e) {
    EXPECT_EQ(ExitCodeFor(e), 3);
    EXPECT_NE(std::string(e.what()).find("heartbeat"), std::string::npos);
  }
  const Session s = LoadSession(dir / "s");
  EXPECT_EQ(s.status, SessionStatus::kIncomplete);
  EXPECT_NE(s.incomplete_reason.find("heartbeat"), std::string::npos);
  EXPECT_GT(s.GoodViews(Pass::kObject), 0);
  EXPECT_LT(s.GoodViews(Pass::kObject), 20);
}

TEST(ScanSimStack, AfterADriveRebootTheResumeReHomes) {
  test::TempDir dir;
  sim::SimDriveOptions o;
  o.faults.reboot_at_setpoint = 9;
  SimDriveSide d(o);
  const fs::path out = dir / "s";
  {
    MasterSide m(d, out, false);
    try {
      m.Controller(out).Run();
      ADD_FAILURE();
    } catch (const fw::NodeRebootError& e) {
      EXPECT_EQ(ExitCodeFor(e), 3);
    }
    EXPECT_TRUE(m.stage->PositionLost());
  }
  const int good = LoadSession(out).GoodViews(Pass::kObject);
  EXPECT_GT(good, 0);
  {
    MasterSide m(d, out, true);  // a new process: only the recorded position tells that it was lost
    EXPECT_FALSE(m.stage->PositionLost());
    const ScanResult r = m.Controller(out).Resume();
    EXPECT_TRUE(r.homed);
    EXPECT_EQ(r.views_skipped, good);
  }
  const Session s = LoadSession(out);
  EXPECT_EQ(s.status, SessionStatus::kComplete);
  for (const auto& v : s.views) EXPECT_NEAR(*v.reported_deg, *v.commanded_deg, 0.01);
}

TEST(ScanSimStack, SigintAtARandomViewThenResumeEqualsAnUninterruptedScan) {
  test::TempDir dir;
  Reference(dir / "ref");
  auto rng = test::Rng(7);
  const int k = static_cast<int>(rng() % 18) + 1;
  SCOPED_TRACE("SIGINT after view " + std::to_string(k));
  SimDriveSide d(sim::SimDriveOptions{});
  const fs::path out = dir / "s";
  {
    MasterSide m(d, out, false);
    auto guard = fw::InstallStopOnSignal(*m.turntable);
    fw::StopOnSignal::Reset();
    ScanHooks hooks = testing::FakeRig::Hooks();
    hooks.cancel_requested = []() -> std::optional<std::string> {
      const int sig = fw::StopOnSignal::Received();
      if (sig == 0) return std::nullopt;
      return std::string(sig == SIGINT ? "interrupted by SIGINT" : "terminated by SIGTERM");
    };
    hooks.on_view = [&](const ScanProgress& p) {
      if (p.index == k) std::raise(SIGINT);
    };
    try {
      m.Controller(out, hooks).Run();
      ADD_FAILURE();
    } catch (const ScanCancelled& e) {
      EXPECT_EQ(ExitCodeFor(e), 1);
      EXPECT_NE(std::string(e.what()).find("SIGINT"), std::string::npos) << e.what();
    }
    fw::StopOnSignal::Reset();
    EXPECT_NE(d.drive.State(), sim::Cia402State::kOperationEnabled) << "the motor was left enabled";
  }
  EXPECT_EQ(LoadSession(out).GoodViews(Pass::kObject), k + 1);
  {
    MasterSide m(d, out, true);
    m.Controller(out).Resume();
  }
  ExpectSameFrames(dir / "ref", out);
  // can.log holds both runs.
  EXPECT_GT(fw::ReadCandumpLog(out / "can.log").size(), fw::ReadCandumpLog(dir / "ref/can.log").size());
}

// The rendered camera (sim::SimCameraAdapter over sim::Renderer) at the drive's actual shaft angle.
std::shared_ptr<const sim::Scene> SmallScene() {
  static const std::shared_ptr<const sim::Scene> scene = [] {
    sim::RigConfig rig;
    rig.quality.samples = 2;
    return std::make_shared<const sim::Scene>(rig);
  }();
  return scene;
}

struct RenderedMaster : MasterSide {
  std::unique_ptr<sim::SimCameraAdapter> sim_camera;
  RenderedMaster(SimDriveSide& drive_side, const fs::path& session, bool append)
      : MasterSide(drive_side, session, append) {
    sim_camera = std::make_unique<sim::SimCameraAdapter>(SmallScene(), [this] { return d.drive.ShaftDeg(); }, d.clock);
  }
  ScanController Controller(const fs::path& out, ScanHooks hooks = testing::FakeRig::Hooks(), int steps = 4) {
    ScanEnvironment env;
    env.clock = &d.clock;
    env.sleep = [this](std::chrono::nanoseconds t) { Sleep(t); };
    ScanOptions o;
    o.out_dir = out;
    o.steps = steps;
    o.step_deg = 90;
    return ScanController(o, RigDescription{"sim", "simcan0", "sim drive"}, *stage, *sim_camera, env, std::move(hooks));
  }
};

TEST(ScanSimStack, TheRenderedCameraSeesTheTableWhereTheDriveIs) {
  test::TempDir dir;
  SimDriveSide d(sim::SimDriveOptions{});
  RenderedMaster m(d, dir / "s", false);
  std::vector<double> rendered_at;
  ScanHooks hooks = testing::FakeRig::Hooks();
  hooks.on_view = [&](const ScanProgress&) { rendered_at.push_back(*m.sim_camera->last_angle_deg()); };
  m.Controller(dir / "s", hooks).Run();
  const Session s = LoadSession(dir / "s", {.check_files = true, .decode_images = true});
  ASSERT_EQ(s.views.size(), 4u);
  ASSERT_EQ(rendered_at.size(), 4u);
  EXPECT_EQ(s.camera.backend, "sim");
  EXPECT_EQ(s.camera.width_px, 640);
  for (int k = 0; k < 4; ++k) EXPECT_NEAR(rendered_at[k], 90.0 * k, 0.01) << "view " << k;
  EXPECT_NE(ReadBytes(dir / "s/frames/view_000.png"), ReadBytes(dir / "s/frames/view_001.png"));
}

TEST(ScanSimStack, WithTheRenderedCameraAResumedScanIsByteIdentical) {
  test::TempDir dir;
  {
    SimDriveSide d(sim::SimDriveOptions{});
    RenderedMaster m(d, dir / "ref", false);
    m.Controller(dir / "ref").Run();
  }
  SimDriveSide d(sim::SimDriveOptions{});
  {
    RenderedMaster m(d, dir / "s", false);
    ScanHooks hooks = testing::FakeRig::Hooks();
    bool stop = false;
    hooks.on_view = [&](const ScanProgress& p) { stop = stop || p.index == 1; };
    hooks.cancel_requested = [&]() -> std::optional<std::string> {
      return stop ? std::optional<std::string>("cancelled by the test") : std::nullopt;
    };
    EXPECT_THROW(m.Controller(dir / "s", hooks).Run(), ScanCancelled);
  }
  EXPECT_EQ(LoadSession(dir / "s").GoodViews(Pass::kObject), 2);
  {
    RenderedMaster m(d, dir / "s", true);
    m.Controller(dir / "s").Resume();
  }
  ExpectSameFrames(dir / "ref", dir / "s");
}

TEST(ScanSimStack, TheBackgroundPassRendersTheEmptyTurntable) {
  test::TempDir dir;
  SimDriveSide d(sim::SimDriveOptions{});
  RenderedMaster m(d, dir / "s", false);
  m.sim_camera->SetObjectPresent(false);
  ScanHooks hooks = testing::FakeRig::Hooks();
  hooks.between_passes = [&](const fs::path&) { m.sim_camera->SetObjectPresent(true); };
  ScanEnvironment env;
  env.clock = &d.clock;
  env.sleep = [&](std::chrono::nanoseconds t) { m.Sleep(t); };
  ScanOptions o;
  o.out_dir = dir / "s";
  o.steps = 2;
  o.step_deg = 180;
  o.background_pass = true;
  ScanController(o, RigDescription{"sim", "simcan0", "sim drive"}, *m.stage, *m.sim_camera, env, hooks).Run();
  const cv::Mat bg = cv::imread((dir / "s/background/view_000.png").string());
  const cv::Mat fg = cv::imread((dir / "s/frames/view_000.png").string());
  ASSERT_FALSE(bg.empty());
  ASSERT_FALSE(fg.empty());
  cv::Mat diff;
  cv::absdiff(bg, fg, diff);
  cv::cvtColor(diff, diff, cv::COLOR_BGR2GRAY);
  // The object covers a good part of the image; sensor noise alone changes pixels by a few levels.
  EXPECT_GT(cv::countNonZero(diff > 40), bg.total() / 50);
}

}  // namespace
}  // namespace ngarig::acq
