// Scan benchmark on the simulated rig in real time.
//   BM_ScanSimRig/w/h/rendered   one 20-view scan (18 deg steps, 200 ms extra settle, default motion
//                       profile: 90 deg/s, 180 deg/s^2) with fw::Turntable driving sim::SimDriveRunner over
//                       the virtual bus (SteadyClock, default idle), frames and session.json written
//                       atomically (fsync) to a temporary folder, CAN traffic logged. Camera: the test
//                       camera at w x h (rendered = 0: a camera whose capture costs ~ms, like a webcam's
//                       buffer dequeue), or the rendered rig (rendered = 1: sim::SimCameraAdapter, 640 x 480,
//                       default quality; its render time is capture time the scan cannot hide).
// The iteration time is the scan's wall time (homing to session complete). Counters:
//   drive_s      the drive's own motion time, ground truth from the sim: for every set-point, from the
//                drive accepting it to the drive raising "target reached" (statusword bit 10), summed
//   settle_s     the configured extra settle, summed (21 x 200 ms: 20 views and the return to 0)
//   home_s       homing, as timed by the controller
//   overhead_pct (wall - drive - settle - home) / (drive + settle + home) x 100; the goal is < 5 %
//   capture_ms / persist_ms   per view: flush + capture + checks, and PNG encode + atomic writes
// Run: build/release/bench/acquisition/ngarig_bench_scan
#include <benchmark/benchmark.h>
#include <spdlog/spdlog.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <map>
#include <mutex>
#include <optional>
#include <thread>
#include <unistd.h>

#include "ngarig/acquisition/scan_controller.h"
#include "ngarig/acquisition/test_camera.h"
#include "ngarig/acquisition/turntable_stage.h"
#include "ngarig/firmware_iface/candump_log.h"
#include "ngarig/firmware_iface/turntable.h"
#include "ngarig/sim/render.h"
#include "ngarig/sim/sim_camera_adapter.h"
#include "ngarig/sim/sim_drive.h"
#include "ngarig/firmware_iface/virtual_bus.h"

namespace {

using namespace std::chrono_literals;
namespace acq = ngarig::acq;
namespace fw = ngarig::fw;
namespace sim = ngarig::sim;
namespace fs = std::filesystem;

// Sums the drive's ground-truth motion time over every set-point: accepted -> "target reached".
class DriveWatch {
 public:
  explicit DriveWatch(const sim::SimDriveRunner& r) : runner_(r), thread_([this] { Loop(); }) {}
  ~DriveWatch() {
    stop_ = true;
    thread_.join();
  }
  std::chrono::nanoseconds Total() {
    std::lock_guard lk(mu_);
    return total_;
  }
  int Moves() {
    std::lock_guard lk(mu_);
    return moves_;
  }

 private:
  void Loop() {
    uint32_t last = runner_.Snapshot().setpoints_accepted;
    std::optional<std::chrono::nanoseconds> accepted;
    bool seen_low = false;
    while (!stop_) {
      const auto s = runner_.Snapshot();
      {
        std::lock_guard lk(mu_);
        if (s.setpoints_accepted != last) {
          last = s.setpoints_accepted;
          accepted = s.sim_time;
          seen_low = !(s.statusword & 0x0400);
        } else if (accepted) {
          if (!(s.statusword & 0x0400)) {
            seen_low = true;
          } else if (seen_low) {
            total_ += s.sim_time - *accepted;
            ++moves_;
            accepted.reset();
          }
        }
      }
      std::this_thread::sleep_for(100us);
    }
  }
  const sim::SimDriveRunner& runner_;
  std::mutex mu_;
  std::chrono::nanoseconds total_{0};
  int moves_ = 0;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

double S(std::chrono::nanoseconds d) { return std::chrono::duration<double>(d).count(); }

void BM_ScanSimRig(benchmark::State& state) {
  spdlog::set_level(spdlog::level::warn);
  const int w = static_cast<int>(state.range(0)), h = static_cast<int>(state.range(1));
  const bool rendered = state.range(2) != 0;  // the rendered rig (sim::SimCameraAdapter) instead of the test camera
  const fs::path base = fs::temp_directory_path() / ("ngarig-bench-scan-" + std::to_string(::getpid()));
  int run = 0;
  double drive = 0, settle = 0, home = 0, wall = 0, capture = 0, persist = 0;
  int views = 0;
  for (auto _ : state) {
    const std::string channel = "bench-scan-" + std::to_string(run);
    const fs::path out = base / std::to_string(run++);
    fs::create_directories(out);
    fw::VirtualBus master(channel), drive_bus(channel);
    sim::SimDriveRunner runner(drive_bus, sim::SimDriveOptions{});
    fw::SteadyClock clock;
    fw::CandumpLogger logger(out / "can.log");
    fw::LoggingCanBusOptions bo;
    bo.log_iface = "simcan0";
    fw::LoggingCanBus logged(master, logger, bo);
    fw::Turntable tt(logged, clock, fw::TurntableOptions{});
    acq::TurntableStage stage(tt, "sim drive");
    auto actual = [&runner] { return runner.Snapshot().shaft_deg; };
    std::unique_ptr<acq::Camera> camera_ptr;
    if (rendered) {
      static const auto scene = [] {
        const sim::RigConfig rig;  // 640 x 480, default quality
        return std::make_shared<const sim::Scene>(rig);
      }();
      camera_ptr = std::make_unique<sim::SimCameraAdapter>(scene, actual, clock);
    } else {
      acq::TestCameraOptions co;
      co.width_px = w;
      co.height_px = h;
      camera_ptr = std::make_unique<acq::TestCamera>(co, actual, clock);
    }
    acq::Camera& camera = *camera_ptr;
    acq::ScanEnvironment env;
    env.clock = &clock;
    env.sleep = [](std::chrono::nanoseconds d) { std::this_thread::sleep_for(d); };
    acq::ScanOptions o;
    o.out_dir = out;
    acq::ScanController controller(o, acq::RigDescription{"sim", "", "sim drive"}, stage, camera, env);
    DriveWatch watch(runner);
    const acq::ScanResult r = controller.Run();
    std::this_thread::sleep_for(5ms);  // let the watch see the last "target reached"
    const double d = S(watch.Total());
    if (watch.Moves() < 21) {
      state.SkipWithError("the drive watch missed moves");
      break;
    }
    state.SetIterationTime(S(r.elapsed));
    wall += S(r.elapsed);
    drive += d;
    settle += S(r.settle_time);
    home += S(r.home_time);
    capture += S(r.capture_time);
    persist += S(r.persist_time);
    views += r.views_captured;
    tt.Stop();
  }
  std::error_code ec;
  fs::remove_all(base, ec);
  const double n = static_cast<double>(std::max<int64_t>(1, state.iterations()));
  const double ref = drive + settle + home;
  state.counters["drive_s"] = drive / n;
  state.counters["settle_s"] = settle / n;
  state.counters["home_s"] = home / n;
  state.counters["wall_s"] = wall / n;
  state.counters["overhead_pct"] = ref > 0 ? 100.0 * (wall - ref) / ref : 0;
  state.counters["capture_ms"] = views ? 1e3 * capture / views : 0;
  state.counters["persist_ms"] = views ? 1e3 * persist / views : 0;
}
BENCHMARK(BM_ScanSimRig)
    ->Args({320, 240, 0})
    ->Args({1280, 720, 0})
    ->Args({640, 480, 1})
    ->ArgNames({"w", "h", "rendered"})
    ->Iterations(1)
    ->UseManualTime()
    ->Unit(benchmark::kSecond);

// The per-frame CPU cost inside capture_ms: the test camera's drawing, and the frame checks' measurements.
void BM_TestCameraRender(benchmark::State& state) {
  fw::ManualClock clock;
  acq::TestCameraOptions co;
  co.width_px = static_cast<int>(state.range(0));
  co.height_px = static_cast<int>(state.range(1));
  acq::TestCamera cam(co, nullptr, clock);
  double a = 0;
  for (auto _ : state) benchmark::DoNotOptimize(cam.Render(a += 18));
}
BENCHMARK(BM_TestCameraRender)->Args({320, 240})->Args({1280, 720})->Unit(benchmark::kMillisecond);

void BM_MeasureFrame(benchmark::State& state) {
  fw::ManualClock clock;
  acq::TestCameraOptions co;
  co.width_px = static_cast<int>(state.range(0));
  co.height_px = static_cast<int>(state.range(1));
  acq::TestCamera cam(co, nullptr, clock);
  const cv::Mat img = cam.Render(10);
  for (auto _ : state) benchmark::DoNotOptimize(acq::MeasureFrame(img));
}
BENCHMARK(BM_MeasureFrame)->Args({320, 240})->Args({1280, 720})->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
