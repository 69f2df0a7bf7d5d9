// ngarig bench: figures, not tests (docs/benchmarks.md).
//   ngarig bench pipeline [--from SESSION] [--repeat N]
//     The compute of a recorded session -> axes: calibrate, reconstruct and plan on a copy of the
//     session (default: a 20-view session rendered by `ngarig sim render` first, not timed),
//     per stage wall time, the total, and the peak memory. Target (issue #9): <= 3 s, <= 1 GiB.
// The module benchmarks (Google Benchmark) are separate programs under build/<preset>/*/bench/.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <filesystem>
#include <iostream>

#include "command.h"
#include "ngarig/app/cli.h"
#include "ngarig/app/run_pipeline.h"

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
      const int rc = RunCli({"ngarig", "--log-level", "warn", "sim", "render", "--out", session.string()});
      if (rc != kExitOk) return rc;
    }
  }
  std::vector<double> totals;
  RunRecord last;
  for (int i = 0; i < a.repeat; ++i) {
    PipelineArgs p;
    p.from = session.string();
    p.out = (work / fmt::format("run-{}", i)).string();
    fs::remove_all(p.out);
    p.stages = "calibrate,reconstruct,plan";
    p.log_level = "warn";
    PipelineOutcome out;
    const int rc = RunPipeline(p, &out);
    if (rc != kExitOk) {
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
  std::cout << fmt::format("  total        {:8.3f} s (median of {}), target <= 3 s\n", totals[totals.size() / 2], totals.size())
            << fmt::format("  peak memory  {:8.0f} MiB, target <= 1024 MiB\n", last.peak_memory_mib);
  if (a.work.empty()) fs::remove_all(work);
  return kExitOk;
}

}  // namespace

void RegisterBenchCommand(CLI::App& app, CommandAction& action) {
  auto* cmd = app.add_subcommand("bench", "Benchmarks with figures (the pipeline's compute; docs/benchmarks.md)");
  cmd->require_subcommand(1);
  auto a = std::make_shared<BenchArgs>();
  auto* p = cmd->add_subcommand("pipeline", "Recorded session -> axes: calibrate, reconstruct, plan; times and peak memory");
  p->add_option("--from", a->from, "the recorded session (default: render the sim rig's 20 views first)");
  p->add_option("--work", a->work, "keep the runs in this folder (default: a temporary one, removed)");
  p->add_option("--repeat", a->repeat, "runs (the median total is reported)")->check(CLI::Range(1, 100));
  p->callback([&action, a] { action = [a] { return RunBenchPipeline(*a); }; });
}

}  // namespace ngarig::app
