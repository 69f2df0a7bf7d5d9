// ngarig run: the one-button pipeline scan -> calibrate -> reconstruct -> plan -> export, then
// report.html (docs/cli.md, docs/rig-config.md).
//
//   ngarig run (--sim | --can IFACE --camera DEV) [--config rig.yaml] --out DIR
//   ngarig run --resume DIR [--sim | --can IFACE --camera DEV] [--config rig.yaml]
//   ngarig run --from SESSION [--out DIR] [--stages calibrate,reconstruct,plan,export]
//
// Each stage is a library call (stages.h) with the typed options the rig configuration gives it; run.json
// records each stage's effective options and a command line that re-runs it with them (the report lists
// them). The whole configuration is checked before the first stage, so a bad key never moves the motor.
#include <spdlog/spdlog.h>
#include <sys/resource.h>
#include <yaml-cpp/yaml.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "command.h"
#include "ngarig/acquisition/errors.h"
#include "ngarig/util/atomic_write.h"
#include "ngarig/acquisition/file_system.h"
#include "ngarig/acquisition/session.h"
#include "ngarig/app/cli.h"
#include "ngarig/app/report.h"
#include "ngarig/app/rig_config.h"
#include "ngarig/app/run_pipeline.h"
#include "ngarig/app/stages.h"
#include "calibrate_stage.h"
#include "ngarig/acquisition/scan_config.h"
#include "ngarig/calib/option_table.h"
#include "ngarig/planner/reconstruction_option_table.h"
#include "version.h"

namespace ngarig::app {

namespace fs = std::filesystem;

const std::vector<std::string>& PipelineStages() {
  static const std::vector<std::string> k = {"scan", "calibrate", "reconstruct", "plan", "export"};
  return k;
}

namespace {

double PeakMemoryMib() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;  // ru_maxrss is in KiB on Linux
}

}  // namespace

std::vector<std::string> ParseStageList(const std::string& list) {
  std::vector<std::string> out;
  std::stringstream ss(list);
  for (std::string s; std::getline(ss, s, ',');) {
    if (s.empty()) continue;
    if (std::find(PipelineStages().begin(), PipelineStages().end(), s) == PipelineStages().end())
      throw acq::InputError(fmt::format("--stages: '{}' is not a stage (scan, calibrate, reconstruct, plan, export)", s));
    if (std::find(out.begin(), out.end(), s) != out.end()) throw acq::InputError(fmt::format("--stages: '{}' twice", s));
    out.push_back(s);
  }
  if (out.empty()) throw acq::InputError("--stages: give at least one stage");
  // In pipeline order, whatever order they were given in.
  std::vector<std::string> ordered;
  for (const auto& s : PipelineStages())
    if (std::find(out.begin(), out.end(), s) != out.end()) ordered.push_back(s);
  return ordered;
}

namespace {

// Everything a run needs, checked and resolved from its arguments and the rig configuration before any
// stage (and any motor) starts: the folder, the stages, and each stage's typed options.
struct PipelinePlan {
  RigConfig cfg;
  fs::path dir;
  std::vector<std::string> stages;
  std::string title;
  std::string export_target;
  std::string scan_yaml;         // the scan's effective sections, kept in the session as scan-config.yaml
  fs::path scan_config_file;
  fs::path robot_file;           // plan.robot_from_table, written into the session before the plan stage
  ScanStageOptions scan;
  CalibrateStageOptions calibrate;
  ReconstructStageOptions reconstruct;
  PlanStageOptions plan;
  ExportStageOptions exporting;
};

// The folder the run works in, checked: --resume's, --from's (or its copy), or a new --out.
fs::path RunFolder(const PipelineArgs& a, const std::vector<std::string>& stages) {
  fs::path dir;
  if (!a.resume.empty()) dir = a.resume;
  else if (!a.from.empty()) dir = a.out.empty() ? fs::path(a.from) : fs::path(a.out);
  else dir = a.out;
  if (dir.empty()) throw acq::InputError("ngarig run: give --out DIR");
  const bool scans = std::find(stages.begin(), stages.end(), "scan") != stages.end();
  if (!a.from.empty() && scans) throw acq::InputError("ngarig run --from: the session is already scanned; leave 'scan' out of --stages");
  if (!a.resume.empty() || !a.from.empty()) acq::LoadSession(a.resume.empty() ? fs::path(a.from) : fs::path(a.resume));
  if (a.resume.empty() && a.from.empty() && !acq::IsUnstartedSessionFolder(dir))
    throw acq::InputError(fmt::format("{} exists and is not empty: choose a new --out, continue it with --resume {}, "
                                      "or re-run stages with --from {}",
                                      dir.string(), dir.string(), dir.string()));
  return dir;
}

// --set SECTION.KEY=VALUE over the rig configuration, section by section through the options tables; the
// options are checked again and scan-config.yaml is written from the effective scan options.
void ApplyRunSets(const PipelineArgs& a, PipelinePlan& p) {
  for (const std::string& kv : a.set) {
    const auto eq = kv.find('='), dot = kv.find('.');
    if (eq == std::string::npos || dot == std::string::npos || dot > eq)
      throw acq::InputError("--set " + kv + ": write SECTION.KEY=VALUE (e.g. --set drive.sdo_timeout_ms=1000)");
    const std::string section = kv.substr(0, dot), key = kv.substr(dot + 1, eq - dot - 1), value = kv.substr(eq + 1);
    if (section == "export" || section == "plan") {
      try {
        if (section == "export")
          util::SetOption(ExportOptionFields(), p.exporting, key, value, "export");
        else if (key == "max_opening_mm")  // rig.yaml's name for it
          p.plan.nga.max_opening_m = util::ParseOptionNumber(value) / 1000;
        else
          util::SetOption(planner::NgaOptionFields(), p.plan.nga, key, value, "plan");
      } catch (const std::invalid_argument& e) {
        throw acq::InputError(fmt::format("--set {}: {}", kv, e.what()));
      }
      continue;
    }
    if (section != "calibration" && section != "reconstruction") {
      acq::SetScanConfigWord(p.scan.config, kv);  // its messages name --set
      continue;
    }
    bool known = true;
    try {
      if (section == "calibration")
        known = calib::SetCalibrationKey(p.calibrate.detector, p.calibrate.calibration, key, value);
      else
        planner::SetReconstructionOption(p.reconstruct.reconstruction, key, value);
    } catch (const std::invalid_argument& e) {
      throw acq::InputError(fmt::format("--set {}: {}", kv, e.what()));
    }
    if (!known) throw acq::InputError(fmt::format("--set {}: no calibration key '{}' (known: {})", kv, key, calib::CalibrationKeys()));
  }
  if (a.set.empty()) return;
  try {
    acq::CheckScanConfig(p.scan.config, "--set");
    p.calibrate.detector.Check();
    p.calibrate.calibration.Check();
    p.reconstruct.reconstruction.Check();
    p.plan.nga.Check();
    p.exporting.Check();
  } catch (const std::invalid_argument& e) {
    throw acq::InputError(fmt::format("--set: {}", e.what()));
  }
  p.scan_yaml = acq::ScanConfigYaml(p.scan.config);
  for (const std::string& kv : a.set) p.scan.resume_command += " " + ShellJoined({"--set", kv});
}

PipelinePlan PlanRun(const PipelineArgs& a) {
  const int sources = (a.sim ? 1 : 0) + (!a.can.empty() ? 1 : 0) + (!a.from.empty() ? 1 : 0);
  if (a.from.empty() && a.resume.empty() && sources != 1)
    throw acq::InputError("ngarig run: give one of --sim, --can IFACE --camera DEV, or --from SESSION");
  if (!a.from.empty() && (a.sim || !a.can.empty() || !a.resume.empty()))
    throw acq::InputError("ngarig run --from SESSION re-runs stages of a finished scan: no --sim/--can/--resume with it");
  if (!a.resume.empty() && !a.sim && a.can.empty())
    throw acq::InputError("ngarig run --resume DIR: say which rig continues the scan (--sim, or --can IFACE --camera DEV)");
  PipelinePlan p;
  p.cfg = a.config.empty() ? ParseRigConfig("", "<defaults>") : LoadRigConfig(a.config);
  const RigConfig& cfg = p.cfg;
  const std::string can = a.can;
  const std::string camera = !a.camera.empty() || can.empty() ? a.camera
                             : !cfg.camera_device.empty()  ? cfg.camera_device
                                                           : acq::ParseScanConfig(cfg.scan_yaml, cfg.source).camera.device;
  if (!can.empty() && camera.empty()) throw acq::InputError("ngarig run --can: give --camera DEV (or rig.camera_device)");
  p.stages = !a.stages.empty() ? ParseStageList(a.stages)
             : a.from.empty()  ? PipelineStages()
                               : std::vector<std::string>{"calibrate", "reconstruct", "plan", "export"};
  p.dir = RunFolder(a, p.stages);
  p.export_target = a.export_target.empty() ? cfg.export_target : a.export_target;
  if (p.export_target == "can" && a.sim && cfg.export_interface.empty())
    throw acq::InputError("ngarig run --sim with export.target can: name the gripper controller's bus (export.interface)");
  p.title = "ngarig run " + (a.sim ? std::string("--sim") : !can.empty() ? "--can " + can : "--from " + a.from);

  // The simulated rig places the object by itself, so `--sim` scans the empty turntable first
  // (better silhouettes: docs/reconstruction.md) unless the configuration says otherwise.
  p.scan_yaml = cfg.scan_yaml;
  if (a.sim && !cfg.background_pass_given && a.resume.empty()) {
    YAML::Node n = YAML::Load(p.scan_yaml);
    if (!n.IsMap()) n = YAML::Node(YAML::NodeType::Map);
    n["scan"]["background_pass"] = true;
    p.scan_yaml = YAML::Dump(n);
  }
  p.scan_config_file = p.dir / "scan-config.yaml";
  p.robot_file = cfg.robot_from_table_json.empty() ? fs::path() : p.dir / "robot-from-table.json";

  ScanStageOptions& scan = p.scan;
  scan.sim = a.sim;
  if (!a.sim) {
    scan.can = can;
    scan.camera = camera;
  }
  scan.sim_rig = a.sim ? cfg.sim_rig : std::string();
  scan.sim_faults = a.sim_faults;
  scan.config = acq::ParseScanConfig(p.scan_yaml, cfg.source);
  scan.dir = p.dir;
  scan.resume = !a.resume.empty();
  scan.handle_signals = a.handle_signals;
  scan.cancel = a.cancel;
  // A command line a shell reads back as it was meant (paths with spaces or quotes quoted).
  std::vector<std::string> resume = {"ngarig", "run", "--resume", p.dir.string()};
  if (a.sim)
    resume.push_back("--sim");
  else
    resume.insert(resume.end(), {"--can", can, "--camera", camera});
  if (!a.config.empty()) resume.insert(resume.end(), {"--config", a.config});
  scan.resume_command = ShellJoined(resume);
  p.calibrate.layout = cfg.layout;
  p.calibrate.border_px = cfg.border_px;
  p.calibrate.detector = cfg.detector;
  p.calibrate.calibration = cfg.calibration;
  p.reconstruct.session = p.dir;
  p.reconstruct.reconstruction = cfg.reconstruction;
  p.plan.session = p.dir;
  p.plan.out = p.dir / "axes.json";
  p.plan.render = p.dir / "plan" / "axes.png";
  p.plan.profile = cfg.plan_profile;
  p.plan.nga = cfg.plan;
  p.plan.robot_from_table_file = p.robot_file;
  p.exporting = cfg.exporting;  // export.frame, max_axes, retransmit_ms, ... (ExportOptionFields)
  p.exporting.axes = p.dir / "axes.json";
  if (p.export_target == "jsonl") {
    p.exporting.jsonl = (p.dir / cfg.export_file).string();
  } else {
    p.exporting.can = cfg.export_interface.empty() ? (can.empty() ? cfg.can_interface : can) : cfg.export_interface;
    if (cfg.export_node) p.exporting.node = cfg.export_node;
  }
  ApplyRunSets(a, p);
  return p;
}

// --from SESSION --out DIR: the stages write into a copy, the original stays as it was.
void CopyFromSession(const PipelineArgs& a, const fs::path& dir) {
  if (a.from.empty() || a.out.empty() || fs::weakly_canonical(a.from) == fs::weakly_canonical(a.out)) return;
  std::error_code ec;
  if (fs::exists(dir, ec) && !fs::is_empty(dir, ec))
    throw acq::InputError(fmt::format("{} exists and is not empty: choose a new --out", dir.string()));
  fs::create_directories(dir);
  fs::copy(a.from, dir, fs::copy_options::recursive);
  spdlog::info("run: copied {} to {}", a.from, dir.string());
}

// What a stage runs, the command line that re-runs it, and its effective options.
struct Stage {
  std::function<int()> run;
  std::vector<std::string> command;
  nlohmann::json options;
};

Stage StageFor(const std::string& name, const PipelinePlan& p) {
  const std::string d = p.dir.string();
  if (name == "scan")
    return {[&p] { return RunScanStage(p.scan); },
            ScanStageCommand(p.scan, p.scan_config_file),
            {{"sim", p.scan.sim},
             {"can", p.scan.can},
             {"camera", p.scan.camera},
             {"sim_rig", p.scan.sim_rig},
             {"sim_faults", p.scan.sim_faults},
             {"dir", d},
             {"resume", p.scan.resume},
             {"config_file", p.scan_config_file.string()}}};
  if (name == "calibrate") {
    nlohmann::json options = ToJson(p.calibrate);
    options["session"] = d;
    return {[&p] { return RunCalibrateStage(p.dir, p.calibrate); }, CalibrateStageCommand(d, p.calibrate), options};
  }
  if (name == "reconstruct")
    return {[&p] { return RunReconstructStage(p.reconstruct); }, ReconstructStageCommand(p.reconstruct),
            ToJson(p.reconstruct)};
  if (name == "plan") return {[&p] { return RunPlanStage(p.plan); }, PlanStageCommand(p.plan), ToJson(p.plan)};
  return {[&p] { return RunExportStage(p.exporting); }, ExportStageCommand(p.exporting), ToJson(p.exporting)};
}

// Runs stage `name` (k of n) and records it; what the stage throws is its exit code (RunStageGuarded).
StageRecord RunOneStage(const std::string& name, const PipelinePlan& p, const PipelineArgs& a, std::size_t k,
                        const StageFn& on_stage) {
  const std::size_t n = p.stages.size();
  StageRecord rec;
  rec.name = name;
  if (name == "plan") {
    fs::create_directories(p.dir / "plan");
    if (!p.robot_file.empty()) util::WriteFileAtomic(p.robot_file, p.cfg.robot_from_table_json);
  }
  const Stage st = StageFor(name, p);
  rec.command = ShellJoined(st.command);
  rec.options_json = st.options.dump();
  std::cout << fmt::format("[{}/{}] {}: {}\n", k, n, name, rec.command) << std::flush;
  if (on_stage) on_stage(name, static_cast<int>(k), static_cast<int>(n));
  const auto t0 = std::chrono::steady_clock::now();
  {
    // --stage-log-level: the stages log at that level, the run's own lines at --log-level.
    const spdlog::level::level_enum run_level = spdlog::get_level();
    if (!a.log_level.empty()) spdlog::set_level(spdlog::level::from_str(a.log_level));
    rec.exit_code = RunStageGuarded(st.run);
    spdlog::set_level(run_level);
  }
  rec.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  // Exit 4 from a stage: it completed with a degraded result (the reconstruction fell back to its
  // visual hull); the run goes on and ends with exit 4 unless a later stage fails.
  const bool degraded = rec.exit_code == kExitDegraded;
  rec.status = rec.exit_code == kExitOk ? "ok" : degraded ? "degraded" : "failed";
  if (name == "scan" && fs::is_directory(p.dir)) {
    // Keep the scan's effective configuration in the session, so the recorded command re-runs.
    try {
      util::WriteFileAtomic(p.scan_config_file, p.scan_yaml);
    } catch (const std::exception& e) {
      spdlog::warn("run: {}", e.what());
    }
  }
  std::cout << fmt::format("[{}/{}] {} {} in {:.2f} s\n", k, n, name,
                           rec.exit_code == kExitOk ? "done"
                           : degraded              ? "DEGRADED (exit 4; see the stage's warning above)"
                                                   : fmt::format("FAILED (exit {})", rec.exit_code),
                           rec.seconds)
            << std::flush;
  if (degraded)
    rec.message = name == "reconstruct" ? "the reconstruction is degraded (reconstruction/quality.json: "
                                          "self_check.reason says why)"
                                        : "completed with a degraded result";
  else if (rec.exit_code != kExitOk)
    rec.message = name == "scan" ? "the session is resumable: " + p.scan.resume_command : "see the log above";
  return rec;
}

nlohmann::json RunJson(const RunRecord& run, int rc) {
  nlohmann::json j;
  j["format"] = "ngarig-run";
  j["version"] = 1;
  j["generator"] = run.version;
  j["complete"] = rc == kExitOk || rc == kExitDegraded;
  j["degraded"] = rc == kExitDegraded;
  j["stages"] = nlohmann::json::array();
  for (const auto& s : run.stages)
    j["stages"].push_back({{"name", s.name},
                           {"status", s.status},
                           {"exit", s.exit_code},
                           {"seconds", s.seconds},
                           {"command", s.command},
                           {"options", s.options_json.empty() ? nlohmann::json(nullptr) : nlohmann::json::parse(s.options_json)},
                           {"message", s.message}});
  j["peak_memory_mib"] = run.peak_memory_mib;
  return j;
}

}  // namespace

int RunPipeline(const PipelineArgs& a, PipelineOutcome* outcome, const StageFn& on_stage) {
  const PipelinePlan p = PlanRun(a);  // everything checked before any stage (and any motor) starts
  CopyFromSession(a, p.dir);
  RunRecord run;
  run.version = VersionString();
  run.title = p.title;
  std::cout << run.title << " -> " << p.dir.string() << ": " << p.stages.size() << " stage(s)\n" << std::flush;
  int rc = kExitOk;
  for (std::size_t k = 1; k <= p.stages.size(); ++k) {
    const std::string& name = p.stages[k - 1];
    if (name == "export" && p.export_target == "none") {
      run.stages.push_back({name, "skipped", 0, 0, "", "export.target is none", ""});
      continue;
    }
    StageRecord rec = RunOneStage(name, p, a, k, on_stage);
    run.stages.push_back(rec);
    if (rec.exit_code == kExitDegraded) {
      run.warnings.push_back(fmt::format("stage {} is degraded: {}", name, rec.message));
      if (rc == kExitOk) rc = kExitDegraded;
    } else if (rec.exit_code != kExitOk) {
      run.warnings.push_back(fmt::format("stage {} failed with exit code {}", name, rec.exit_code));
      rc = rec.exit_code;
      for (std::size_t j = k; j < p.stages.size(); ++j)
        run.stages.push_back({p.stages[j], "not_run", 0, 0, "", "an earlier stage failed", ""});
      break;
    }
  }

  // ---- summary, run.json, report.html ----
  run.peak_memory_mib = PeakMemoryMib();
  fs::path report;
  if (fs::is_directory(p.dir)) {
    try {
      util::WriteFileAtomic(p.dir / "run.json", RunJson(run, rc).dump(2) + "\n");
    } catch (const util::WriteError& e) {
      spdlog::error("{}", e.what());
      if (rc == kExitOk || rc == kExitDegraded) rc = kExitStorage;  // the run's record is part of its result
    }
    try {
      report = WriteReport(p.dir, run);
    } catch (const std::exception& e) {
      spdlog::warn("run: the report could not be written: {}", e.what());
    }
  }
  PrintRunSummary(p.dir, run, std::cout);
  if (!report.empty()) std::cout << "report: " << report.string() << "\n";
  if (outcome) {
    outcome->record = run;
    outcome->dir = p.dir;
  }
  return rc;
}

void PrintRunSummary(const fs::path& dir, const RunRecord& run, std::ostream& out) {
  out << "\nsummary\n";
  out << fmt::format("  {:<12} {:<8} {:>9}\n", "stage", "status", "time (s)");
  double total = 0;
  for (const auto& s : run.stages) {
    out << fmt::format("  {:<12} {:<8} {:>9.2f}\n", s.name, s.status, s.seconds);
    total += s.seconds;
  }
  out << fmt::format("  {:<12} {:<8} {:>9.2f}   peak memory {:.0f} MiB\n", "total", "", total, run.peak_memory_mib);
  auto read = [](const fs::path& p) -> std::optional<nlohmann::json> {
    std::ifstream in(p);
    if (!in) return std::nullopt;
    try {
      return nlohmann::json::parse(in);
    } catch (const std::exception&) {
      return std::nullopt;
    }
  };
  try {
    const acq::Session s = acq::LoadSession(dir);
    out << fmt::format("  views: {} of {} ({})\n", s.GoodViews(acq::Pass::kObject), s.rig.steps,
                       acq::SessionStatusName(s.status));
  } catch (const std::exception&) {
  }
  if (auto c = read(dir / "calibration" / "calibration.json")) {
    for (const char* key : {"rms_px", "reprojection_rms_px"})
      if (c->contains(key) && (*c)[key].is_number()) out << fmt::format("  reprojection RMS: {:.3f} px\n", (*c)[key].get<double>());
  }
  if (auto q = read(dir / "reconstruction" / "quality.json"); q && q->contains("mesh")) {
    const auto& m = (*q)["mesh"];
    out << fmt::format("  voxels: {}; mesh: {} vertices, {} faces, genus {}, {} component(s)\n",
                       q->contains("voxels") ? (*q)["voxels"].value("final_voxels", 0) : 0, m.value("vertices", 0),
                       m.value("faces", 0), m.value("genus", 0), m.value("components", 0));
    if (q->value("status", std::string("ok")) == "degraded" && q->contains("self_check"))
      out << "  reconstruction DEGRADED: " << (*q)["self_check"].value("reason", std::string()) << "\n";
  }
  if (auto ax = read(dir / "axes.json"); ax && ax->contains("axes")) {
    out << fmt::format("  axes: {}\n", (*ax)["axes"].size());
    for (const auto& a : (*ax)["axes"]) {
      const auto& dv = a["direction"];
      // An axis near or below the ill-defined threshold ranks by a fraction of its score (rank_weight):
      // said, so that the scores down the list need not fall.
      const bool checks = a.contains("checks");
      out << fmt::format("    #{} score {:.1f} cm2  dir ({:.3f}, {:.3f}, {:.3f})  {}  epsilon {:.4f}{}{}\n", a.value("rank", 0),
                         a.value("score_m2", 0.0) * 1e4, dv[0].get<double>(), dv[1].get<double>(), dv[2].get<double>(),
                         checks && a["checks"].value("passed", false) ? "grasp ok" : "grasp fails",
                         checks ? a["checks"].value("epsilon", 0.0) : 0.0,
                         a.value("ill_defined", false) ? "  ill-defined" : "",
                         a.value("rank_weight", 1.0) < 1 ? fmt::format(" (ranked by {:.2f} of its score)", a.value("rank_weight", 1.0)) : "");
    }
  }
}

void RegisterRunCommand(CLI::App& app, CommandAction& action) {
  auto a = std::make_shared<PipelineArgs>();
  auto* run = app.add_subcommand("run", "One button: scan -> calibrate -> reconstruct -> plan -> export, then report.html");
  run->add_flag("--sim", a->sim, "the embedded simulated rig (virtual CAN bus, sim drive, rendered camera, Utah teapot)");
  run->add_option("--can", a->can, "CAN interface of the turntable drive (e.g. can0)");
  run->add_option("--camera", a->camera, "camera: a V4L2 device, sim (rendered), test, or a recorded session folder");
  run->add_option("--config", a->config, "rig configuration (YAML; `ngarig config init` writes the default)");
  run->add_option("--out", a->out, "the session folder to create (with --from: where the copy goes)");
  run->add_option("--from", a->from, "re-run stages of a scanned session (default stages: calibrate..export)");
  run->add_option("--resume", a->resume, "continue an interrupted run's scan, then the remaining stages");
  run->add_option("--stages", a->stages, "comma-separated stages to run (scan,calibrate,reconstruct,plan,export)");
  run->add_option("--export", a->export_target, "override export.target: none, jsonl or can")
      ->check(CLI::IsMember({"none", "jsonl", "can"}));
  run->add_option("--sim-faults", a->sim_faults, "with --sim: fault injection for the simulated drive (JSON)");
  run->add_option("--stage-log-level", a->log_level, "log level of the stages (default: as --log-level)");
  run->add_option("--set", a->set,
                  "SECTION.KEY=VALUE over rig.yaml, for sections scan, checks, camera, drive, calibration, "
                  "reconstruction, plan (its options by name) and export (frame, max_axes, retransmit_ms, ...): every "
                  "key `ngarig config init` lists, e.g. --set drive.sdo_timeout_ms=1000; repeatable");
  run->callback([&action, a] { action = [a] { return RunPipeline(*a); }; });
}

}  // namespace ngarig::app
