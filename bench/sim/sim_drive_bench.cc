// How fast the simulated drive runs compared with real time (it must be far faster for the
// in-process --sim rig and for tests). Run: build/release/bench/sim/ngarig_bench_sim_drive
#include <benchmark/benchmark.h>

#include <string>

#include "ngarig/firmware_iface/clock.h"
#include "ngarig/sim/sim_drive.h"
#include "ngarig/firmware_iface/virtual_bus.h"

namespace {

using namespace std::chrono_literals;
using ngarig::fw::CanFrame;

void Send(ngarig::fw::VirtualBus& bus, ngarig::sim::SimDrive& drive, uint32_t id, std::vector<uint8_t> d) {
  bus.Send(CanFrame::Make(id, d));
  drive.Poll();
}

// One simulated second of a long profile-position move, polled every 1 ms (the runner's rate),
// with the master draining the TPDOs and heartbeats. Reports simulated seconds per wall second.
void BM_SimDriveMovingSecond(benchmark::State& state) {
  ngarig::fw::ManualClock clock;
  ngarig::fw::VirtualBus drive_bus("bench-sim-drive"), master("bench-sim-drive");
  ngarig::sim::SimDriveOptions o;
  o.max_velocity_counts_s = 2e9;
  o.profile_velocity_counts_s = 51200;
  ngarig::sim::SimDrive drive(drive_bus, clock, o);
  drive.PowerOn();
  Send(master, drive, 0x000, {0x01, 0x01});
  Send(master, drive, 0x601, {0x2F, 0x60, 0x60, 0x00, 0x01, 0, 0, 0});
  for (uint16_t cw : {0x06, 0x07, 0x0F, 0x1F, 0x0F})
    Send(master, drive, 0x201, {static_cast<uint8_t>(cw), 0, 0xFF, 0xFF, 0xFF, 0x7F});  // target 2^31-1
  int64_t frames = 0;
  for (auto _ : state) {
    for (int i = 0; i < 1000; ++i) {
      clock.Advance(1ms);
      drive.Poll();
      while (master.Receive(0ns)) ++frames;
    }
  }
  state.counters["sim_s_per_wall_s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["frames"] = static_cast<double>(frames);
}
BENCHMARK(BM_SimDriveMovingSecond)->Unit(benchmark::kMillisecond);

// One SDO expedited upload round trip (request, drive poll, response) with zero latency.
void BM_SimDriveSdoUpload(benchmark::State& state) {
  ngarig::fw::ManualClock clock;
  ngarig::fw::VirtualBus drive_bus("bench-sim-sdo"), master("bench-sim-sdo");
  ngarig::sim::SimDriveOptions o;
  o.sdo_latency = 0us;
  ngarig::sim::SimDrive drive(drive_bus, clock, o);
  drive.PowerOn();
  while (master.Receive(0ns)) {
  }
  const uint8_t req[] = {0x40, 0x41, 0x60, 0x00, 0, 0, 0, 0};
  for (auto _ : state) {
    master.Send(CanFrame::Make(0x601, req));
    drive.Poll();
    auto r = master.Receive(0ns);
    benchmark::DoNotOptimize(r);
  }
}
BENCHMARK(BM_SimDriveSdoUpload);

}  // namespace

BENCHMARK_MAIN();
