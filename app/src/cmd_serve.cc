// ngarig serve: appliance mode (app/include/ngarig/app/appliance.h, docs/serve.md). Waits for the panel button's
// PanelStart frame, runs the pipeline into OUT_ROOT/run-NNN-YYYYmmdd-HHMMSS, reports RigStatus
// frames, and goes back to waiting — also after a failed run. SIGTERM or SIGINT while idle: a
// clean exit (0); during a run it cancels the run (a scan stops the motor, the session stays
// resumable; a later stage finishes), and serve exits after it. The panel's Abort cancels the run the
// same way. Serve owns the signals for its whole life: each run gets its own cancellation token
// (stages.h), no handler is swapped from the worker thread.
#include <fmt/chrono.h>
#include <fmt/format.h>
#include <signal.h>
#include <spdlog/spdlog.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <memory>
#include <mutex>
#include <thread>

#include "ngarig/app/appliance.h"
#include "command.h"
#include "ngarig/acquisition/errors.h"
#include "ngarig/app/cli.h"
#include "ngarig/firmware_iface/socketcan_bus.h"
#include "ngarig/firmware_iface/turntable.h"
#include "ngarig/app/rig_config.h"
#include "ngarig/app/run_pipeline.h"
#include "ngarig/app/stages.h"

namespace ngarig::app {
namespace {

namespace fs = std::filesystem;
using fw::gripper::RigStage;

std::atomic<int> g_serve_signal{0};
extern "C" void ServeSignalHandler(int sig) { g_serve_signal.store(sig); }

struct ServeArgs {
  PipelineArgs pipeline;  // --sim | --can --camera, --config
  std::string panel_can;
  std::string out_root;
  int node = 0;
  int runs = 0;  // exit after this many runs (0: serve until a signal)
};

RigStage StageCode(const std::string& s) {
  if (s == "scan") return RigStage::kScan;
  if (s == "calibrate") return RigStage::kCalibrate;
  if (s == "reconstruct") return RigStage::kReconstruct;
  if (s == "plan") return RigStage::kPlan;
  if (s == "export") return RigStage::kExport;
  return RigStage::kNone;
}

int RunServe(const ServeArgs& a) {
  const RigConfig cfg = a.pipeline.config.empty() ? ParseRigConfig("", "<defaults>") : LoadRigConfig(a.pipeline.config);
  if (a.pipeline.sim == !a.pipeline.can.empty())
    throw acq::InputError("ngarig serve: give one of --sim or --can IFACE --camera DEV");
  if (a.out_root.empty()) throw acq::InputError("ngarig serve: give --out-root DIR (each run gets a folder in it)");
  const std::string panel = !a.panel_can.empty() ? a.panel_can
                            : !cfg.serve_interface.empty() ? cfg.serve_interface
                                                           : a.pipeline.can;
  if (panel.empty())
    throw acq::InputError("ngarig serve --sim: name the panel button's CAN interface (--panel-can IFACE or serve.interface)");
  ApplianceOptions ao;
  ao.node = a.node ? a.node : cfg.serve_node ? cfg.serve_node : 1;
  ao.Check();
  fs::create_directories(a.out_root);

  fw::SocketCanOptions so;
  so.interface = panel;
  fw::SocketCanBus bus(so);
  fw::SteadyClock clock;

  struct sigaction sa {};
  sa.sa_handler = ServeSignalHandler;
  sigemptyset(&sa.sa_mask);
  struct sigaction old_int {}, old_term {};
  sigaction(SIGINT, &sa, &old_int);
  sigaction(SIGTERM, &sa, &old_term);
  struct Restore {
    struct sigaction i, t;
    ~Restore() {
      sigaction(SIGINT, &i, nullptr);
      sigaction(SIGTERM, &t, nullptr);
    }
  } restore{old_int, old_term};

  std::atomic<bool> in_scan{false};
  // The running run's cancellation token (null between runs).
  std::mutex token_mu;
  std::shared_ptr<CancelToken> current;
  auto cancel_current = [&](const std::string& why) {
    std::shared_ptr<CancelToken> t;
    {
      std::lock_guard lk(token_mu);
      t = current;
    }
    if (t) t->Cancel(why);
    return t != nullptr;
  };
  RunFn run = [&](int index, const ProgressFn& progress) -> RunOutcome {
    auto token = std::make_shared<CancelToken>();  // an earlier run's abort does not reach this one
    {
      std::lock_guard lk(token_mu);
      current = token;
    }
    struct Clear {
      std::mutex& mu;
      std::shared_ptr<CancelToken>& current;
      ~Clear() {
        std::lock_guard lk(mu);
        current.reset();
      }
    } clear{token_mu, current};
    PipelineArgs p = a.pipeline;
    p.handle_signals = false;
    p.cancel = token.get();
    std::time_t t = std::time(nullptr);
    p.out = (fs::path(a.out_root) / fmt::format("run-{:03d}-{:%Y%m%d-%H%M%S}", index, fmt::localtime(t))).string();
    RunOutcome out;
    // What the run throws (bad configuration, a run.json that cannot be written) is logged and mapped
    // to its exit code as `ngarig run` does.
    out.exit_code = RunStageGuarded([&] {
      return RunPipeline(p, nullptr, [&](const std::string& stage, int k, int n) {
        in_scan.store(stage == "scan");
        progress(StageCode(stage), 100 * (k - 1) / n);
      });
    });
    in_scan.store(false);
    std::ifstream in(fs::path(p.out) / "axes.json");
    if (in) {
      try {
        out.axes = static_cast<int>(nlohmann::json::parse(in)["axes"].size());
      } catch (const std::exception&) {
      }
    }
    spdlog::info("serve: run {} ended with exit code {} ({} axes): {}", index, out.exit_code, out.axes, p.out);
    return out;
  };
  auto abort = [&] {
    const bool scanning = in_scan.load();
    cancel_current("aborted from the panel");  // a scan stops the motor; the session stays resumable
    if (!scanning)
      spdlog::warn("serve: abort pressed outside the scan: the current stage finishes (it does not move the motor)");
  };
  Appliance appliance(bus, clock, run, abort, ao);
  spdlog::info("serve: waiting for the start button on {} (node {}); runs go to {}", panel, ao.node, a.out_root);
  while (true) {
    appliance.Poll();
    const int sig = g_serve_signal.exchange(0);
    if (sig != 0 && !appliance.busy()) {
      spdlog::info("serve: {} received: shutting down", sig == SIGTERM ? "SIGTERM" : "SIGINT");
      break;
    }
    if (sig != 0) {
      spdlog::warn("serve: {} received during a run: {}; serve stops after this run",
                   sig == SIGTERM ? "SIGTERM" : "SIGINT",
                   in_scan.load() ? "the scan stops the motor (the session stays resumable)" : "the current stage finishes");
      cancel_current(sig == SIGTERM ? "terminated by SIGTERM" : "interrupted by SIGINT");
      appliance.Join();
      appliance.Poll();  // the final status
      break;
    }
    if (a.runs > 0 && appliance.runs_started() >= a.runs && !appliance.busy()) {
      appliance.Poll();
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  appliance.Join();
  spdlog::info("serve: {} run(s), {} failed", appliance.runs_started(), appliance.runs_failed());
  return kExitOk;
}

}  // namespace

void RegisterServeCommand(CLI::App& app, CommandAction& action) {
  auto a = std::make_shared<ServeArgs>();
  auto* cmd = app.add_subcommand("serve", "Appliance mode: wait for the panel button's CAN frame, run, report status frames");
  cmd->add_flag("--sim", a->pipeline.sim, "the embedded simulated rig (the panel still talks on a real interface)");
  cmd->add_option("--can", a->pipeline.can, "CAN interface of the turntable drive");
  cmd->add_option("--camera", a->pipeline.camera, "camera (as for ngarig run)");
  cmd->add_option("--config", a->pipeline.config, "rig configuration (YAML)");
  cmd->add_option("--panel-can", a->panel_can, "the panel button's CAN interface (default serve.interface, else --can)");
  cmd->add_option("--node", a->node, "the panel's node in the gripper id block, 1..8 (default serve.node, else 1)");
  cmd->add_option("--out-root", a->out_root, "folder for the runs (one session folder per press)")->required();
  cmd->add_option("--runs", a->runs, "exit after this many runs (0: until SIGTERM)")->check(CLI::NonNegativeNumber);
  cmd->callback([&action, a] { action = [a] { return RunServe(*a); }; });
}

}  // namespace ngarig::app
