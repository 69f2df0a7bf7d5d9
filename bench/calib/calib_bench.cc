// 20 frames of the default simulated rig (640x480, sensor noise on) -> full turntable calibration.
#include <benchmark/benchmark.h>
#include <spdlog/spdlog.h>

#include "ngarig/calib/calibrate_frames.h"
#include "ngarig/sim/render.h"
#include "ngarig/sim/rig.h"

namespace {

using namespace ngarig;

const std::vector<calib::TurntableFrame>& Frames() {
  static const std::vector<calib::TurntableFrame> frames = [] {
    spdlog::set_level(spdlog::level::err);  // the border-tag warnings of every iteration
    sim::RigConfig rig;
    const sim::Renderer r(std::make_shared<const sim::Scene>(rig));
    std::vector<calib::TurntableFrame> f;
    for (int k = 0; k < 20; ++k) f.push_back({k, k * 18.0, false, r.Render(k * 18.0, 1 + k)});
    return f;
  }();
  return frames;
}

// Detection of the 20 frames + CalibrateTurntable (with the cross-validation's two extra solves).
void BM_Calibrate20Frames(benchmark::State& state) {
  const auto& frames = Frames();
  const calib::BoardLayout layout = calib::DefaultRigLayout();
  calib::DetectorOptions d;
  d.threads = static_cast<int>(state.range(0));
  double detect = 0, solve = 0;
  for (auto _ : state) {
    const auto r = calib::CalibrateTurntableFrames(frames, layout, d);
    benchmark::DoNotOptimize(r.calibration.rms_px);
    detect += r.detect_s;
    solve += r.solve_s;
  }
  state.counters["detect_s"] = benchmark::Counter(detect / state.iterations());
  state.counters["solve_s"] = benchmark::Counter(solve / state.iterations());
}
BENCHMARK(BM_Calibrate20Frames)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

// The solver alone (detections precomputed), without the cross-validation.
void BM_CalibrateTurntableOnly(benchmark::State& state) {
  const auto& frames = Frames();
  const calib::BoardLayout layout = calib::DefaultRigLayout();
  const calib::TagDetector det;
  std::vector<calib::TurntableView> views;
  for (const auto& f : frames)
    views.push_back({f.index, f.commanded_deg, false, calib::FilterForLayout(det.Detect(f.image), layout, 640, 480).tags});
  calib::CalibrationOptions o;
  o.cross_validate = state.range(0) != 0;
  for (auto _ : state) benchmark::DoNotOptimize(calib::CalibrateTurntable(layout, 640, 480, views, o).rms_px);
}
BENCHMARK(BM_CalibrateTurntableOnly)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
