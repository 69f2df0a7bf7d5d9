// ngarig run: the one-button pipeline scan -> calibrate -> reconstruct -> plan -> export.
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "command.h"
#include "ngarig/app/cli.h"
#include "version.h"

namespace ngarig::app {
namespace {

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

struct RunArgs {
  bool sim = false;
  bool partial = false;
  std::string can, camera, out;
};

int RunPipeline(const RunArgs& a) {
  if (!a.sim && a.can.empty()) throw std::invalid_argument("ngarig run: give --sim or --can IFACE --camera DEV");
  const std::filesystem::path out = a.out;
  std::filesystem::create_directories(out);
  nlohmann::json report;
  report["ngarig_version"] = NGARIG_VERSION;
  report["rig"] = a.sim ? "sim" : a.can;
  report["stages"] = nlohmann::json::array();
  int not_built = 0;
  std::cout << "ngarig run " << (a.sim ? "--sim" : "--can " + a.can) << " -> " << out.string() << "\n";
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
  if (not_built && !a.partial) {
    spdlog::error("the pipeline is incomplete ({} stages not built); rerun with --partial to accept that", not_built);
    return kExitJobFailed;
  }
  return kExitOk;
}

}  // namespace

void RegisterRunCommand(CLI::App& app, CommandAction& action) {
  auto args = std::make_shared<RunArgs>();
  auto* run = app.add_subcommand("run", "One button: scan -> calibrate -> reconstruct -> plan -> export");
  run->add_flag("--sim", args->sim, "use the embedded simulated rig (virtual CAN bus, sim drive, rendered camera)");
  run->add_option("--can", args->can, "CAN interface of the turntable drive (e.g. can0)");
  run->add_option("--camera", args->camera, "camera device (e.g. /dev/video0)");
  run->add_option("--out", args->out, "output folder (the session)")->required();
  run->add_flag("--partial", args->partial, "run the stages that exist and exit 0 if they succeed");
  run->callback([&action, args] { action = [args] { return RunPipeline(*args); }; });
}

}  // namespace ngarig::app
