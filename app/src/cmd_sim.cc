// ngarig sim: parts of the simulated rig as processes of their own.
//   sim drive    the simulated CiA 402 turntable drive on a CAN interface (docs/sim-drive.md)
//   sim render   a rendered sweep of the simulated rig with ground truth (cmd_sim_render.cc, docs/sim-rig.md)
//   sim gripper  the gripper controller (issue #8, not built yet)
#include <spdlog/spdlog.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <thread>

#include "command.h"
#include "ngarig/app/cli.h"
#include "ngarig/firmware_iface/socketcan_bus.h"
#include "ngarig/sim/sim_drive.h"

namespace ngarig::app {
namespace {

struct SimDriveArgs {
  std::string can;
  int node = 1;
  std::string faults;
  int64_t counts_per_rev = sim::SimDriveOptions{}.counts_per_rev;
};

volatile std::sig_atomic_t g_stop_signal = 0;
extern "C" void OnStopSignal(int sig) { g_stop_signal = sig; }

// Installs SIGINT/SIGTERM handlers for the lifetime of the object and restores the old ones.
class StopSignals {
 public:
  StopSignals() {
    g_stop_signal = 0;
    struct sigaction sa {};
    sa.sa_handler = OnStopSignal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, &old_int_);
    sigaction(SIGTERM, &sa, &old_term_);
  }
  ~StopSignals() {
    sigaction(SIGINT, &old_int_, nullptr);
    sigaction(SIGTERM, &old_term_, nullptr);
  }
  StopSignals(const StopSignals&) = delete;
  StopSignals& operator=(const StopSignals&) = delete;
  int received() const { return g_stop_signal; }

 private:
  struct sigaction old_int_ {};
  struct sigaction old_term_ {};
};

int RunSimDrive(const SimDriveArgs& a) {
  sim::SimDriveOptions o;
  o.node_id = static_cast<uint8_t>(a.node);  // 1..127, checked by CLI11 and by Check()
  o.counts_per_rev = static_cast<int32_t>(a.counts_per_rev);
  if (!a.faults.empty()) o.faults = sim::SimDriveFaults::FromJsonFile(a.faults);
  o.log_state_changes = true;
  o.Check();  // before anything opens or starts

  fw::SocketCanOptions so;
  so.interface = a.can;
  fw::SocketCanBus bus(so);  // throws CanInitError (exit 3) when the kernel or the interface lacks CAN

  StopSignals signals;
  sim::SimDriveRunner runner(bus, o);
  spdlog::info("sim drive: node {} on {}, {} counts/rev{}; SIGINT/SIGTERM stops it", o.node_id, bus.Name(),
               o.counts_per_rev, o.faults.Any() ? ", faults " + a.faults : std::string());
  while (signals.received() == 0) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  runner.Stop();
  const sim::SimDriveSnapshot s = runner.Snapshot();
  spdlog::info("sim drive: stopped by signal {} ({}, {}, position {:.0f} counts, {} bus errors)", signals.received(),
               sim::ToString(s.nmt), sim::ToString(s.state), s.position_counts, runner.bus_errors());
  return kExitOk;
}

void AddNotBuilt(CLI::App& parent, CommandAction& action, const std::string& name, const std::string& help,
                 const std::string& issue) {
  auto* sub = parent.add_subcommand(name, help + "  [not built yet: issue " + issue + "]");
  sub->allow_extras();
  sub->callback([&action, name, issue] {
    action = [name, issue]() -> int { throw NotBuiltError("'ngarig sim " + name + "' is not built yet", issue); };
  });
}

}  // namespace

void RegisterSimCommand(CLI::App& app, CommandAction& action) {
  auto* sim = app.add_subcommand("sim", "Simulated rig parts as their own processes: sim drive | sim render | sim gripper");
  sim->require_subcommand(1);

  auto args = std::make_shared<SimDriveArgs>();
  auto* drive = sim->add_subcommand(
      "drive", "Run the simulated CiA 402 turntable drive on a CAN interface until SIGINT/SIGTERM (docs/sim-drive.md)");
  drive->add_option("--can", args->can, "CAN interface (e.g. vcan0)")->required();
  drive->add_option("--node", args->node, "CANopen node id")->check(CLI::Range(1, 127))->capture_default_str();
  drive->add_option("--faults", args->faults, "fault injection file (JSON, keys in docs/sim-drive.md)")
      ->check(CLI::ExistingFile);
  drive->add_option("--counts-per-rev", args->counts_per_rev, "position counts per turntable revolution")
      ->check(CLI::Range(int64_t{1}, int64_t{1} << 30))
      ->capture_default_str();
  drive->callback([&action, args] { action = [args] { return RunSimDrive(*args); }; });

  RegisterSimRenderSubcommand(*sim, action);
  AddNotBuilt(*sim, action, "gripper", "Simulated gripper controller on CAN", "#8");
}

}  // namespace ngarig::app
