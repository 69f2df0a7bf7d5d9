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
#include "ngarig/firmware_iface/open_can_bus.h"
#include "ngarig/app/stages.h"
#include "stop_signals.h"

namespace ngarig::app {
namespace {

namespace fs = std::filesystem;
using fw::gripper::RigStage;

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

// The runs serve starts, one at a time on the appliance's worker thread, each with its own cancellation
// token (an earlier run's abort does not reach the next one).
class ServeRuns {
 public:
  explicit ServeRuns(const ServeArgs& a) : a_(a) {}

  RunOutcome Run(int index, const ProgressFn& progress) {
    auto token = std::make_shared<CancelToken>();
    {
      std::lock_guard lk(mu_);
      current_ = token;
    }
    PipelineArgs p = a_.pipeline;
    p.handle_signals = false;  // serve owns SIGINT/SIGTERM; they reach the run through its token
    p.cancel = token.get();
    const std::time_t t = std::time(nullptr);
    p.out = (fs::path(a_.out_root) / fmt::format("run-{:03d}-{:%Y%m%d-%H%M%S}", index, fmt::localtime(t))).string();
    RunOutcome out;
    // What the run throws (bad configuration, a run.json that cannot be written) is logged and mapped
    // to its exit code as `ngarig run` does.
    out.exit_code = RunStageGuarded([&] {
      return RunPipeline(p, nullptr, [&](const std::string& stage, int k, int n) {
        in_scan_.store(stage == "scan");
        progress(StageCode(stage), 100 * (k - 1) / n);
      });
    });
    in_scan_.store(false);
    {
      std::lock_guard lk(mu_);
      current_.reset();
    }
    if (std::ifstream in(fs::path(p.out) / "axes.json"); in) {
      try {
        out.axes = static_cast<int>(nlohmann::json::parse(in)["axes"].size());
      } catch (const std::exception&) {
      }
    }
    spdlog::info("serve: run {} ended with exit code {} ({} axes): {}", index, out.exit_code, out.axes, p.out);
    return out;
  }

  // Cancels the run going on, if any: a scan stops the motor (the session stays resumable), a later
  // stage finishes (it does not move the motor).
  void Cancel(const std::string& why) {
    std::shared_ptr<CancelToken> t;
    {
      std::lock_guard lk(mu_);
      t = current_;
    }
    if (t) t->Cancel(why);
  }

  // The panel's Abort (from the appliance's poll, the main thread).
  void Abort() {
    const bool scanning = in_scan_.load();
    Cancel("aborted from the panel");
    if (!scanning)
      spdlog::warn("serve: abort pressed outside the scan: the current stage finishes (it does not move the motor)");
  }

  bool in_scan() const { return in_scan_.load(); }

 private:
  const ServeArgs& a_;
  std::atomic<bool> in_scan_{false};
  std::mutex mu_;
  std::shared_ptr<CancelToken> current_;
};

// Polls the appliance until a signal (while idle: at once; during a run: the run is cancelled and serve
// stops after it) or, with --runs N, until N runs have ended.
void ServeUntilStopped(Appliance& appliance, ServeRuns& runs, const StopSignals& signals, int max_runs) {
  while (true) {
    appliance.Poll();
    const int sig = signals.Take();
    const char* name = sig == SIGTERM ? "SIGTERM" : "SIGINT";
    if (sig != 0 && !appliance.busy()) {
      spdlog::info("serve: {} received: shutting down", name);
      return;
    }
    if (sig != 0) {
      spdlog::warn("serve: {} received during a run: {}; serve stops after this run", name,
                   runs.in_scan() ? "the scan stops the motor (the session stays resumable)" : "the current stage finishes");
      runs.Cancel(sig == SIGTERM ? "terminated by SIGTERM" : "interrupted by SIGINT");
      appliance.Join();
      appliance.Poll();  // the final status
      return;
    }
    if (max_runs > 0 && appliance.runs_started() >= max_runs && !appliance.busy()) {
      appliance.Poll();
      return;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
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

  const std::unique_ptr<fw::CanBus> bus = fw::OpenCanBus(panel);
  fw::SteadyClock clock;
  const StopSignals signals;  // for serve's whole life, on the main thread
  ServeRuns runs(a);
  Appliance appliance(*bus, clock, [&runs](int i, const ProgressFn& p) { return runs.Run(i, p); },
                      [&runs] { runs.Abort(); }, ao);
  spdlog::info("serve: waiting for the start button on {} (node {}); runs go to {}", panel, ao.node, a.out_root);
  ServeUntilStopped(appliance, runs, signals, a.runs);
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
  cmd->add_option("--panel-can", a->panel_can, "the panel button's CAN interface (default serve.interface, else --can; virtual:NAME: in-process)");
  cmd->add_option("--node", a->node, "the panel's node in the gripper id block, 1..8 (default serve.node, else 1)");
  cmd->add_option("--out-root", a->out_root, "folder for the runs (one session folder per press)")->required();
  cmd->add_option("--runs", a->runs, "exit after this many runs (0: until SIGTERM)")->check(CLI::NonNegativeNumber);
  cmd->callback([&action, a] { action = [a] { return RunServe(*a); }; });
}

}  // namespace ngarig::app
