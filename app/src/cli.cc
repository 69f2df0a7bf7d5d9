#include "ngarig/app/cli.h"

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "ngarig/acquisition/scan_options.h"
#include "ngarig/calib/camera.h"
#include "ngarig/firmware_iface/error.h"
#include "ngarig/planner/nga_options.h"
#include "ngarig/planner/reconstruction_options.h"
#include "version.h"

namespace ngarig::app {
namespace {

// A stage or command that a later issue builds. Reported plainly, never faked.
class NotBuiltError : public std::runtime_error {
 public:
  NotBuiltError(const std::string& what, std::string issue) : std::runtime_error(what), issue_(std::move(issue)) {}
  const std::string& issue() const { return issue_; }

 private:
  std::string issue_;
};

struct Stage {
  const char* name;
  const char* what;
  const char* issue;
};
// The pipeline of `ngarig run`, in order.
constexpr Stage kStages[] = {
    {"scan", "20 absolute moves of 18 deg over CiA 402, capture after settle", "#3 firmware_iface, #5 acquisition"},
    {"calibrate", "AprilTag boards -> intrinsics, a pose per view, the turntable axis", "#6 calib"},
    {"reconstruct", "silhouettes, voxel colouring, hole-preserving mesh", "#7 planner/reconstruction"},
    {"plan", "Natural Grasping Axis panel with grasp checks", "#8 planner/nga"},
    {"export", "axes to the gripper controller over CAN", "#8 planner/nga"},
};

void SetupLogging(const std::string& level) {
  auto logger = spdlog::get("ngarig");
  if (!logger) logger = spdlog::stderr_color_mt("ngarig");
  logger->set_pattern("[%H:%M:%S.%e] [%^%l%$] %v");
  spdlog::set_default_logger(logger);
  spdlog::set_level(spdlog::level::from_str(level));
}

[[noreturn]] void NotBuilt(const std::string& command, const std::string& issue) {
  throw NotBuiltError("'ngarig " + command + "' is not built yet", issue);
}

int RunPipeline(const std::filesystem::path& out, bool sim, const std::string& can_iface, bool partial) {
  if (!sim && can_iface.empty()) throw std::invalid_argument("ngarig run: give --sim or --can IFACE --camera DEV");
  std::filesystem::create_directories(out);
  nlohmann::json report;
  report["ngarig_version"] = NGARIG_VERSION;
  report["rig"] = sim ? "sim" : can_iface;
  report["stages"] = nlohmann::json::array();
  int not_built = 0;
  std::cout << "ngarig run " << (sim ? "--sim" : "--can " + can_iface) << " -> " << out.string() << "\n";
  for (const Stage& s : kStages) {
    // No stage exists yet; each is reported as such rather than pretended.
    ++not_built;
    std::cout << "  [not built yet] " << s.name << ": " << s.what << "  (" << s.issue << ")\n";
    report["stages"].push_back({{"name", s.name}, {"status", "not_built"}, {"issue", s.issue}});
  }
  report["complete"] = not_built == 0;
  const auto path = out / "run.json";
  std::ofstream(path) << report.dump(2) << "\n";
  std::cout << "wrote " << path.string() << ": " << not_built << " of " << std::size(kStages)
            << " stages are not built yet; no axes.json was produced.\n";
  if (not_built && !partial) {
    spdlog::error("the pipeline is incomplete ({} stages not built); rerun with --partial to accept that", not_built);
    return kExitJobFailed;
  }
  return kExitOk;
}

}  // namespace

std::string VersionString() { return std::string("ngarig ") + NGARIG_VERSION; }

int RunCli(const std::vector<std::string>& args) {
  CLI::App app{"ngarig — scan an object on a turntable and plan Natural Grasping Axes for a gripper.\n"
               "Exit codes: 0 ok, 1 job failed, 2 bad usage or input, 3 hardware fault.",
               "ngarig"};
  app.set_version_flag("--version", VersionString());
  std::string log_level = "info";
  app.add_option("--log-level", log_level, "trace, debug, info, warn, error, critical or off")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "critical", "off"}))
      ->capture_default_str();
  app.require_subcommand(1);

  std::function<int()> action;

  // run
  auto* run = app.add_subcommand("run", "One button: scan -> calibrate -> reconstruct -> plan -> export");
  bool run_sim = false, run_partial = false;
  std::string run_can, run_camera, run_out;
  run->add_flag("--sim", run_sim, "use the embedded simulated rig (virtual CAN bus, sim drive, rendered camera)");
  run->add_option("--can", run_can, "CAN interface of the turntable drive (e.g. can0)");
  run->add_option("--camera", run_camera, "camera device (e.g. /dev/video0)");
  run->add_option("--out", run_out, "output folder (the session)")->required();
  run->add_flag("--partial", run_partial, "run the stages that exist and exit 0 if they succeed");
  run->callback([&] { action = [&] { return RunPipeline(run_out, run_sim, run_can, run_partial); }; });

  struct Planned {
    const char* name;
    const char* help;
    const char* issue;
  };
  const Planned planned[] = {
      {"scan", "Scan the object: 20 moves of 18 deg, a frame after each (--sim | --can IFACE --camera DEV)", "#5"},
      {"calibrate", "Calibrate from the AprilTag boards in a session's frames", "#6"},
      {"reconstruct", "Reconstruct the object (voxel colouring) and write mesh.ply", "#7"},
      {"plan", "Plan the Natural Grasping Axes of a session or a mesh and write axes.json", "#8"},
      {"export", "Send axes.json to the gripper controller over CAN", "#8"},
      {"sim", "Simulated rig parts: sim drive | sim gripper | sim render", "#3, #4"},
      {"drive", "Turntable drive: status | home | move --deg A | sweep --steps 20", "#3"},
      {"board", "Draw printable AprilTag boards from a layout file", "#4"},
      {"serve", "Appliance mode: wait for the panel button's CAN frame, run, report", "#9"},
      {"bench", "Benchmarks with figures (render, calibration, reconstruction, planner)", "#4-#9"},
      {"config", "Rig configuration: config init > rig.yaml", "#9"},
  };
  for (const Planned& p : planned) {
    auto* sub = app.add_subcommand(p.name, std::string(p.help) + "  [not built yet: issue " + p.issue + "]");
    sub->allow_extras();
    const std::string name = p.name, issue = p.issue;
    sub->callback([&action, name, issue] { action = [name, issue]() -> int { NotBuilt(name, issue); }; });
  }

  std::vector<std::string> argv_rest(args.begin() + (args.empty() ? 0 : 1), args.end());
  std::reverse(argv_rest.begin(), argv_rest.end());  // CLI11 parses a reversed vector
  try {
    app.parse(argv_rest);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return kExitBadInput;
  }

  SetupLogging(log_level);
  try {
    return action ? action() : kExitOk;
  } catch (const NotBuiltError& e) {
    spdlog::error("{} (planned in issue {}); see docs/cli.md for what exists today", e.what(), e.issue());
    return kExitJobFailed;
  } catch (const fw::InputError& e) {
    spdlog::error("{}", e.what());
    return kExitBadInput;
  } catch (const fw::HardwareError& e) {
    spdlog::error("hardware fault: {} — {}", e.what(), e.hint());
    return kExitHardware;
  } catch (const std::invalid_argument& e) {  // every module's InputError derives from it
    spdlog::error("{}", e.what());
    return kExitBadInput;
  } catch (const std::exception& e) {
    spdlog::error("failed: {}", e.what());
    return kExitJobFailed;
  }
}

}  // namespace ngarig::app
