// ngarig sim: parts of the simulated rig as processes of their own.
//   sim drive    the simulated CiA 402 turntable drive on a CAN interface (docs/sim-drive.md)
//   sim render   a rendered sweep of the simulated rig with ground truth (cmd_sim_render.cc, docs/sim-rig.md)
//   sim camera   the rendered rig fed into a V4L2 output device (v4l2loopback) at the angle the drive
//                reports on CAN (cmd_sim_camera.cc, docs/vcan.md)
//   sim gripper  the gripper controller: receives, verifies and stores the panel of `ngarig export`
//                (docs/gripper-export.md)
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <optional>
#include <random>
#include <thread>

#include "command.h"
#include "stop_signals.h"
#include "ngarig/app/cli.h"
#include "ngarig/util/atomic_write.h"
#include "ngarig/firmware_iface/socketcan_bus.h"
#include "ngarig/sim/sim_drive.h"
#include "ngarig/sim/sim_gripper.h"

namespace ngarig::app {
namespace {

struct SimDriveArgs {
  std::string can;
  int node = 1;
  std::string faults;
  std::string profile = "default";
  int64_t counts_per_rev = sim::SimDriveOptions{}.counts_per_rev;
};

int RunSimDrive(const SimDriveArgs& a) {
  sim::SimDriveOptions o;
  o.node_id = static_cast<uint8_t>(a.node);  // 1..127, checked by CLI11 and by Check()
  o.counts_per_rev = static_cast<int32_t>(a.counts_per_rev);
  o.profile = sim::ParseSimDriveProfile(a.profile);  // exit 2 naming the known profiles
  if (!a.faults.empty()) o.faults = sim::SimDriveFaults::FromJsonFile(a.faults);
  o.log_state_changes = true;
  o.Check();  // before anything opens or starts

  fw::SocketCanOptions so;
  so.interface = a.can;
  fw::SocketCanBus bus(so);  // throws CanInitError (exit 3) when the kernel or the interface lacks CAN

  StopSignals signals;
  sim::SimDriveRunner runner(bus, o);
  spdlog::info("sim drive: node {} on {}, {} counts/rev, profile {}{}; SIGINT/SIGTERM stops it", o.node_id,
               bus.Name(), o.counts_per_rev, sim::ToString(o.profile),
               o.faults.Any() ? ", faults " + a.faults : std::string());
  while (signals.received() == 0) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  runner.Stop();
  const sim::SimDriveSnapshot s = runner.Snapshot();
  spdlog::info("sim drive: stopped by signal {} ({}, {}, position {:.0f} counts, {} bus errors)", signals.received(),
               sim::ToString(s.nmt), sim::ToString(s.state), s.position_counts, runner.bus_errors());
  return kExitOk;
}

struct SimGripperArgs {
  std::string can, store;
  int node = 1;
  int ack_delay_ms = static_cast<int>(sim::SimGripperOptions{}.ack_delay.count());
  int ack_every = sim::SimGripperOptions{}.ack_every;
  double drop_rate = 0;  // testing: lose this fraction of the frames received and of the acks sent
  uint64_t seed = 1;
};

// A lossy view of a bus, for exercising retransmission over a real interface (a vcan cannot lose
// frames): each received frame and each sent frame is lost with probability drop_rate.
class LossyBus final : public fw::CanBus {
 public:
  LossyBus(fw::CanBus& inner, double drop_rate, uint64_t seed) : inner_(inner), drop_(drop_rate), rng_(seed) {}
  std::string Name() const override { return inner_.Name(); }
  void Send(const fw::CanFrame& frame) override {
    if (Lose()) return;
    inner_.Send(frame);
  }
  int PollFd() const override { return inner_.PollFd(); }
  int lost() const { return lost_; }

 protected:
  std::optional<fw::CanFrame> ReceiveRaw(std::chrono::nanoseconds timeout, bool* filtered) override {
    *filtered = true;  // the inner bus applied its filters
    auto f = inner_.Receive(timeout);
    if (f && Lose()) return std::nullopt;
    return f;
  }

 private:
  bool Lose() {
    if (drop_ <= 0 || std::uniform_real_distribution<double>(0, 1)(rng_) >= drop_) return false;
    ++lost_;
    return true;
  }
  fw::CanBus& inner_;
  double drop_;
  std::mt19937_64 rng_;
  int lost_ = 0;
};

// Writes the panel as JSON lines, atomically (a temporary file renamed over the target), so a
// reader never sees half a panel.
bool StorePanel(const std::filesystem::path& path, const fw::GripperPanel& panel) {
  try {
    util::WriteFileAtomic(path, fw::PanelToJsonLines(panel));
  } catch (const util::WriteError& e) {
    spdlog::error("sim gripper: {}", e.what());
    return false;
  }
  return true;
}

int RunSimGripper(const SimGripperArgs& a) {
  sim::SimGripperOptions o;
  o.node = a.node;
  o.ack_delay = std::chrono::milliseconds(a.ack_delay_ms);
  o.ack_every = a.ack_every;
  o.Check();
  if (!a.store.empty()) {
    const std::filesystem::path parent = std::filesystem::path(a.store).parent_path();
    if (!parent.empty() && !std::filesystem::is_directory(parent))
      throw std::invalid_argument("--store " + a.store + ": the folder " + parent.string() + " does not exist");
  }

  fw::SocketCanOptions so;
  so.interface = a.can;
  fw::SocketCanBus bus(so);  // CanInitError (exit 3) when the kernel or the interface lacks CAN
  bus.SetFilters({fw::CanFilter{fw::gripper::kIdBlockFirst, 0x780, false}});  // 0x680..0x6FF
  LossyBus lossy(bus, a.drop_rate, a.seed);
  fw::SteadyClock clock;
  sim::SimGripper::StoreFn store;
  if (!a.store.empty()) store = [path = a.store](const fw::GripperPanel& p) { return StorePanel(path, p); };
  sim::SimGripper gripper(lossy, clock, o, store);

  StopSignals signals;
  spdlog::info("sim gripper: node {} on {}{}{}; SIGINT/SIGTERM stops it", o.node, bus.Name(),
               a.store.empty() ? std::string() : ", storing panels in " + a.store,
               a.drop_rate > 0 ? fmt::format(", losing {:.0f} % of frames", 100 * a.drop_rate) : std::string());
  using namespace std::chrono_literals;
  while (signals.received() == 0) {
    std::chrono::nanoseconds wait = 50ms;
    if (auto due = gripper.NextDeadline()) wait = std::clamp(*due - clock.Now(), std::chrono::nanoseconds{0}, wait);
    if (auto f = lossy.Receive(wait)) gripper.OnFrame(*f);
    gripper.Poll();
  }
  const sim::SimGripperStats& s = gripper.stats();
  spdlog::info("sim gripper: stopped by signal {} ({} panels stored, {} frames, {} duplicates, {} checksum errors, "
               "{} rejected, {} acks, {} frames lost on purpose)",
               signals.received(), s.panels_stored, s.frames, s.duplicates, s.checksum_errors, s.rejected,
               s.acks_sent, lossy.lost());
  return kExitOk;
}

}  // namespace

void RegisterSimCommand(CLI::App& app, CommandAction& action) {
  auto* sim = app.add_subcommand("sim", "Simulated rig parts as their own processes: sim drive | sim render | sim camera | sim gripper");
  sim->require_subcommand(1);

  auto args = std::make_shared<SimDriveArgs>();
  auto* drive = sim->add_subcommand(
      "drive", "Run the simulated CiA 402 turntable drive on a CAN interface until SIGINT/SIGTERM (docs/sim-drive.md)");
  drive->add_option("--can", args->can, "CAN interface (e.g. vcan0)")->required();
  drive->add_option("--node", args->node, "CANopen node id")->check(CLI::Range(1, 127))->capture_default_str();
  drive->add_option("--profile", args->profile,
                    "kind of drive: default | no_optional_pp_objects | no_homing | heartbeat_off | fixed_pdo | "
                    "no_supervision (docs/sim-drive.md)")
      ->capture_default_str();
  drive->add_option("--faults", args->faults, "fault injection file (JSON, keys in docs/sim-drive.md)")
      ->check(CLI::ExistingFile);
  drive->add_option("--counts-per-rev", args->counts_per_rev, "position counts per turntable revolution")
      ->check(CLI::Range(int64_t{1}, int64_t{1} << 30))
      ->capture_default_str();
  drive->callback([&action, args] { action = [args] { return RunSimDrive(*args); }; });

  RegisterSimRenderSubcommand(*sim, action);
  RegisterSimCameraSubcommand(*sim, action);
  auto gargs = std::make_shared<SimGripperArgs>();
  auto* gripper = sim->add_subcommand(
      "gripper",
      "Run the simulated gripper controller on a CAN interface until SIGINT/SIGTERM: receives, verifies and stores "
      "the panel of `ngarig export` (docs/gripper-export.md)");
  gripper->add_option("--can", gargs->can, "CAN interface (e.g. vcan0)")->required();
  gripper->add_option("--node", gargs->node, "gripper controller node")->check(CLI::Range(1, 8))->capture_default_str();
  gripper->add_option("--store", gargs->store, "write each verified panel to this file as JSON lines");
  gripper->add_option("--ack-delay-ms", gargs->ack_delay_ms, "acknowledge at most this long after a frame, ms")
      ->check(CLI::Range(0, 1000))
      ->capture_default_str();
  gripper->add_option("--ack-every", gargs->ack_every, "acknowledge at once after this many in-order frames")
      ->check(CLI::Range(1, 64))
      ->capture_default_str();
  gripper->add_option("--drop-rate", gargs->drop_rate,
                      "testing: lose this fraction of the frames received and of the acks sent")
      ->check(CLI::Range(0.0, 0.9))
      ->capture_default_str();
  gripper->add_option("--seed", gargs->seed, "seed of --drop-rate")->capture_default_str();
  gripper->callback([&action, gargs] { action = [gargs] { return RunSimGripper(*gargs); }; });
}

}  // namespace ngarig::app
