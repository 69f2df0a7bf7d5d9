#pragma once
// The pipeline behind `ngarig run` and `ngarig serve` (cmd_run.cc): the stages in order, each a library
// call with typed options (stages.h), then DIR/run.json and DIR/report.html.
#include <filesystem>
#include <functional>
#include <ostream>
#include <string>
#include <vector>

#include "ngarig/app/report.h"

namespace ngarig::app {

struct PipelineArgs {
  bool sim = false;
  std::string can, camera;    // --can IFACE --camera DEV
  std::string config;         // rig.yaml; empty: the defaults
  std::string out;            // the session folder to create
  std::string from;           // re-run stages of this session
  std::string resume;         // continue this session's scan
  std::string stages;         // comma-separated; empty: all (with --from: calibrate..export)
  std::string export_target;  // overrides export.target when set
  std::string sim_faults;     // --sim: sim drive fault injection (JSON file)
  std::string log_level;      // the stages' log level; empty: the run's (`ngarig --log-level`)
  // --set SECTION.KEY=VALUE over rig.yaml: sections scan, checks, camera, drive, calibration, reconstruction,
  // plan, export
  std::vector<std::string> set;
  // The scan stops the motor on SIGINT/SIGTERM itself; a caller that owns the signals (`ngarig serve`)
  // sets false and stops the scan through `cancel` (one token per run).
  bool handle_signals = true;
  class CancelToken* cancel = nullptr;
};

struct PipelineOutcome {
  RunRecord record;
  std::filesystem::path dir;
};

// "scan", "calibrate", "reconstruct", "plan", "export".
const std::vector<std::string>& PipelineStages();
// "plan,calibrate" -> {"calibrate", "plan"}; throws InputError for an unknown or repeated stage.
std::vector<std::string> ParseStageList(const std::string& list);

// Called as each stage starts: its name, its 1-based position and the number of stages.
using StageFn = std::function<void(const std::string& stage, int k, int n)>;

// Runs the pipeline; returns the exit code of the first stage that failed (0 when all passed).
// Bad arguments or configuration throw InputError before any stage starts.
int RunPipeline(const PipelineArgs& args, PipelineOutcome* outcome = nullptr, const StageFn& on_stage = {});

// The final table: stages with their times, views, reprojection RMS, voxels, mesh, axes.
void PrintRunSummary(const std::filesystem::path& dir, const RunRecord& run, std::ostream& out);

}  // namespace ngarig::app
