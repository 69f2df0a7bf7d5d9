// ngarig bench: figures, not tests (docs/benchmarks.md).
//   ngarig bench pipeline [--from SESSION] [--repeat N]
//     The compute of a recorded session -> axes: calibrate, reconstruct and plan on a copy of the
//     session (default: a 20-view session rendered by `ngarig sim render` first, not timed),
//     per stage wall time, the total, and the peak memory. Target (issue #9): <= 3 s, <= 1 GiB.
//   ngarig bench reconstruction [--objects all|a,b] [--materials a,b] [--paths background,predicted,colour-model]
//                               [--ycb DIR] [--middlebury PAR]... [--out DIR] [--json FILE]
//     The reconstruction suite (issue #16): ground-truth objects x materials x silhouette paths on the
//     simulated rig at the default options, each against its truth, and the real Middlebury sets;
//     prints the table (docs/reconstruction.md explains the columns).
//   ngarig bench faults [--seeds N] [--rows ...] [--jobs J] [--out DIR] [--json FILE]
//     The fault matrix (issue #22, cmd_bench_faults.cc; docs/testing.md).
// The module benchmarks (Google Benchmark) are separate programs under build/<preset>/*/bench/.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <filesystem>
#include <fstream>
#include <optional>
#include <iostream>
#include <sstream>

#include "command.h"
#include "ngarig/eval/reconstruction_suite.h"
#include "ngarig/planner/silhouette.h"
#include "ngarig/app/cli.h"
#include "ngarig/app/rig_config.h"
#include "ngarig/app/run_pipeline.h"
#include "ngarig/sim/render_session.h"
#include "ngarig/util/atomic_write.h"

namespace ngarig::app {
namespace {

namespace fs = std::filesystem;

struct BenchArgs {
  std::string from, work;
  int repeat = 1;
};

int RunBenchPipeline(const BenchArgs& a) {
  const fs::path work = a.work.empty() ? fs::temp_directory_path() / fmt::format("ngarig-bench-{}", getpid()) : fs::path(a.work);
  fs::create_directories(work);
  fs::path session = a.from;
  if (session.empty()) {
    session = work / "recorded";
    if (!fs::exists(session / "session.json")) {
      std::cout << "bench: rendering a 20-view session of the sim rig (not timed) -> " << session.string() << "\n";
      // The simulated rig's library calls, as `ngarig sim render --out SESSION` makes them.
      const sim::RigConfig rig = sim::LoadRig("default");
      sim::SimSessionOptions so;
      so.views = rig.views;
      so.step_deg = rig.step_deg;
      so.seed = rig.seed;
      so.producer = VersionString() + " bench";
      so.Check();
      const sim::Renderer renderer(std::make_shared<const sim::Scene>(rig));
      sim::WriteSimSession(renderer, session, so, {});
    }
  }
  std::vector<double> totals;
  RunRecord last;
  bool degraded = false;
  for (int i = 0; i < a.repeat; ++i) {
    PipelineArgs p;
    p.from = session.string();
    p.out = (work / fmt::format("run-{}", i)).string();
    fs::remove_all(p.out);
    p.stages = "calibrate,reconstruct,plan";
    p.log_level = "warn";
    PipelineOutcome out;
    const int rc = RunPipeline(p, &out);
    if (rc == kExitDegraded) {
      // It completed: the times are real, but of a degraded reconstruction (quality.json says why).
      spdlog::warn("bench: run {}: the reconstruction is degraded (exit 4); timed all the same", i);
      degraded = true;
    } else if (rc != kExitOk) {
      spdlog::error("bench: the pipeline failed (exit {})", rc);
      return rc;
    }
    double t = 0;
    for (const auto& s : out.record.stages) t += s.seconds;
    totals.push_back(t);
    last = out.record;
  }
  std::cout << "\nbench pipeline: recorded session -> axes (" << a.repeat << " run(s))\n";
  for (const auto& s : last.stages) std::cout << fmt::format("  {:<12} {:8.3f} s\n", s.name, s.seconds);
  std::sort(totals.begin(), totals.end());
  const double median = totals[totals.size() / 2];
  std::cout << fmt::format("  total        {:8.3f} s (median of {}), target <= 3 s{}\n", median, totals.size(),
                           median <= 3 ? "" : ": TARGET NOT MET")
            << fmt::format("  peak memory  {:8.0f} MiB, target <= 1024 MiB{}\n", last.peak_memory_mib,
                           last.peak_memory_mib <= 1024 ? "" : ": TARGET NOT MET");
  if (degraded) std::cout << "  (the reconstruction was degraded: exit 4, reconstruction/quality.json says why)\n";
  if (a.work.empty()) fs::remove_all(work);
  return kExitOk;
}

struct SuiteArgs {
  std::string objects = "all", materials = "glaze,smooth,patches,glossy,texture", paths = "background,predicted";
  std::string ycb, out, json, config, rig = "default";
  std::vector<std::string> middlebury;
  bool voxel_given = false;
  double voxel_mm = planner::ReconstructionOptions{}.voxel_mm;
  int threads = 0;
};

std::vector<std::string> SplitList(const std::string& text) {
  std::vector<std::string> v;
  std::stringstream in(text);
  for (std::string tok; std::getline(in, tok, ',');)
    if (!tok.empty()) v.push_back(tok);
  return v;
}

int RunBenchReconstruction(const SuiteArgs& a) {
  eval::SuiteOptions o;
  // A rig configuration's reconstruction section (what `ngarig run` would use), then --voxel-mm.
  if (!a.config.empty()) o.reconstruction = LoadRigConfig(a.config).reconstruction;
  if (a.config.empty() || a.voxel_given) o.reconstruction.voxel_mm = a.voxel_mm;
  o.reconstruction.Check();
  o.rig = sim::LoadRig(a.rig);  // cameras, lights, views; each case's object replaces the rig's
  o.ycb_dir = a.ycb;
  o.out_dir = a.out;
  o.threads = a.threads;
  if (!a.ycb.empty() && !fs::is_directory(a.ycb)) throw std::invalid_argument("--ycb " + a.ycb + ": not a folder");
  std::vector<std::string> objects = a.objects == "all" ? sim::BuiltInObjectNames() : SplitList(a.objects);
  if (a.objects == "all")
    for (const auto& y : sim::YcbObjectNames(o.ycb_dir)) objects.push_back(y);
  const std::vector<std::string> materials = SplitList(a.materials);
  for (const auto& m : materials) {
    sim::ObjectOptions probe;
    sim::ApplyMaterial(m, probe);  // throws for an unknown name before anything is rendered
  }
  std::vector<planner::SilhouetteMethod> paths;
  for (const auto& p : SplitList(a.paths)) {
    const auto m = planner::SilhouetteMethodFromName(p);
    if (m != planner::SilhouetteMethod::kBackground && m != planner::SilhouetteMethod::kColourModel &&
        m != planner::SilhouetteMethod::kPredicted)
      throw std::invalid_argument("--paths: background, colour-model and predicted only, got '" + p + "'");
    paths.push_back(m);
  }
  for (const auto& m : a.middlebury)
    if (!fs::exists(m)) throw std::invalid_argument("--middlebury " + m + ": no such file");
  std::cout << "bench reconstruction: " << objects.size() << " objects x " << materials.size() << " materials x "
            << paths.size() << " silhouette paths, " << o.reconstruction.voxel_mm << " mm voxels, "
            << (a.rig == "default" ? std::string("the default rig") : "the rig " + a.rig) << " (" << o.rig.views
            << " views of " << o.rig.camera.width_px << " x " << o.rig.camera.height_px << "), "
            << (a.config.empty() ? std::string("default options") : "the options of " + a.config) << "\n";
  const eval::BackgroundPass background(o.rig);
  std::vector<eval::CaseResult> cases;
  for (const auto& name : objects) {
    for (const auto& m : materials) {
      const sim::SuiteObject probe = sim::MakeSuiteObject(name, o.ycb_dir, 0.004);
      if (!sim::MaterialApplies(m, probe)) continue;
      std::optional<eval::RenderedCase> rc;
      try {
        rc = eval::RenderCase(name, m, o, background);
      } catch (const std::exception& e) {
        // One object that cannot be rendered (a missing texture file) is a row, not the end of the table.
        for (const auto p : paths) {
          eval::CaseResult c;
          c.object = name;
          c.material = m;
          c.path = p;
          c.error = std::string("cannot render: ") + e.what();
          cases.push_back(c);
          std::cout << eval::FormatSuiteTable({cases.back()}, {}) << std::flush;
        }
        continue;
      }
      for (const auto p : paths) {
        cases.push_back(eval::RunCase(*rc, p, o));
        // Each case's row as it is measured; the whole table, with its header, at the end.
        const std::string table = eval::FormatSuiteTable({cases.back()}, {});
        const auto rows = table.find("\n", table.find("\n") + 1);
        std::cout << (rows == std::string::npos ? table : table.substr(rows + 1)) << std::flush;
      }
    }
  }
  std::vector<eval::RealSetResult> real;
  for (const auto& m : a.middlebury) real.push_back(eval::RunMiddlebury(m, o));
  std::cout << "\n" << eval::FormatSuiteTable(cases, real);
  if (!a.json.empty()) {
    util::WriteFileAtomic(a.json, eval::SuiteToJsonText(cases, real) + "\n");
  }
  return kExitOk;
}

}  // namespace

void RegisterBenchCommand(CLI::App& app, CommandAction& action) {
  auto* cmd = app.add_subcommand("bench", "Figures: bench pipeline | reconstruction | faults (docs/benchmarks.md, docs/testing.md)");
  cmd->require_subcommand(1);
  auto a = std::make_shared<BenchArgs>();
  auto* p = cmd->add_subcommand("pipeline", "Recorded session -> axes: calibrate, reconstruct, plan; times and peak memory");
  p->add_option("--from", a->from, "the recorded session (default: render the sim rig's 20 views first)");
  p->add_option("--work", a->work, "keep the runs in this folder (default: a temporary one, removed)");
  p->add_option("--repeat", a->repeat, "runs (the median total is reported)")->check(CLI::Range(1, 100));
  p->callback([&action, a] { action = [a] { return RunBenchPipeline(*a); }; });

  auto r = std::make_shared<SuiteArgs>();
  auto* rc = cmd->add_subcommand("reconstruction",
                                 "The reconstruction suite: objects x materials x silhouette paths against their truth");
  rc->add_option("--objects", r->objects, "all, or a comma list (box,cylinder,sphere,cone,torus,mug,bottle,plate,"
                                          "bracket,frame,dumbbell,teapot, ycb-* with --ycb)")->capture_default_str();
  rc->add_option("--materials", r->materials, "comma list of glaze, smooth, patches, glossy, texture, dark")
      ->capture_default_str();
  rc->add_option("--paths", r->paths, "silhouette paths: background, predicted (the default without a background pass), colour-model")->capture_default_str();
  rc->add_option("--ycb", r->ycb, "the YCB objects' folder (e.g. ../shared/data/ycb)");
  rc->add_option("--middlebury", r->middlebury, "a Middlebury *_par.txt to reconstruct at the defaults (repeatable)");
  rc->add_option("--voxel-mm", r->voxel_mm, "voxel edge, millimetres")->capture_default_str();
  rc->add_option("--config", r->config, "a rig.yaml whose reconstruction section replaces the defaults")
      ->check(CLI::ExistingFile);
  rc->add_option("--rig", r->rig,
                 "the simulated rig the cases are rendered on: default, or a rig file as for `ngarig sim render --rig` "
                 "(camera, placement, light, views; its object is replaced by each case's)")
      ->capture_default_str();
  rc->add_option("--out", r->out, "write each case's masks, meshes and pictures under this folder");
  rc->add_option("--json", r->json, "write the figures as JSON to this file");
  rc->add_option("--threads", r->threads, "worker threads (0: all cores)")->capture_default_str();
  rc->callback([&action, r, rc] {
    r->voxel_given = rc->count("--voxel-mm") > 0;
    action = [r] { return RunBenchReconstruction(*r); };
  });
  RegisterBenchFaultsSubcommand(*cmd, action);
}

}  // namespace ngarig::app
