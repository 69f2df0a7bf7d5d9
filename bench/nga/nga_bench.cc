// NgaPlanner::Plan speed (one core) on meshes of about 5k, 20k and 80k triangles: the Utah teapot
// (ngarig_sim) at three tessellations, a mug and a sphere (the sphere is the worst case for the
// couples: every patch faces many others), and one real scan. Figures: docs/nga.md.
#include <benchmark/benchmark.h>
#include <spdlog/spdlog.h>

#include "ngarig/planner/mesh_io.h"
#include "ngarig/planner/nga.h"
#include "ngarig/planner/nga_shapes.h"
#include "ngarig/sim/teapot.h"

namespace {

using ngarig::planner::NgaOptions;
using ngarig::planner::NgaPlanner;
using ngarig::planner::TriangleMesh;

// Teapot tessellations giving about 5k, 20k and 80k triangles.
TriangleMesh Teapot(int level) {
  ngarig::sim::TeapotOptions t;
  const int scale[] = {1, 2, 4};  // x2 per side per level: about x4 triangles
  t.around = 56 * scale[level];
  t.profile = 36 * scale[level];
  t.tube_around = 12 * scale[level];
  t.handle_along = 20 * scale[level];
  t.spout_along = 16 * scale[level];
  return ngarig::sim::MakeTeapot(t);
}

TriangleMesh Mug(int level) {
  const int seg[] = {48, 96, 192};
  return ngarig::planner::shapes::Mug(0.04, 0.1, seg[level]);
}

TriangleMesh Sphere(int level) { return ngarig::planner::shapes::Sphere(0.05, 4 + level); }

// A real scan: YCB 005_tomato_soup_can (tests/data/ycb, 15.7k triangles; ribbed sides, many patches).
TriangleMesh SoupCan(int) {
  TriangleMesh m = ngarig::planner::LoadMesh(std::string(NGARIG_NGA_BENCH_DATA) + "/ycb/tomato_soup_can.obj");
  const double z0 = ngarig::planner::BoundingBox(m).min().z();
  for (auto& v : m.vertices) v.z() -= z0;
  return m;
}

// Profile: the paper's settings (cad, the default) or the scan profile of `ngarig plan SESSION`.
template <TriangleMesh (*Make)(int), bool kScanProfile = false>
void BM_Plan(benchmark::State& state) {
  spdlog::set_level(spdlog::level::err);
  const TriangleMesh mesh = Make(static_cast<int>(state.range(0)));
  NgaOptions o;
  if (kScanProfile) ngarig::planner::ApplyNgaProfile(o, ngarig::planner::NgaProfile::kScan);
  o.max_edge_m = 0;  // the meshes are fine already; measure the planner, not the splitting
  const NgaPlanner planner(o);
  std::size_t axes = 0;
  double prep = 0, surf = 0, coup = 0, idx = 0, iter = 0, qual = 0;
  for (auto _ : state) {
    auto r = planner.Plan(mesh);
    axes = r.axes.size();
    prep += r.timings.prepare_ms;
    surf += r.timings.surfaces_ms;
    coup += r.timings.couples_ms;
    idx += r.timings.index_ms;
    iter += r.timings.iterations_ms;
    qual += r.timings.quality_ms;
    benchmark::DoNotOptimize(r);
  }
  const double n = static_cast<double>(state.iterations());
  state.counters["triangles"] = static_cast<double>(mesh.faces.size());
  state.counters["axes"] = static_cast<double>(axes);
  state.counters["prepare_ms"] = prep / n;
  state.counters["surfaces_ms"] = surf / n;
  state.counters["couples_ms"] = coup / n;
  state.counters["index_ms"] = idx / n;
  state.counters["iterations_ms"] = iter / n;
  state.counters["quality_ms"] = qual / n;
}

// The steps on their own (CPU time is the honest figure on a loaded machine).
template <TriangleMesh (*Make)(int)>
void BM_Prepare(benchmark::State& state) {
  const TriangleMesh mesh = Make(static_cast<int>(state.range(0)));
  NgaOptions o;
  o.max_edge_m = 0;
  for (auto _ : state) benchmark::DoNotOptimize(ngarig::planner::PrepareMesh(mesh, o));
}
template <TriangleMesh (*Make)(int)>
void BM_Index(benchmark::State& state) {
  const TriangleMesh mesh = Make(static_cast<int>(state.range(0)));
  NgaOptions o;
  o.max_edge_m = 0;
  const auto p = ngarig::planner::PrepareMesh(mesh, o);
  for (auto _ : state) benchmark::DoNotOptimize(ngarig::planner::MeshLineCaster(p));
}
template <TriangleMesh (*Make)(int)>
void BM_Surfaces(benchmark::State& state) {
  const TriangleMesh mesh = Make(static_cast<int>(state.range(0)));
  NgaOptions o;
  o.max_edge_m = 0;
  const auto p = ngarig::planner::PrepareMesh(mesh, o);
  for (auto _ : state) benchmark::DoNotOptimize(ngarig::planner::BuildMegaSurfaces(p, o));
}
BENCHMARK_TEMPLATE(BM_Prepare, Teapot)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK_TEMPLATE(BM_Index, Teapot)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK_TEMPLATE(BM_Surfaces, Teapot)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK_TEMPLATE(BM_Index, Sphere)->Arg(1)->Unit(benchmark::kMillisecond);

BENCHMARK_TEMPLATE(BM_Plan, Teapot)->Arg(0)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond);
BENCHMARK_TEMPLATE(BM_Plan, Teapot, true)->Name("BM_PlanScanProfile<Teapot>")->Arg(0)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond);
BENCHMARK_TEMPLATE(BM_Plan, Mug)->Arg(0)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond);
BENCHMARK_TEMPLATE(BM_Plan, Sphere)->Arg(0)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond);
BENCHMARK_TEMPLATE(BM_Plan, SoupCan)->Arg(0)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
