// ngarig drive (--sim | --can IFACE) [--node N] status | home | move --deg A | sweep --steps N
// The turntable drive on its own: the CANopen master and CiA 402 profile-position master of
// firmware_iface, against the real drive (SocketCAN) or the simulated one (in-process virtual
// bus + sim drive running in real time on its own thread).
#include <cmath>
#include <iostream>
#include <memory>
#include <optional>
#include <spdlog/spdlog.h>
#include <fmt/format.h>

#include "command.h"
#include "ngarig/app/cli.h"
#include "ngarig/firmware_iface/open_can_bus.h"
#include "ngarig/firmware_iface/canopen_error.h"
#include "ngarig/firmware_iface/clock.h"
#include "ngarig/firmware_iface/error.h"
#include "ngarig/firmware_iface/socketcan_bus.h"
#include "ngarig/firmware_iface/turntable.h"
#include "ngarig/sim/sim_drive.h"
#include "ngarig/sim/sim_faults.h"
#include "ngarig/firmware_iface/virtual_bus.h"

namespace ngarig::app {
namespace {

struct DriveArgs {
  bool sim = false;
  std::string can;
  int node = 1;
  // Turntable options exposed on the command line (defaults from fw::TurntableOptions).
  fw::TurntableOptions tt;
  int settle_timeout_ms = 0, sdo_timeout_ms = 0, heartbeat_ms = 0, boot_timeout_ms = 0;
  int state_timeout_ms = 0, stop_timeout_ms = 0, master_heartbeat_ms = -1;
  bool sdo_only = false, no_reset = false, no_supervision = false, drive_pdo_mapping = false;
  std::string sim_faults, sim_profile = "default";
  // Subcommand arguments.
  double deg = 0;
  int steps = 20;
  bool no_home = false;
};

// The rig: a bus to the drive (and, with --sim, the simulated drive on its thread).
struct DriveRig {
  std::unique_ptr<fw::CanBus> bus;
  std::unique_ptr<fw::VirtualBus> sim_bus;
  std::unique_ptr<sim::SimDriveRunner> sim_drive;  // its thread stops before the buses go
  std::unique_ptr<sim::BusOffSchedule> bus_off;    // destroyed first: a timed bus-off (--sim-faults bus_off)
};

fw::TurntableOptions Options(const DriveArgs& a) {
  fw::TurntableOptions o = a.tt;
  o.node_id = a.node;
  if (a.settle_timeout_ms) o.settle_timeout = std::chrono::milliseconds(a.settle_timeout_ms);
  if (a.sdo_timeout_ms) o.sdo_timeout = std::chrono::milliseconds(a.sdo_timeout_ms);
  if (a.heartbeat_ms) o.heartbeat_period = std::chrono::milliseconds(a.heartbeat_ms);
  if (a.boot_timeout_ms) o.boot_timeout = std::chrono::milliseconds(a.boot_timeout_ms);
  if (a.state_timeout_ms) o.state_timeout = std::chrono::milliseconds(a.state_timeout_ms);
  if (a.stop_timeout_ms) o.stop_timeout = std::chrono::milliseconds(a.stop_timeout_ms);
  if (a.master_heartbeat_ms >= 0) o.master_heartbeat_period = std::chrono::milliseconds(a.master_heartbeat_ms);
  o.use_pdo = !a.sdo_only;
  o.reset_communication_on_connect = !a.no_reset;
  if (a.no_supervision) o.drive_supervision = false;
  if (a.drive_pdo_mapping) o.use_drive_pdo_mapping = true;
  o.Check();  // bad options: exit 2, before anything touches the bus
  return o;
}

DriveRig MakeRig(const DriveArgs& a, const fw::TurntableOptions& o) {
  if (a.sim == !a.can.empty())
    throw std::invalid_argument("ngarig drive: give exactly one of --sim or --can IFACE");
  if (!a.sim && (!a.sim_faults.empty() || a.sim_profile != "default"))
    throw std::invalid_argument("ngarig drive: --sim-faults and --sim-profile are for the simulated drive (--sim)");
  DriveRig rig;
  if (a.sim) {
    sim::SimDriveOptions so;
    so.node_id = static_cast<uint8_t>(o.node_id);
    so.counts_per_rev = static_cast<int32_t>(o.CountsPerRev());
    so.profile = sim::ParseSimDriveProfile(a.sim_profile);
    sim::SimFaults faults;
    if (!a.sim_faults.empty()) faults = sim::SimFaults::FromJsonFile(a.sim_faults);
    so.faults = faults.drive;
    so.Check();  // exit 2 before anything starts
    const std::string channel = "ngarig-drive-sim";
    fw::VirtualBusOptions to_master, to_drive;
    to_master.faults = faults.bus_to_master;
    to_drive.faults = faults.bus_to_drive;
    auto master = std::make_unique<fw::VirtualBus>(channel, to_master);
    rig.sim_bus = std::make_unique<fw::VirtualBus>(channel, to_drive);
    rig.sim_drive = std::make_unique<sim::SimDriveRunner>(*rig.sim_bus, so);
    rig.bus_off = std::make_unique<sim::BusOffSchedule>(*rig.sim_bus, faults);
    rig.bus = std::move(master);
    std::cout << "simulated drive: node " << o.node_id << ", " << o.CountsPerRev()
              << " counts per table turn, on an in-process virtual bus\n";
  } else {
    rig.bus = fw::OpenCanBus(a.can);
  }
  return rig;
}

int RunStatus(fw::Turntable& tt) {
  std::cout << tt.Inspect().Describe();  // SDO reads only: nothing on the drive changes
  return kExitOk;
}

int RunHome(fw::Turntable& tt) {
  tt.Connect();
  tt.Home();
  std::cout << fmt::format("homed (method {}): position {:.4f} deg ({} counts)\n", tt.Status().homing_method,
                           tt.PositionDeg(), tt.PositionCounts());
  tt.Stop();
  return kExitOk;
}

int RunMove(fw::Turntable& tt, double deg, const fw::Clock& clock) {
  const int32_t target = tt.TargetCounts(deg);  // bad angle: exit 2 before connecting
  tt.Connect();
  const auto t0 = clock.Now();
  tt.MoveToDegAndWait(deg);
  const double ms = std::chrono::duration<double, std::milli>(clock.Now() - t0).count();
  std::cout << fmt::format("commanded {:.4f} deg ({} counts), reached {:.4f} deg ({} counts) in {:.1f} ms\n", deg,
                           target, tt.PositionDeg(), tt.PositionCounts(), ms);
  tt.Stop();
  return kExitOk;
}

int RunSweep(fw::Turntable& tt, int steps, bool home, const fw::Clock& clock) {
  if (steps < 1 || steps > 3600) throw std::invalid_argument("ngarig drive sweep: --steps must be in 1..3600");
  tt.Connect();
  if (home) tt.Home();
  std::cout << fmt::format("sweep: {} absolute moves of {:.4f} deg\n", steps, 360.0 / steps);
  std::cout << "step  commanded_deg  reached_deg  error_deg   time_ms\n";
  double worst = 0, total_ms = 0;
  for (int k = 1; k <= steps; ++k) {
    const double deg = 360.0 * k / steps;
    const auto t0 = clock.Now();
    tt.MoveToDegAndWait(deg);
    const double ms = std::chrono::duration<double, std::milli>(clock.Now() - t0).count();
    const double reached = tt.PositionDeg();
    worst = std::max(worst, std::abs(reached - deg));
    total_ms += ms;
    std::cout << fmt::format("{:4d}  {:13.4f}  {:11.4f}  {:+9.4f}  {:8.1f}\n", k, deg, reached, reached - deg, ms);
  }
  std::cout << fmt::format("done: {} steps, worst error {:.4f} deg (window {:.4f}), mean {:.1f} ms per step\n", steps,
                           worst, tt.options().position_window_deg, total_ms / steps);
  tt.Stop();
  return kExitOk;
}

enum class Sub { kStatus, kHome, kMove, kSweep };

int RunDrive(const DriveArgs& a, Sub sub) {
  const fw::TurntableOptions o = Options(a);
  DriveRig rig = MakeRig(a, o);
  fw::SteadyClock clock;
  fw::Turntable tt(*rig.bus, clock, o);
  auto on_signal = fw::InstallStopOnSignal(tt);  // Ctrl-C stops the motor
  switch (sub) {
    case Sub::kStatus: return RunStatus(tt);
    case Sub::kHome: return RunHome(tt);
    case Sub::kMove: return RunMove(tt, a.deg, clock);
    case Sub::kSweep: return RunSweep(tt, a.steps, !a.no_home, clock);
  }
  return kExitJobFailed;
}

}  // namespace

void RegisterDriveCommand(CLI::App& app, CommandAction& action) {
  auto a = std::make_shared<DriveArgs>();
  auto* drive = app.add_subcommand("drive", "Turntable drive: status | home | move --deg A | sweep --steps 20 "
                                            "(--sim | --can IFACE)");
  drive->add_flag("--sim", a->sim, "use an in-process simulated drive (virtual CAN bus, real time)");
  drive->add_option("--can", a->can, "CAN interface of the drive (e.g. can0, vcan0; virtual:NAME: the in-process virtual bus)");
  drive->add_option("--node", a->node, "CANopen node id of the drive")->check(CLI::Range(1, 127))->capture_default_str();
  drive->add_option("--motor-counts-per-rev", a->tt.motor_counts_per_rev, "encoder counts per motor revolution")
      ->capture_default_str();
  drive->add_option("--gear-ratio", a->tt.gear_ratio, "motor revolutions per table revolution")->capture_default_str();
  drive->add_option("--velocity-deg-s", a->tt.profile_velocity_deg_s, "profile velocity, table deg/s")
      ->capture_default_str();
  drive->add_option("--accel-deg-s2", a->tt.profile_acceleration_deg_s2, "profile acceleration, table deg/s^2")
      ->capture_default_str();
  drive->add_option("--decel-deg-s2", a->tt.profile_deceleration_deg_s2, "profile deceleration, table deg/s^2")
      ->capture_default_str();
  drive->add_option("--window-deg", a->tt.position_window_deg, "position window (+-deg) for target reached")
      ->capture_default_str();
  drive->add_option("--window-time-ms", a->tt.window_time_ms, "time inside the window before target reached")
      ->capture_default_str();
  drive->add_option("--settle-timeout-ms", a->settle_timeout_ms, "longest move + settle (default 10000)");
  drive->add_option("--sdo-timeout-ms", a->sdo_timeout_ms, "SDO response timeout (default 300)");
  drive->add_option("--heartbeat-ms", a->heartbeat_ms, "heartbeat producer period set on the drive (default 100)");
  drive->add_option("--boot-timeout-ms", a->boot_timeout_ms, "wait for the drive's boot-up (default 5000)");
  drive->add_option("--homing-method", a->tt.homing_method, "CiA 402 homing method (37: current position)")
      ->capture_default_str();
  drive->add_option("--state-timeout-ms", a->state_timeout_ms, "per CiA 402 state transition (default 1000)");
  drive->add_option("--stop-timeout-ms", a->stop_timeout_ms,
                    "the whole halt sequence, a bus-off waited out included (default 3000)");
  drive->add_option("--sdo-retries", a->tt.sdo_retries, "attempts after a timed-out SDO request")
      ->capture_default_str();
  drive->add_option("--consumer-factor", a->tt.heartbeat_consumer_factor,
                    "ngarig's consumer time for the drive's heartbeat = factor x period + margin")
      ->capture_default_str();
  drive->add_option("--master-node", a->tt.master_node_id, "ngarig's own node id (its heartbeat is 0x700 + id)")
      ->capture_default_str();
  drive->add_option("--master-heartbeat-ms", a->master_heartbeat_ms,
                    "ngarig's heartbeat period; 0 = none (and no supervision by the drive) (default 100)");
  drive->add_option("--drive-consumer-factor", a->tt.drive_consumer_factor,
                    "the drive's consumer time for ngarig's heartbeat = factor x period (0x1016)")
      ->capture_default_str();
  drive->add_flag("--no-supervision", a->no_supervision,
                  "do not configure the drive's heartbeat consumer (0x1016) and abort connection option (0x6007)");
  drive->add_flag("--drive-pdo-mapping", a->drive_pdo_mapping,
                  "use the drive's own RPDO1/TPDO1 mapping (drives whose PDOs cannot be remapped)");
  drive->add_flag("--sdo-only", a->sdo_only, "no PDOs: controlword/target by SDO, status polled by SDO");
  drive->add_flag("--no-reset", a->no_reset, "do not send NMT reset communication on connect (wait for a heartbeat)");
  drive->add_option("--sim-faults", a->sim_faults, "with --sim: fault injection for the simulated drive and its virtual bus (JSON, "
                                                   "keys in docs/sim-drive.md)");
  drive->add_option("--sim-profile", a->sim_profile,
                    "with --sim: the kind of simulated drive (default, no_optional_pp_objects, no_homing, "
                    "heartbeat_off, fixed_pdo, no_supervision)")
      ->capture_default_str();
  drive->require_subcommand(1);

  auto* status = drive->add_subcommand("status", "Read the drive's state by SDO and print it; nothing is written");
  status->callback([&action, a] { action = [a] { return RunDrive(*a, Sub::kStatus); }; });
  auto* home = drive->add_subcommand("home", "Connect, enable and home (method 37, fallback 35)");
  home->callback([&action, a] { action = [a] { return RunDrive(*a, Sub::kHome); }; });
  auto* move = drive->add_subcommand("move", "Connect, enable and move to an absolute angle");
  move->add_option("--deg", a->deg, "absolute table angle in degrees")->required();
  move->callback([&action, a] { action = [a] { return RunDrive(*a, Sub::kMove); }; });
  auto* sweep = drive->add_subcommand("sweep", "The scan motion without a camera: home, then N absolute moves");
  sweep->add_option("--steps", a->steps, "number of moves in one turn")->capture_default_str();
  sweep->add_flag("--no-home", a->no_home, "do not home first");
  sweep->callback([&action, a] { action = [a] { return RunDrive(*a, Sub::kSweep); }; });
}

}  // namespace ngarig::app
