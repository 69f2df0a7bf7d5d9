// The paper's workload (section 3.2: 20 images of a teapot, ~1.5 M voxels of 2 mm) on the simulated
// rig: silhouettes, view preparation (undistortion), visual hull coarse to fine (Fig. 11) against the
// plain single-resolution pass, voxel colouring, and the surface. Wall clock, 2 worker threads
// (the lead's machine has 2 cores); the views are rendered once before the benchmarks run.
#include <benchmark/benchmark.h>
#include <spdlog/cfg/env.h>
#include <spdlog/spdlog.h>

#include <sys/resource.h>

#include <cstdlib>
#include <fstream>
#include <memory>
#include <string>

#include "ngarig/planner/reconstruction.h"
#include "ngarig/planner/silhouette.h"
#include "ngarig/planner/voxel_surface.h"
#include "ngarig/util/memory.h"
#include "ngarig/sim/render.h"

namespace ngarig::planner {
namespace {

constexpr int kThreads = 2;

// The rig's sweep rendered with its true cameras and a background frame per view.
std::vector<CalibratedView> RenderViews(const sim::RigConfig& rig) {
  auto scene = std::make_shared<const sim::Scene>(rig);
  sim::Renderer r(scene);
  std::vector<CalibratedView> views;
  for (int k = 0; k < rig.views; ++k) {
    const double deg = k * rig.step_deg;
    CalibratedView v;
    v.name = "view_" + std::to_string(k);
    v.camera = rig.camera;
    v.table_from_camera = r.Truth(deg).table_from_camera;
    v.image = r.Render(deg, rig.seed + static_cast<uint64_t>(k));
    v.background = r.Expose(r.RenderBackground(deg).radiance, rig.seed + 1000 + static_cast<uint64_t>(k));
    views.push_back(v);
  }
  return views;
}

struct Workload {
  std::vector<CalibratedView> views;
  std::vector<cv::Mat> masks;
  std::unique_ptr<ViewSet> set;
  ReconstructionOptions options;
  VoxelGrid hull;
  HullStats hull_stats;
};

const Workload& Get() {
  static const Workload w = [] {
    spdlog::set_level(spdlog::level::warn);
    Workload x;
    sim::RigConfig rig;
    rig.quality.threads = 0;
    x.views = RenderViews(rig);
    x.options.threads = kThreads;
    x.masks = ComputeSilhouettes(x.views, x.options.silhouette, kThreads);
    x.set = std::make_unique<ViewSet>(x.views, x.masks, kThreads);
    x.hull = VisualHull(*x.set, x.options, &x.hull_stats);
    RemoveSmallComponents(x.hull, x.options.min_component_fraction);
    CropToSolid(x.hull, 4);
    return x;
  }();
  return w;
}

void Silhouettes(benchmark::State& state) {
  const auto& w = Get();
  for (auto _ : state) benchmark::DoNotOptimize(ComputeSilhouettes(w.views, w.options.silhouette, kThreads));
}
BENCHMARK(Silhouettes)->Unit(benchmark::kMillisecond)->UseRealTime();

void PrepareViews(benchmark::State& state) {
  const auto& w = Get();
  for (auto _ : state) {
    ViewSet set(w.views, w.masks, kThreads);
    benchmark::DoNotOptimize(set.size());
  }
}
BENCHMARK(PrepareViews)->Unit(benchmark::kMillisecond)->UseRealTime();

void HullCoarseToFine(benchmark::State& state) {
  const auto& w = Get();
  ReconstructionOptions o = w.options;
  o.coarse_levels = static_cast<int>(state.range(0));
  HullStats st;
  for (auto _ : state) benchmark::DoNotOptimize(VisualHull(*w.set, o, &st));
  state.counters["voxels"] = static_cast<double>(st.voxels);
  state.counters["projections"] = static_cast<double>(st.projections);
  state.counters["region_voxels"] = (st.region.sizes() / o.voxel_m()).prod();
}
BENCHMARK(HullCoarseToFine)->Arg(3)->Arg(4)->Arg(5)->Unit(benchmark::kMillisecond)->UseRealTime();

// The plain single-resolution pass over the hull's own (padded) box: every 2 mm voxel of the
// paper's ~1.5 M projected into every view (the bounding box given, as the paper's calibration did).
void HullPlainOverBox(benchmark::State& state) {
  const auto& w = Get();
  ReconstructionOptions o = w.options;
  o.coarse_levels = 0;
  o.region = w.hull_stats.bbox;
  o.region.min().array() -= 0.004;
  o.region.max().array() += 0.004;
  o.region.min().z() = 0;
  HullStats st;
  for (auto _ : state) benchmark::DoNotOptimize(VisualHull(*w.set, o, &st));
  state.counters["voxels"] = static_cast<double>(st.voxels);
  state.counters["projections"] = static_cast<double>(st.projections);
  state.counters["region_voxels"] = (st.region.sizes() / o.voxel_m()).prod();
}
BENCHMARK(HullPlainOverBox)->Unit(benchmark::kMillisecond)->UseRealTime();

// The plain pass over the whole automatic region (no box known beforehand).
void HullPlainOverRegion(benchmark::State& state) {
  const auto& w = Get();
  ReconstructionOptions o = w.options;
  o.coarse_levels = 0;
  HullStats st;
  for (auto _ : state) benchmark::DoNotOptimize(VisualHull(*w.set, o, &st));
  state.counters["projections"] = static_cast<double>(st.projections);
  state.counters["region_voxels"] = (st.region.sizes() / o.voxel_m()).prod();
}
BENCHMARK(HullPlainOverRegion)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);

void Colouring(benchmark::State& state) {
  const auto& w = Get();
  ColouringStats st;
  for (auto _ : state) {
    state.PauseTiming();
    VoxelGrid g = w.hull;
    state.ResumeTiming();
    st = ColourVoxels(g, *w.set, w.options);
  }
  state.counters["passes"] = st.iterations;
  state.counters["carved"] = static_cast<double>(st.carved);
  state.counters["tests"] = static_cast<double>(st.tested);
}
BENCHMARK(Colouring)->Unit(benchmark::kMillisecond)->UseRealTime();

// The same without the silhouette rule (issue #16): the difference is the rule's cost (its ray counts
// and the test of each voxel to carve).
void ColouringWithoutSilhouetteRule(benchmark::State& state) {
  const auto& w = Get();
  ReconstructionOptions o = w.options;
  o.silhouette_rule = false;
  ColouringStats st;
  for (auto _ : state) {
    state.PauseTiming();
    VoxelGrid g = w.hull;
    state.ResumeTiming();
    st = ColourVoxels(g, *w.set, o);
  }
  state.counters["passes"] = st.iterations;
  state.counters["carved"] = static_cast<double>(st.carved);
}
BENCHMARK(ColouringWithoutSilhouetteRule)->Unit(benchmark::kMillisecond)->UseRealTime();

void Surface(benchmark::State& state) {
  const auto& w = Get();
  for (auto _ : state) benchmark::DoNotOptimize(VoxelSurface(w.hull, w.options));
}
BENCHMARK(Surface)->Unit(benchmark::kMillisecond)->UseRealTime();

// The paper's stages together: silhouettes + preparation + visual hull (coarse to fine) + colouring.
void PaperWorkload(benchmark::State& state) {
  const auto& w = Get();
  ReconstructionOptions o = w.options;
  o.coarse_levels = static_cast<int>(state.range(0));
  for (auto _ : state) {
    auto masks = ComputeSilhouettes(w.views, o.silhouette, kThreads);
    ViewSet set(w.views, masks, kThreads);
    VoxelGrid g = VisualHull(set, o);
    RemoveSmallComponents(g, o.min_component_fraction);
    CropToSolid(g, 4);
    benchmark::DoNotOptimize(ColourVoxels(g, set, o));
  }
}
BENCHMARK(PaperWorkload)->Arg(0)->Arg(3)->Unit(benchmark::kMillisecond)->UseRealTime();

// VmHWM of /proc/self/status (MiB), or getrusage's peak where /proc is not there.
double PeakRssMiB() {
  std::ifstream status("/proc/self/status");
  for (std::string line; std::getline(status, line);)
    if (line.rfind("VmHWM:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;
}

// Issue #16's large workload: 36 views of 1280 x 960 (the default webcam at twice the resolution,
// 10 degrees apart) at 1 mm voxels, the whole Reconstruct() (background silhouettes, repair, hull,
// colouring, mesh, self-check). Target: <= 10 s wall on 2 cores and <= 1.5 GiB. peak_rss_MiB is the
// peak resident memory while Reconstruct() runs (the rendered inputs, ~270 MB, included).
struct LargeWorkload {
  std::vector<CalibratedView> views;
  ReconstructionOptions options;
};

const LargeWorkload& GetLarge() {
  static const LargeWorkload w = [] {
    spdlog::set_level(spdlog::level::warn);
    LargeWorkload x;
    sim::RigConfig rig;
    rig.quality.threads = 0;
    const auto d = sim::RigConfig::DefaultWebcam();
    rig.camera.width_px = 1280;
    rig.camera.height_px = 960;
    rig.camera.fx_px = d.fx_px * 2;
    rig.camera.fy_px = d.fy_px * 2;
    rig.camera.cx_px = (d.cx_px + 0.5) * 2 - 0.5;
    rig.camera.cy_px = (d.cy_px + 0.5) * 2 - 0.5;
    rig.views = 36;
    rig.step_deg = 10;
    x.views = RenderViews(rig);
    x.options.threads = kThreads;
    x.options.voxel_mm = 1.0;
    return x;
  }();
  return w;
}

void LargeWorkload36x1280x960At1mm(benchmark::State& state) {
  const auto& w = GetLarge();
  // SPDLOG_LEVEL=debug (or info): the reconstruction's own log lines, its steps' times among them
  // (the rendering above stays quiet).
  spdlog::cfg::load_env_levels();
  ReconstructionResult r;
  // The peak resident memory of the reconstruction itself (its inputs, ~270 MB, included): Linux
  // resets the process's high-water mark when "5" is written to /proc/self/clear_refs.
  std::ofstream clear_refs("/proc/self/clear_refs");
  clear_refs << "5" << std::flush;
  const bool reset = static_cast<bool>(clear_refs);
  for (auto _ : state) r = Reconstruct(w.views, w.options);
  state.counters["peak_rss_MiB"] = PeakRssMiB();
  state.counters["peak_rss_reset"] = reset ? 1 : 0;  // 0: the process's peak since it started
  state.counters["voxel_mm"] = r.voxel_mm;
  state.counters["hull_voxels"] = static_cast<double>(r.hull.voxels);
  state.counters["min_iou"] = r.min_reprojection_iou;
  state.counters["genus"] = r.topology.genus;
  state.counters["s_silhouettes"] = r.timings.silhouettes;
  state.counters["s_prepare"] = r.timings.prepare;
  state.counters["s_hull"] = r.timings.hull;
  state.counters["s_colouring"] = r.timings.colouring;
  state.counters["s_surface"] = r.timings.surface;
}
BENCHMARK(LargeWorkload36x1280x960At1mm)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);

}  // namespace
}  // namespace ngarig::planner

// As ngarig's own main: freed large buffers are kept for reuse (util/memory.h), so the figures are
// the ones `ngarig reconstruct` gets. NGARIG_BENCH_MALLOC_DEFAULTS=1 keeps glibc's defaults, to
// measure what the policy is worth.
int main(int argc, char** argv) {
  if (const char* d = std::getenv("NGARIG_BENCH_MALLOC_DEFAULTS"); !d || std::string(d) != "1")
    ngarig::util::KeepFreedMemory();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
