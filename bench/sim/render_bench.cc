// Renderer benchmarks (docs/sim-rig.md, "Speed"). Run: build/release/bench/sim/ngarig_bench_render
// The target: <= 50 ms for a ~20k-triangle object at 640 x 480, supersampled, on one core (threads = 1).
#include <benchmark/benchmark.h>

#include <memory>

#include "ngarig/sim/render.h"
#include "ngarig/sim/teapot.h"

namespace {

using ngarig::sim::Renderer;
using ngarig::sim::RigConfig;
using ngarig::sim::Scene;

std::shared_ptr<const Scene> MakeScene(bool shadows) {
  RigConfig rig;  // the default: 640 x 480, 4 x 4 supersampling at edges, one thread
  rig.light.shadows = shadows;
  return std::make_shared<const Scene>(rig);
}

// One frame of the default rig (the 19.5k-triangle teapot), noise-free linear radiance + coverage,
// over the 20 views of a sweep, into reused output buffers.
void BM_RenderDefaultRig(benchmark::State& state) {
  const Renderer r(MakeScene(state.range(0) != 0));
  ngarig::sim::LinearFrame f;
  int k = 0;
  for (auto _ : state) {
    r.RenderLinear(18.0 * (k++ % 20), f);
    benchmark::DoNotOptimize(f.radiance.data);
  }
  state.SetLabel(state.range(0) ? "shadows on" : "shadows off");
}
BENCHMARK(BM_RenderDefaultRig)->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond);

// The same, allocating new output images every frame (as RenderLinear(angle) does).
void BM_RenderDefaultRigFreshBuffers(benchmark::State& state) {
  const Renderer r(MakeScene(true));
  int k = 0;
  for (auto _ : state) {
    auto f = r.RenderLinear(18.0 * (k++ % 20));
    benchmark::DoNotOptimize(f.radiance.data);
  }
}
BENCHMARK(BM_RenderDefaultRigFreshBuffers)->Unit(benchmark::kMillisecond);

// The sensor alone: noise, sRGB, 8-bit.
void BM_Expose(benchmark::State& state) {
  const Renderer r(MakeScene(true));
  const auto f = r.RenderLinear(0.0);
  uint64_t seed = 1;
  for (auto _ : state) {
    auto img = r.Expose(f.radiance, seed++);
    benchmark::DoNotOptimize(img.data);
  }
}
BENCHMARK(BM_Expose)->Unit(benchmark::kMillisecond);

// Ground truth of one view (board corners, visibility and shadow tests).
void BM_Truth(benchmark::State& state) {
  const Renderer r(MakeScene(true));
  int k = 0;
  for (auto _ : state) {
    auto t = r.Truth(18.0 * (k++ % 20));
    benchmark::DoNotOptimize(t.tags.data());
  }
}
BENCHMARK(BM_Truth)->Unit(benchmark::kMillisecond);

// Building the scene: teapot tessellation, BVH, board textures; and the renderer's undistortion table.
void BM_BuildSceneAndRenderer(benchmark::State& state) {
  for (auto _ : state) {
    const Renderer r(MakeScene(true));
    benchmark::DoNotOptimize(&r);
  }
}
BENCHMARK(BM_BuildSceneAndRenderer)->Unit(benchmark::kMillisecond)->Iterations(3);

}  // namespace

BENCHMARK_MAIN();
