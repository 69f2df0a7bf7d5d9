// ngarig scan (--sim | --can IFACE --camera DEV) --out SESSION [--config FILE] [--resume SESSION]
//             [--sim-rig FILE]
// Scans the object on the turntable: check options and devices, home, 20 absolute moves of 18 deg with a
// checked frame after each settle, every frame and session.json written atomically, the CAN traffic in
// SESSION/can.log. SIGINT/SIGTERM stop the motor and leave the session resumable (--resume).
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <chrono>
#include <csignal>
#include <filesystem>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <thread>

#include "command.h"
#include "ngarig/firmware_iface/open_can_bus.h"
#include "ngarig/app/stages.h"
#include "ngarig/acquisition/errors.h"
#include "ngarig/acquisition/recorded_camera.h"
#include "ngarig/acquisition/scan_config.h"
#include "ngarig/acquisition/scan_controller.h"
#include "ngarig/acquisition/test_camera.h"
#include "ngarig/acquisition/turntable_stage.h"
#include "ngarig/acquisition/v4l2_camera.h"
#include "ngarig/app/cli.h"
#include "ngarig/app/rig_config.h"
#include "ngarig/firmware_iface/candump_log.h"
#include "ngarig/firmware_iface/canopen_error.h"
#include "ngarig/firmware_iface/socketcan_bus.h"
#include "ngarig/firmware_iface/turntable.h"
#include "ngarig/planner/mesh_io.h"
#include "ngarig/sim/render.h"
#include "ngarig/sim/sim_camera_adapter.h"
#include "ngarig/sim/sim_drive.h"
#include "ngarig/sim/sim_faults.h"
#include "ngarig/firmware_iface/virtual_bus.h"

namespace ngarig::app {
namespace {

namespace fs = std::filesystem;

struct ScanArgs {
  bool sim = false;
  std::string can, camera, out, config, resume, sim_rig, sim_faults;
  std::vector<std::string> set;  // --set SECTION.KEY=VALUE over the configuration's scan sections
};

// The camera named by --camera: "test[:FAULT,...]" (the test pattern at the drive's actual angle), a
// session folder (its recorded frames), or a V4L2 device path or index.
std::unique_ptr<acq::Camera> MakeCamera(const std::string& spec, const acq::ScanConfig& cfg, const fw::Clock& clock,
                                        std::function<double()> angle, acq::TestCamera** test_camera) {
  if (spec == "test" || spec.rfind("test:", 0) == 0) {
    acq::TestCameraOptions o;
    if (spec.size() > 5) {
      std::stringstream ss(spec.substr(5));
      for (std::string f; std::getline(ss, f, ',');) o.faults.push_back(acq::CameraFault::Parse(f));
    }
    auto cam = std::make_unique<acq::TestCamera>(o, std::move(angle), clock);
    *test_camera = cam.get();
    return cam;
  }
  std::error_code ec;
  if (fs::is_directory(spec, ec) && fs::exists(fs::path(spec) / acq::kSessionFileName, ec))
    return std::make_unique<acq::RecordedCamera>(spec, clock);
  acq::V4l2CameraOptions o = cfg.camera;
  o.device = spec;
  return std::make_unique<acq::V4l2Camera>(o, clock);
}

ScanStageOptions ToStageOptions(const ScanArgs& a) {
  if (a.out.empty() && a.resume.empty()) throw acq::InputError("ngarig scan: give --out SESSION (or --resume SESSION)");
  if (!a.out.empty() && !a.resume.empty() && fs::weakly_canonical(a.out) != fs::weakly_canonical(a.resume))
    throw acq::InputError("ngarig scan: --out and --resume name different sessions; give only --resume SESSION");
  ScanStageOptions o;
  o.sim = a.sim;
  o.can = a.can;
  o.camera = a.camera;
  o.sim_rig = a.sim_rig;
  o.sim_faults = a.sim_faults;
  o.resume = !a.resume.empty();
  o.dir = o.resume ? fs::path(a.resume) : fs::path(a.out);
  // --config: a rig.yaml (`ngarig config init`; every section checked, its scan, checks, camera and drive
  // sections used, and rig.sim_rig for --sim) or a file of those four sections alone.
  if (!a.config.empty()) {
    const RigConfig rc = LoadRigConfig(a.config);
    o.config = acq::ParseScanConfig(rc.scan_yaml, a.config);
    if (o.sim_rig.empty() && a.sim) o.sim_rig = rc.sim_rig;
    // With a real drive and no --camera: the configuration's camera (rig.camera_device, else camera.device).
    if (o.camera.empty() && !a.sim) o.camera = !rc.camera_device.empty() ? rc.camera_device : o.config.camera.device;
  }
  std::string set_words;
  for (const std::string& kv : a.set) {
    acq::SetScanConfigWord(o.config, kv);
    set_words += " --set " + kv;
  }
  if (!a.set.empty()) acq::CheckScanConfig(o.config, "--set");
  o.resume_command = fmt::format("ngarig scan {}{}{}{} --resume {}", a.sim ? std::string("--sim") : "--can " + a.can,
                                 a.camera.empty() ? "" : " --camera " + a.camera,
                                 a.config.empty() ? "" : " --config " + a.config, set_words, o.dir.string());
  return o;
}

}  // namespace

void CancelToken::Cancel(const std::string& reason) {
  // The stop runs under the lock (it must not block: Turntable::RequestStop is an atomic store), so the
  // scan's SetStop({}) before its turntable goes waits for a cancel in flight instead of racing it.
  std::lock_guard lk(mu_);
  if (!reason_) reason_ = reason;
  if (stop_) stop_();
}

std::optional<std::string> CancelToken::reason() const {
  std::lock_guard lk(mu_);
  return reason_;
}

void CancelToken::SetStop(std::function<void()> stop) {
  std::lock_guard lk(mu_);
  stop_ = std::move(stop);
}

std::vector<std::string> ScanStageCommand(const ScanStageOptions& o, const fs::path& scan_config_file) {
  std::vector<std::string> v = {"ngarig", "scan"};
  if (o.sim) {
    v.push_back("--sim");
    if (!o.sim_rig.empty()) v.insert(v.end(), {"--sim-rig", o.sim_rig});
    if (!o.sim_faults.empty()) v.insert(v.end(), {"--sim-faults", o.sim_faults});
  } else {
    v.insert(v.end(), {"--can", o.can});
  }
  if (!o.camera.empty()) v.insert(v.end(), {"--camera", o.camera});
  if (!scan_config_file.empty()) v.insert(v.end(), {"--config", scan_config_file.string()});
  v.insert(v.end(), {o.resume ? "--resume" : "--out", o.dir.string()});
  return v;
}

namespace {

// What a scan drives: the bus (the in-process virtual bus with the sim drive, or SocketCAN), the camera,
// the CAN log and the turntable. Built in this order by OpenScanRig; ~ScanRig takes the turntable (and
// its heartbeat thread) down first, logs the sim drive's ground truth once ngarig has let go of it, and
// then the members go in reverse order: the log, the camera, the sim drive, the buses last.
struct ScanRig {
  fw::SteadyClock clock;
  std::unique_ptr<fw::CanBus> bus;
  std::unique_ptr<fw::VirtualBus> sim_bus;
  std::unique_ptr<sim::SimDriveRunner> sim_drive;
  std::unique_ptr<sim::BusOffSchedule> bus_off;  // a timed bus-off of the channel (--sim-faults bus_off)
  std::function<double()> angle;                 // the shaft's angle, for the cameras that render it
  acq::TestCamera* test_camera = nullptr;
  sim::SimCameraAdapter* sim_camera = nullptr;
  std::shared_ptr<const sim::Scene> sim_scene;   // the rendered rig's scene: its object is the truth
  std::unique_ptr<acq::Camera> camera;
  std::unique_ptr<fw::CandumpLogger> logger;
  std::unique_ptr<fw::LoggingCanBus> logged;
  std::unique_ptr<fw::Turntable> turntable;

  ScanRig() = default;
  ScanRig(const ScanRig&) = delete;
  ScanRig& operator=(const ScanRig&) = delete;
  ~ScanRig() {
    turntable.reset();
    // With --sim, what the motor really does whatever reached the bus (`ngarig bench faults` reads it).
    if (!sim_drive) return;
    const sim::SimDriveSnapshot t = sim_drive->Snapshot();
    spdlog::info("sim drive at exit (ground truth, not from the bus): state={} velocity_counts_s={:.1f} "
                 "heartbeat_losses={} held_up={}",
                 sim::ToString(t.state), t.velocity_counts_s, t.heartbeat_losses, t.held_up);
  }
};

// The simulated drive in real time on its own thread, behind the in-process virtual bus.
void OpenSimDrive(const ScanStageOptions& a, ScanRig& rig) {
  sim::SimFaults faults;
  if (!a.sim_faults.empty()) faults = sim::SimFaults::FromJsonFile(a.sim_faults);
  fw::VirtualBusOptions to_master, to_drive;
  to_master.faults = faults.bus_to_master;
  to_drive.faults = faults.bus_to_drive;
  const std::string channel = "ngarig-scan-sim";
  rig.bus = std::make_unique<fw::VirtualBus>(channel, to_master);
  rig.sim_bus = std::make_unique<fw::VirtualBus>(channel, to_drive);
  sim::SimDriveOptions so;
  so.node_id = static_cast<uint8_t>(a.config.drive.node_id);
  so.counts_per_rev = static_cast<int32_t>(a.config.drive.CountsPerRev());
  so.faults = faults.drive;
  rig.sim_drive = std::make_unique<sim::SimDriveRunner>(*rig.sim_bus, so);
  rig.bus_off = std::make_unique<sim::BusOffSchedule>(*rig.sim_bus, faults);
  sim::SimDriveRunner* runner = rig.sim_drive.get();
  rig.angle = [runner] { return runner->Snapshot().shaft_deg; };
}

// The camera, opened: the rendered rig (docs/sim-rig.md) at the sim drive's actual shaft angle (--sim), or
// at the position the drive reports (--can IFACE --camera sim: a simulated drive in another process); else
// --camera's test pattern, recording or V4L2 device.
void OpenScanCamera(const ScanStageOptions& a, ScanRig& rig) {
  if ((a.sim && a.camera.empty()) || a.camera == "sim") {
    sim::RigConfig rig_config;
    if (!a.sim_rig.empty()) rig_config = sim::LoadRig(a.sim_rig);
    rig.sim_scene = std::make_shared<const sim::Scene>(rig_config);
    auto cam = std::make_unique<sim::SimCameraAdapter>(rig.sim_scene, rig.angle, rig.clock);
    rig.sim_camera = cam.get();
    rig.camera = std::move(cam);
  } else {
    if (!a.sim_rig.empty())
      throw acq::InputError("ngarig scan: --sim-rig is for the rendered camera (--sim without --camera, or --camera sim)");
    rig.camera = MakeCamera(a.camera, a.config, rig.clock, rig.angle, &rig.test_camera);
  }
  rig.camera->Open();  // the camera first: a missing one is reported before the bus is touched (exit 3)
}

// The CAN traffic of the scan goes to SESSION/can.log (appended on resume), and the turntable talks through
// that log. A folder left by a start that failed before session.json keeps that start's log as can.log.N.
void OpenLoggedTurntable(const ScanStageOptions& a, ScanRig& rig) {
  if (!a.sim) {
    rig.bus = fw::OpenCanBus(a.can);
  }
  fs::create_directories(a.dir);
  if (!a.resume)
    if (const fs::path kept = acq::KeepFailedStartLog(a.dir); !kept.empty())
      spdlog::info("{}: a scan failed here before it began; its CAN log is kept as {}", a.dir.string(),
                   kept.filename().string());
  fw::CandumpLoggerOptions lo;
  lo.append = a.resume;
  rig.logger = std::make_unique<fw::CandumpLogger>(a.dir / "can.log", lo);
  fw::LoggingCanBusOptions bo;
  bo.log_iface = a.sim ? "simcan0" : a.can;
  rig.logged = std::make_unique<fw::LoggingCanBus>(*rig.bus, *rig.logger, bo);
  rig.turntable = std::make_unique<fw::Turntable>(*rig.logged, rig.clock, a.config.drive);
}

// The rig, opened in the order that reports a missing device before the motor is touched.
void OpenScanRig(const ScanStageOptions& a, ScanRig& rig) {
  if (a.sim) OpenSimDrive(a, rig);
  else rig.angle = [t = &rig.turntable] { return *t ? (*t)->PositionDeg() : 0.0; };
  OpenScanCamera(a, rig);
  OpenLoggedTurntable(a, rig);
}

acq::ScanHooks ScanHooksFor(const ScanStageOptions& a, ScanRig& rig) {
  acq::ScanHooks hooks;
  hooks.cancel_requested = [cancel = a.cancel, signals = a.handle_signals]() -> std::optional<std::string> {
    if (cancel)
      if (auto why = cancel->reason()) return why;
    if (!signals) return std::nullopt;
    const int sig = fw::StopOnSignal::Received();
    if (sig == 0) return std::nullopt;
    return std::string(sig == SIGINT ? "interrupted by SIGINT" : sig == SIGTERM ? "terminated by SIGTERM"
                                                                               : "stopped by a signal");
  };
  hooks.check_storage = [logger = rig.logger.get(), log = a.dir / "can.log"] {
    if (logger->failed_writes() == 0) return;
    const std::string e = logger->last_error();
    const bool full = e.find("space") != std::string::npos || e.find("too large") != std::string::npos ||
                      e.find("quota") != std::string::npos;
    throw acq::StorageError(
        fmt::format("writing the CAN log {} failed: {} (it holds the traffic up to its last whole line)", log.string(), e),
        full ? "free disk space (or lift the file size limit), then `ngarig scan --resume SESSION`"
             : "check the disk and the folder, then `ngarig scan --resume SESSION`");
  };
  hooks.on_view = [](const acq::ScanProgress& p) {
    std::cout << fmt::format("{:<10} view {:>3}/{}  commanded {:8.3f} deg  reached {:8.3f} deg  {:5.2f} s{}\n",
                             acq::PassName(p.pass), p.index + 1, p.steps, p.commanded_deg, p.reported_deg,
                             std::chrono::duration<double>(p.view_time).count(),
                             p.attempts > 1 ? fmt::format("  ({} attempts)", p.attempts) : std::string())
              << std::flush;
  };
  const bool recorded = dynamic_cast<acq::RecordedCamera*>(rig.camera.get()) != nullptr;
  hooks.between_passes = [test_camera = rig.test_camera, sim_camera = rig.sim_camera, recorded,
                          sim = a.sim](const fs::path&) {
    if (recorded) return;  // the recording holds both passes
    if (sim && (test_camera || sim_camera)) {
      if (test_camera) test_camera->SetObjectPresent(true);
      if (sim_camera) sim_camera->SetObjectPresent(true);
      std::cout << "background pass done; the simulated object is placed on the turntable\n";
      return;
    }
    std::cout << "background pass done: place the object on the turntable, then press Enter\n" << std::flush;
    std::string line;
    if (!std::getline(std::cin, line)) throw acq::ScanCancelled("no object placed (stdin closed after the background pass)");
  };
  return hooks;
}

// Checks the options and the folder before any device is touched (exit 2).
void CheckScanStage(const ScanStageOptions& a, acq::ScanOptions& options) {
  if (a.sim == !a.can.empty()) throw acq::InputError("ngarig scan: give exactly one of --sim or --can IFACE");
  if (!a.sim_faults.empty() && !a.sim) throw acq::InputError("ngarig scan: --sim-faults is for the simulated drive (--sim)");
  if (!a.can.empty() && a.camera.empty())
    throw acq::InputError("ngarig scan --can: give the camera too (--camera /dev/video0)");
  if (a.dir.empty()) throw acq::InputError("ngarig scan: give --out SESSION (or --resume SESSION)");
  options = a.config.scan;
  options.out_dir = a.dir;
  if (a.resume) {
    acq::LoadSession(a.dir);  // a malformed or missing session
    return;
  }
  options.Check();
  if (!acq::IsUnstartedSessionFolder(a.dir))
    throw acq::InputError(fmt::format("session folder {} exists and is not empty: choose a new --out, or continue "
                                      "that session with --resume {}",
                                      a.dir.string(), a.dir.string()));
}

}  // namespace

int RunScanStage(const ScanStageOptions& a) {
  acq::ScanOptions options;
  CheckScanStage(a, options);
  ScanStageOptions again = a;
  again.resume = true;
  const std::string resume_command = !a.resume_command.empty() ? a.resume_command : ShellJoined(ScanStageCommand(again, {}));

  ScanRig rig;
  OpenScanRig(a, rig);
  std::unique_ptr<fw::StopOnSignal> stop_on_signal;
  if (a.handle_signals) stop_on_signal = fw::InstallStopOnSignal(*rig.turntable);
  // A caller's cancellation (the panel's Abort) stops the turntable at once, as a signal does.
  struct StopOnCancel {
    CancelToken* token;
    ~StopOnCancel() {
      if (token) token->SetStop({});
    }
  } stop_on_cancel{a.cancel};
  if (a.cancel) a.cancel->SetStop([t = rig.turntable.get()] { t->RequestStop(); });
  acq::TurntableStage stage(*rig.turntable, a.sim ? "sim drive (in-process, real time)"
                                                  : fmt::format("CiA 402 drive, node {} on {}", a.config.drive.node_id, a.can));
  const acq::ScanHooks hooks = ScanHooksFor(a, rig);
  // With a background pass still to do, the simulated object is not on the plate yet.
  bool background_pending = options.background_pass && !a.resume;
  if (a.resume) {
    const acq::Session s = acq::LoadSession(a.dir);
    background_pending = s.rig.background_pass && s.GoodViews(acq::Pass::kObject) == 0;
  }
  if (background_pending && rig.test_camera) rig.test_camera->SetObjectPresent(false);
  if (background_pending && rig.sim_camera) rig.sim_camera->SetObjectPresent(false);

  acq::ScanEnvironment env;
  env.clock = &rig.clock;
  env.sleep = [](std::chrono::nanoseconds d) { std::this_thread::sleep_for(d); };
  env.producer = VersionString();
  const acq::RigDescription description{a.sim ? "sim" : "can", a.sim ? "" : a.can, stage.Describe()};
  acq::ScanController controller(options, description, stage, *rig.camera, env, hooks);
  std::cout << fmt::format("ngarig scan {} -> {}{}\n", a.sim ? "--sim" : "--can " + a.can, a.dir.string(),
                           a.resume ? " (resume)" : "");
  try {
    const acq::ScanResult r = a.resume ? controller.Resume() : controller.Run();
    // A rendered scan keeps the object's true mesh (table frame), as `ngarig sim render` does:
    // `ngarig reconstruct` then measures itself against it (quality.json against_truth, truth_error.png).
    if (rig.sim_scene && !rig.sim_scene->object().faces.empty()) {
      fs::create_directories(a.dir / "ground_truth");
      planner::SaveMesh(rig.sim_scene->object(), a.dir / "ground_truth" / "object.ply");
    }
    const double total = std::chrono::duration<double>(r.elapsed).count();
    const double motion = std::chrono::duration<double>(r.home_time + r.move_time + r.settle_time).count();
    std::cout << fmt::format("session {} complete: {} views captured{} in {:.2f} s (homing, moving and settling {:.2f} s)\n",
                             a.dir.string(), r.views_captured,
                             r.views_skipped ? fmt::format(", {} kept from before", r.views_skipped) : std::string(),
                             total, motion);
    rig.turntable->Stop();
    return kExitOk;
  } catch (const acq::ScanCancelled& e) {
    spdlog::error("scan stopped: {}; the motor was stopped. Continue with: {}", e.what(), resume_command);
    return kExitJobFailed;
  } catch (const acq::StorageError& e) {
    spdlog::error("writing the session failed: {} — {}", e.what(), e.hint());
    return kExitStorage;
  } catch (const fw::InterruptedError& e) {
    spdlog::error("{}; continue with: {}", e.what(), resume_command);
    return kExitJobFailed;
  }
}

void RegisterScanCommand(CLI::App& app, CommandAction& action) {
  auto a = std::make_shared<ScanArgs>();
  auto* scan = app.add_subcommand(
      "scan", "Scan the object: 20 moves of 18 deg, a frame after each (--sim | --can IFACE --camera DEV)");
  scan->add_flag("--sim", a->sim, "use the in-process simulated drive (virtual CAN bus, real time)");
  scan->add_option("--can", a->can, "CAN interface of the turntable drive (e.g. can0; virtual:NAME: the in-process virtual bus)");
  scan->add_option("--camera", a->camera,
                   "camera: a V4L2 device (/dev/video0 or 0), a recorded session folder, sim (the rendered rig), or test[:FAULT,...]");
  scan->add_option("--out", a->out, "the new session folder");
  scan->add_option("--config", a->config,
                   "the rig configuration (rig.yaml, `ngarig config init`: every section checked, its scan, checks, "
                   "camera and drive sections and rig.sim_rig used) or a file of those sections alone (docs/rig-config.md)");
  scan->add_option("--resume", a->resume, "continue an incomplete session after its last good view");
  scan->add_option("--set", a->set,
                   "SECTION.KEY=VALUE over the configuration, for sections scan, checks, camera and drive (every key "
                   "`ngarig config init` lists), e.g. --set drive.profile_velocity_deg_s=45; repeatable");
  scan->add_option("--sim-rig", a->sim_rig, "with --sim: the simulated rig file for the rendered camera (docs/sim-rig.md)");
  scan->add_option("--sim-faults", a->sim_faults,
                   "with --sim: fault injection for the simulated drive (JSON, keys in docs/sim-drive.md)");
  scan->callback([&action, a] { action = [a] { return RunScanStage(ToStageOptions(*a)); }; });
}

}  // namespace ngarig::app
