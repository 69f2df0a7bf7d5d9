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

void RegisterCalibrateCommand(CLI::App& app, CommandAction& action) {
  RegisterPlannedCommand(app, action, "calibrate", "Calibrate from the AprilTag boards in a session's frames", "#6");
}
void RegisterExportCommand(CLI::App& app, CommandAction& action) {
  RegisterPlannedCommand(app, action, "export", "Send axes.json to the gripper controller over CAN", "#8");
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
