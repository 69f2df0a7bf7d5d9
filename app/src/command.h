#pragma once
// How subcommands plug into the ngarig CLI. Each subcommand lives in its own cmd_<name>.cc and
// exposes one Register<Name>Command(CLI::App&, CommandAction&) that adds its CLI11 subcommand
// and, in the subcommand's callback, sets the action to run after parsing. The action returns
// an exit code (cli.h) or throws a typed error, which RunCli maps to an exit code.
#include <CLI/CLI.hpp>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

namespace ngarig::app {

using CommandAction = std::function<int()>;

// A command or stage that a later issue builds. Reported plainly (exit 1), never faked.
class NotBuiltError : public std::runtime_error {
 public:
  NotBuiltError(const std::string& what, std::string issue) : std::runtime_error(what), issue_(std::move(issue)) {}
  const std::string& issue() const { return issue_; }

 private:
  std::string issue_;
};


// Parses `args` (starting at the subcommand's name) with `app`; a CLI11 error becomes an InputError.
void ParseStageArgs(CLI::App& app, const std::vector<std::string>& args);
// `v` as a command-line word that reads back as exactly `v`: the shortest form when CLI11's reading
// (strtold, then double) gives `v` back, else 17 significant digits.
std::string CliNumber(double v);

void RegisterRunCommand(CLI::App& app, CommandAction& action);
void RegisterCanlogCommand(CLI::App& app, CommandAction& action);
void RegisterScanCommand(CLI::App& app, CommandAction& action);
void RegisterCalibrateCommand(CLI::App& app, CommandAction& action);
void RegisterReconstructCommand(CLI::App& app, CommandAction& action);
void RegisterPlanCommand(CLI::App& app, CommandAction& action);
void RegisterExportCommand(CLI::App& app, CommandAction& action);
void RegisterSimCommand(CLI::App& app, CommandAction& action);
// `sim render` (cmd_sim_render.cc), added to the `sim` subcommand by RegisterSimCommand.
void RegisterSimRenderSubcommand(CLI::App& sim, CommandAction& action);
void RegisterSimCameraSubcommand(CLI::App& sim, CommandAction& action);
void RegisterDriveCommand(CLI::App& app, CommandAction& action);
void RegisterBoardCommand(CLI::App& app, CommandAction& action);
void RegisterServeCommand(CLI::App& app, CommandAction& action);
void RegisterBenchCommand(CLI::App& app, CommandAction& action);
// `bench faults` (cmd_bench_faults.cc), added to the `bench` subcommand by RegisterBenchCommand.
void RegisterBenchFaultsSubcommand(CLI::App& bench, CommandAction& action);
void RegisterConfigCommand(CLI::App& app, CommandAction& action);

}  // namespace ngarig::app
