#pragma once
// The pipeline's stages as library calls (issue #17): scan, calibrate (calibrate_stage.h),
// reconstruct, plan and export, each with typed options and an exit code. `ngarig <stage>` parses its
// command line into these options and calls the stage; `ngarig run` and `ngarig serve` build the same
// options from the rig configuration and call the stages directly (no command lines in between).
//
// Each stage returns an exit code (cli.h: 0 ok, 1 failed, 4 degraded) and throws typed errors for bad
// input (std::invalid_argument family: exit 2), hardware faults (fw::HardwareError: exit 3) and
// anything else (exit 1); RunStageGuarded turns them into the exit code, logging what failed.
//
// StageCommand*() give the command line that re-runs a stage with the same options (recorded in
// run.json and the report); Parse*Command() read such a line back (tests hold the round trip).
#include <Eigen/Core>
#include <atomic>
#include <filesystem>
#include <functional>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "ngarig/acquisition/scan_config.h"
#include "ngarig/planner/nga_options.h"
#include "ngarig/planner/reconstruction_options.h"
#include "ngarig/util/option_table.h"

namespace ngarig::app {

// A request to stop one run, from any thread (a panel's Abort button, a signal the caller owns).
// The scan polls it between steps and, while it runs, Cancel() also stops the turntable at once
// (fw::Turntable::RequestStop); the later stages finish what they do (they do not move the motor).
class CancelToken {
 public:
  void Cancel(const std::string& reason);
  std::optional<std::string> reason() const;
  // While set, Cancel() calls `stop` too (from the cancelling thread, under the token's lock: it must be
  // thread-safe and must not block). SetStop({}) returns once no Cancel() is calling the old one.
  void SetStop(std::function<void()> stop);

 private:
  mutable std::mutex mu_;
  std::optional<std::string> reason_;
  std::function<void()> stop_;
};

// ---- scan ----
struct ScanStageOptions {
  bool sim = false;             // the in-process simulated drive (and, without `camera`, the rendered rig)
  std::string can;              // the drive's CAN interface (not with sim)
  std::string camera;           // a V4L2 device, a recorded session folder, sim, or test[:FAULT,...]
  std::string sim_rig;          // sim: the rendered rig's file; empty: the built-in rig
  std::string sim_faults;       // sim: a fault-injection file (docs/sim-drive.md)
  acq::ScanConfig config;       // the scan, checks, camera and drive sections (scan.out_dir is `dir`)
  std::filesystem::path dir;    // the session folder
  bool resume = false;          // continue `dir` after its last good view
  // SIGINT/SIGTERM stop the motor for the scan's lifetime (fw::StopOnSignal). A caller that owns the
  // signals (`ngarig serve`) sets false and cancels through `cancel`.
  bool handle_signals = true;
  CancelToken* cancel = nullptr;  // optional
  std::string resume_command;   // what to run to continue (printed on a stop); empty: made from the options
};
int RunScanStage(const ScanStageOptions& o);

// ---- reconstruct ----
struct ReconstructStageOptions {
  std::filesystem::path session;          // a session whose views carry cameras, or
  std::string middlebury;                 // a Middlebury *_par.txt (then `out` is needed)
  std::filesystem::path out;              // empty: SESSION/reconstruction
  std::filesystem::path truth;            // a true mesh; empty: SESSION/ground_truth/object.ply if there
  planner::ReconstructionOptions reconstruction;
  bool use_readme_box = true;             // Middlebury: README.txt's bounding box as the region
  bool all_views = false;                 // Middlebury: not only the good-silhouette list
  bool pictures = true;
};
int RunReconstructStage(const ReconstructStageOptions& o);

// ---- plan ----
struct PlanStageOptions {
  std::filesystem::path session;          // reads SESSION/reconstruction/mesh.ply, or
  std::filesystem::path mesh;             // a mesh file
  std::string mesh_unit = "m";            // m | mm
  std::filesystem::path out;              // axes.json; empty: SESSION/plan/axes.json
  std::filesystem::path render;           // also draw the axes to this PNG; empty: no
  planner::NgaProfile profile = planner::NgaProfile::kScan;  // what `nga` started from (recorded)
  planner::NgaOptions nga;                // the planner's options, the profile applied
  std::filesystem::path robot_from_table_file;  // where nga.robot_from_table came from (for the command)
};
// The options `ngarig plan` starts from: the profile's (scan for a session, cad for a mesh).
PlanStageOptions DefaultPlanStageOptions(planner::NgaProfile profile);
int RunPlanStage(const PlanStageOptions& o);

// ---- export ----
struct ExportStageOptions {
  std::filesystem::path axes;   // axes.json
  std::string can;              // the gripper controller's bus; empty: no CAN
  std::string jsonl;            // a JSON-lines file, or "-" for stdout; empty: none
  // The transfer's frames as candump -L lines (what --can sends first, no retransmissions, on
  // interface `can0`), to FILE or "-"; empty: none. Needs no CAN (canplayer can replay it).
  std::string candump;
  int transfer_id = -1;         // 0..255, or -1: derived from the clock and the panel (with --candump: 0)
  std::string frame = "robot";  // robot | table
  int node = 1;                 // 1..8
  // The fields below are in ExportOptionFields() (rig.yaml export.KEY, `ngarig export --KEY-WITH-DASHES`).
  int max_axes = 0;             // 0..100, 0: all
  int retransmit_ms = 50;       // 1..10000
  int max_tries = 20;           // 1..1000
  int window = 16;              // frames in flight, 1..16 (fw::gripper::kMaxWindow)
  int max_attempts = 2;         // whole transfers when the controller rejects one, 1..10
  double timeout_s = 10;        // 0.001..600
  // Throws std::invalid_argument (exit 2) naming the key and its range (the exporter's ranges under this table's keys).
  void Check() const;
};
// Every ExportStageOptions field a user sets by name (issue #17: options declared once): frame,
// max_axes, retransmit_ms, max_tries, window, max_attempts, timeout_s. rig.yaml's export section and
// `ngarig export`'s flags (--max-axes, ...) are made from it. No range check here: Check().
const std::vector<util::OptionField<ExportStageOptions>>& ExportOptionFields();
int RunExportStage(const ExportStageOptions& o);

// ---- glue ----
// Runs `stage`, mapping what it throws to an exit code as `ngarig` does (cli.h), the error logged.
int RunStageGuarded(const std::function<int()>& stage);

// The command lines that re-run a stage with these options ("ngarig", "reconstruct", ...): only what
// differs from the command's defaults is written. `scan_config_file` holds o.config as YAML.
std::vector<std::string> ScanStageCommand(const ScanStageOptions& o, const std::filesystem::path& scan_config_file);
std::vector<std::string> ReconstructStageCommand(const ReconstructStageOptions& o);
std::vector<std::string> PlanStageCommand(const PlanStageOptions& o);
std::vector<std::string> ExportStageCommand(const ExportStageOptions& o);

// Reads a command line made by the functions above (or typed by hand) into the stage's options,
// without running it; args start at the subcommand ("reconstruct", ...). Throws InputError.
ReconstructStageOptions ParseReconstructCommand(const std::vector<std::string>& args);
PlanStageOptions ParsePlanCommand(const std::vector<std::string>& args);

// The effective options of a stage as JSON (run.json's stages[].options).
nlohmann::json ToJson(const planner::ReconstructionOptions& o);
nlohmann::json ToJson(const ReconstructStageOptions& o);
nlohmann::json ToJson(const PlanStageOptions& o);
nlohmann::json ToJson(const ExportStageOptions& o);

// "a b 'c d'": a command line as a shell reads it.
std::string ShellJoined(const std::vector<std::string>& args);

}  // namespace ngarig::app
