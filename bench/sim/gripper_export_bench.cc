// The panel export (issue #8) on the virtual bus: frames, acks and time to send a panel to the
// simulated gripper controller. Run: build/release/bench/sim/ngarig_bench_gripper_export
//   BM_ExportSimulatedTime   one thread, ManualClock (100 us steps): CPU cost of both state machines
//                            and the simulated transfer time; args: axes, drop rate in %
//   BM_ExportRealTime        the controller on its own thread, fw::ExportPanel with a SteadyClock
//                            (what `ngarig export` does); args: axes, drop rate in % (both directions)
#include <benchmark/benchmark.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <random>
#include <thread>

#include "ngarig/firmware_iface/clock.h"
#include "ngarig/firmware_iface/gripper_export.h"
#include "ngarig/sim/sim_gripper.h"
#include "ngarig/firmware_iface/virtual_bus.h"

namespace {

using namespace std::chrono_literals;
using ngarig::fw::GripperPanel;

GripperPanel Panel(int n) {
  std::mt19937_64 rng(42);
  std::uniform_real_distribution<double> pos(-0.5, 0.5), unit01(0, 1);
  GripperPanel p;
  for (int i = 0; i < n; ++i) {
    ngarig::fw::AxisRecord r;
    r.rank = i + 1;
    for (auto& c : r.position_m) c = pos(rng);
    const double a = 6.283 * unit01(rng);
    r.axis = {std::cos(a), std::sin(a), 0};
    r.approach = {0, 0, -1};
    r.width_m = 0.08;
    r.score_m2 = 0.002;
    r.eigen_gap = 0.7;
    r.segment_length_m = 0.1;
    r.worst_contact_angle_deg = 3;
    r.passed = true;
    p.axes.push_back(r);
  }
  return p;
}

ngarig::fw::VirtualBusOptions Faults(double drop, uint64_t seed, const ngarig::fw::Clock* clock) {
  ngarig::fw::VirtualBusOptions o;
  o.faults.drop_rate = drop;
  o.faults.seed = seed;
  o.clock = clock;
  return o;
}

void BM_ExportSimulatedTime(benchmark::State& state) {
  spdlog::set_level(spdlog::level::warn);
  const GripperPanel panel = Panel(static_cast<int>(state.range(0)));
  const double drop = static_cast<double>(state.range(1)) / 100.0;
  double frames = 0, retx = 0, acks = 0, sim_ms = 0;
  uint64_t seed = 1;
  for (auto _ : state) {
    ngarig::fw::ManualClock clock;
    ngarig::fw::VirtualBus master("bench-gripper-sim", Faults(drop, seed++, &clock));
    ngarig::fw::VirtualBus gbus("bench-gripper-sim", Faults(drop, seed++, &clock));
    ngarig::sim::SimGripper g(gbus, clock);
    ngarig::fw::GripperExportOptions o;
    o.max_tries = 100;
    ngarig::fw::GripperExporter ex(master, clock, panel, o);
    while (!ex.done()) {
      ex.Step();
      g.Step();
      clock.Advance(100us);
    }
    frames += ex.stats().frames_sent;
    retx += ex.stats().retransmissions;
    acks += g.stats().acks_sent;
    sim_ms += std::chrono::duration<double, std::milli>(ex.stats().elapsed).count();
  }
  const double n = static_cast<double>(state.iterations());
  state.counters["frames"] = frames / n;
  state.counters["retransmitted"] = retx / n;
  state.counters["acks"] = acks / n;
  state.counters["simulated_ms"] = sim_ms / n;
}
BENCHMARK(BM_ExportSimulatedTime)->Args({6, 0})->Args({6, 10})->Args({100, 0})->Args({100, 10})->Unit(benchmark::kMicrosecond);

void BM_ExportRealTime(benchmark::State& state) {
  spdlog::set_level(spdlog::level::warn);
  const GripperPanel panel = Panel(static_cast<int>(state.range(0)));
  const double drop = static_cast<double>(state.range(1)) / 100.0;
  ngarig::fw::SteadyClock clock;
  double frames = 0, retx = 0, acks = 0;
  uint64_t seed = 1000;
  for (auto _ : state) {
    ngarig::fw::VirtualBus master("bench-gripper-rt", Faults(drop, seed++, nullptr));
    ngarig::fw::VirtualBus gbus("bench-gripper-rt", Faults(drop, seed++, nullptr));
    std::atomic<bool> stop{false};
    int gripper_acks = 0;
    std::thread controller([&] {
      ngarig::sim::SimGripper g(gbus, clock);
      while (!stop) {
        auto wait = std::chrono::nanoseconds(1ms);
        if (auto due = g.NextDeadline()) wait = std::clamp(*due - clock.Now(), std::chrono::nanoseconds{0}, wait);
        if (auto f = gbus.Receive(wait)) g.OnFrame(*f);
        g.Poll();
      }
      gripper_acks = g.stats().acks_sent;
    });
    ngarig::fw::GripperExportOptions o;
    o.max_tries = 100;
    const auto s = ngarig::fw::ExportPanel(master, clock, panel, o);
    state.PauseTiming();
    stop = true;
    controller.join();
    state.ResumeTiming();
    frames += s.frames_sent;
    retx += s.retransmissions;
    acks += gripper_acks;
  }
  const double n = static_cast<double>(state.iterations());
  state.counters["frames"] = frames / n;
  state.counters["retransmitted"] = retx / n;
  state.counters["acks"] = acks / n;
}
BENCHMARK(BM_ExportRealTime)->Args({6, 0})->Args({6, 10})->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
