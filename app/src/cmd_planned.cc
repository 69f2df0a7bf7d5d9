// Subcommands whose issues are still open: listed in --help, and honest when run.
#include "command.h"

namespace ngarig::app {

void RegisterPlannedCommand(CLI::App& app, CommandAction& action, const std::string& name, const std::string& help,
                            const std::string& issue) {
  auto* sub = app.add_subcommand(name, help + "  [not built yet: issue " + issue + "]");
  sub->allow_extras();
  sub->callback([&action, name, issue] {
    action = [name, issue]() -> int { throw NotBuiltError("'ngarig " + name + "' is not built yet", issue); };
  });
}

void RegisterScanCommand(CLI::App& app, CommandAction& action) {
  RegisterPlannedCommand(app, action, "scan",
                         "Scan the object: 20 moves of 18 deg, a frame after each (--sim | --can IFACE --camera DEV)",
                         "#5");
}
void RegisterCalibrateCommand(CLI::App& app, CommandAction& action) {
  RegisterPlannedCommand(app, action, "calibrate", "Calibrate from the AprilTag boards in a session's frames", "#6");
}
void RegisterReconstructCommand(CLI::App& app, CommandAction& action) {
  RegisterPlannedCommand(app, action, "reconstruct", "Reconstruct the object (voxel colouring) and write mesh.ply",
                         "#7");
}
void RegisterPlanCommand(CLI::App& app, CommandAction& action) {
  RegisterPlannedCommand(app, action, "plan",
                         "Plan the Natural Grasping Axes of a session or a mesh and write axes.json", "#8");
}
void RegisterExportCommand(CLI::App& app, CommandAction& action) {
  RegisterPlannedCommand(app, action, "export", "Send axes.json to the gripper controller over CAN", "#8");
}
void RegisterSimCommand(CLI::App& app, CommandAction& action) {
  RegisterPlannedCommand(app, action, "sim", "Simulated rig parts: sim drive | sim gripper | sim render", "#3, #4");
}
void RegisterDriveCommand(CLI::App& app, CommandAction& action) {
  RegisterPlannedCommand(app, action, "drive", "Turntable drive: status | home | move --deg A | sweep --steps 20",
                         "#3");
}
void RegisterBoardCommand(CLI::App& app, CommandAction& action) {
  RegisterPlannedCommand(app, action, "board", "Draw printable AprilTag boards from a layout file", "#4");
}
void RegisterServeCommand(CLI::App& app, CommandAction& action) {
  RegisterPlannedCommand(app, action, "serve",
                         "Appliance mode: wait for the panel button's CAN frame, run, report", "#9");
}
void RegisterBenchCommand(CLI::App& app, CommandAction& action) {
  RegisterPlannedCommand(app, action, "bench", "Benchmarks with figures (render, calibration, reconstruction, planner)",
                         "#4-#9");
}
void RegisterConfigCommand(CLI::App& app, CommandAction& action) {
  RegisterPlannedCommand(app, action, "config", "Rig configuration: config init > rig.yaml", "#9");
}

}  // namespace ngarig::app
