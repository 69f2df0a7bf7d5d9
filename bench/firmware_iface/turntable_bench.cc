// CANopen master / turntable benchmarks against the simulated drive on the virtual bus.
//   BM_SdoRoundTripPumped     one expedited SDO read of 0x6041, master and sim drive pumped in one
//                             thread (ManualClock, sim SDO latency 0): the CPU cost of the stack
//   BM_SdoRoundTripRealTime   the same with the sim drive on its own thread (SimDriveRunner, real
//                             time, SDO latency 0): adds the thread hand-offs of the virtual bus
//   BM_TurntableStepOverhead  one scan step (MoveToDeg(k x 18) + WaitSettled) in real time
//                             (SteadyClock, default idle) against the sim drive on its thread.
//                             The iteration time is the controller's OVERHEAD: step wall time minus
//                             the drive's own motion + settle time (from the drive accepting the
//                             set-point to it raising "target reached", read from the sim's ground
//                             truth by a monitor thread). Counters: step_ms, drive_ms.
//   ...Vcan variants           the real-time benchmarks with master and sim drive each on its own
//                             SocketCanBus on a vcan (NGARIG_VCAN_IFACE, default vcan0); they
//                             report an error (not a figure) where there is no vcan, and run in
//                             the vcan VM: NGARIG_VCAN_VM_CMD='<bench>' tests/vcan/run-vcan-suite <build> --vm
// Run: build/release/bench/firmware_iface/ngarig_bench_turntable
#include <benchmark/benchmark.h>
#include <spdlog/spdlog.h>

#include <atomic>
#include <chrono>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include <cstdlib>

#include "ngarig/firmware_iface/clock.h"
#include "ngarig/firmware_iface/error.h"
#include "ngarig/firmware_iface/socketcan_bus.h"
#include "ngarig/firmware_iface/sdo_client.h"
#include "ngarig/firmware_iface/turntable.h"
#include "ngarig/sim/sim_drive.h"
#include "ngarig/firmware_iface/virtual_bus.h"

namespace {

using namespace std::chrono_literals;
namespace fw = ngarig::fw;
namespace sim = ngarig::sim;

// A master bus and a drive bus that hear each other: two endpoints of one virtual bus, or two
// SocketCAN sockets on the same vcan. Null (with the reason) when the transport is missing.
struct BusPair {
  std::unique_ptr<fw::CanBus> master, drive;
  std::string missing;
};
BusPair MakeBusPair(bool vcan, const std::string& name) {
  BusPair p;
  if (!vcan) {
    p.master = std::make_unique<fw::VirtualBus>(name);
    p.drive = std::make_unique<fw::VirtualBus>(name);
    return p;
  }
  const char* env = std::getenv("NGARIG_VCAN_IFACE");
  fw::SocketCanOptions o;
  o.interface = env && *env ? env : "vcan0";
  try {
    p.master = std::make_unique<fw::SocketCanBus>(o);
    p.drive = std::make_unique<fw::SocketCanBus>(o);
  } catch (const fw::CanInitError& e) {
    p = {};
    p.missing = std::string("no vcan here (run it in the vcan VM): ") + e.what();
  }
  return p;
}

sim::SimDriveOptions FastSdo() {
  sim::SimDriveOptions o;
  o.sdo_latency = std::chrono::microseconds(0);
  return o;
}

void BM_SdoRoundTripPumped(benchmark::State& state) {
  spdlog::set_level(spdlog::level::warn);
  fw::ManualClock clock;
  fw::VirtualBus master("bench-sdo-pumped"), drive_bus("bench-sdo-pumped");
  sim::SimDrive drive(drive_bus, clock, FastSdo());
  drive.PowerOn();
  drive.Poll();
  fw::SdoClient sdo(1, [&](const fw::CanFrame& f) { master.Send(f); });
  while (master.Receive(0ns)) {
  }
  for (auto _ : state) {
    bool done = false;
    sdo.Upload(0x6041, 0, [&](const fw::SdoResult& r) {
      done = true;
      if (!r.ok()) state.SkipWithError("SDO failed");
    });
    while (!done) {
      sdo.Step(clock.Now());
      clock.Advance(1us);
      drive.Poll();
      while (auto f = master.Receive(0ns)) sdo.OnFrame(*f);
    }
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_SdoRoundTripPumped);

void SdoRoundTripRealTime(benchmark::State& state, bool vcan) {
  spdlog::set_level(spdlog::level::warn);
  BusPair buses = MakeBusPair(vcan, "bench-sdo-rt");
  if (!buses.master) {
    state.SkipWithError(buses.missing.c_str());
    return;
  }
  fw::CanBus& master = *buses.master;
  fw::CanBus& drive_bus = *buses.drive;
  sim::SimDriveRunner runner(drive_bus, FastSdo());
  fw::SteadyClock clock;
  fw::SdoClient sdo(1, [&](const fw::CanFrame& f) { master.Send(f); });
  std::this_thread::sleep_for(20ms);
  while (master.Receive(0ns)) {
  }
  for (auto _ : state) {
    bool done = false;
    sdo.Upload(0x6041, 0, [&](const fw::SdoResult& r) {
      done = true;
      if (!r.ok()) state.SkipWithError("SDO failed");
    });
    sdo.Step(clock.Now());
    while (!done) {
      if (auto f = master.Receive(2ms)) sdo.OnFrame(*f);
      sdo.Step(clock.Now());
    }
  }
  state.SetItemsProcessed(state.iterations());
}
void BM_SdoRoundTripRealTime(benchmark::State& state) { SdoRoundTripRealTime(state, false); }
void BM_SdoRoundTripRealTimeVcan(benchmark::State& state) { SdoRoundTripRealTime(state, true); }
BENCHMARK(BM_SdoRoundTripRealTime)->UseRealTime();
BENCHMARK(BM_SdoRoundTripRealTimeVcan)->UseRealTime();

// Watches the sim drive's ground truth: when it accepted the last set-point and when it then
// raised "target reached" (bit 10), in the drive's own (steady) time.
class DriveWatch {
 public:
  explicit DriveWatch(const sim::SimDriveRunner& r) : runner_(r), thread_([this] { Loop(); }) {}
  ~DriveWatch() {
    stop_ = true;
    thread_.join();
  }
  // Drive time of the last set-point (accept -> target reached), once it is known.
  std::optional<std::chrono::nanoseconds> DriveTime(uint32_t setpoint) {
    std::lock_guard lk(mu_);
    if (accepted_n_ != setpoint || !reached_) return std::nullopt;
    return *reached_ - accepted_at_;
  }

 private:
  void Loop() {
    uint32_t last = 0;
    while (!stop_) {
      const auto s = runner_.Snapshot();
      {
        std::lock_guard lk(mu_);
        if (s.setpoints_accepted != last) {
          last = s.setpoints_accepted;
          accepted_n_ = last;
          accepted_at_ = s.sim_time;
          reached_.reset();
          seen_low_ = false;
        } else if (accepted_n_ != 0 && !reached_) {
          // Bit 10 drops when the set-point is accepted; its next rise is this move's.
          if (!(s.statusword & 0x0400))
            seen_low_ = true;
          else if (seen_low_)
            reached_ = s.sim_time;
        }
      }
      std::this_thread::sleep_for(100us);
    }
  }
  const sim::SimDriveRunner& runner_;
  std::mutex mu_;
  uint32_t accepted_n_ = 0;
  std::chrono::nanoseconds accepted_at_{0};
  std::optional<std::chrono::nanoseconds> reached_;
  bool seen_low_ = false;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

void TurntableStepOverhead(benchmark::State& state, bool vcan) {
  spdlog::set_level(spdlog::level::warn);
  BusPair buses = MakeBusPair(vcan, "bench-tt");
  if (!buses.master) {
    state.SkipWithError(buses.missing.c_str());
    return;
  }
  fw::CanBus& master = *buses.master;
  fw::CanBus& drive_bus = *buses.drive;
  sim::SimDriveRunner runner(drive_bus, sim::SimDriveOptions{});
  fw::SteadyClock clock;
  fw::TurntableOptions o;
  o.use_pdo = state.range(0) != 0;
  fw::Turntable tt(master, clock, o);
  tt.Connect();
  tt.Home();
  DriveWatch watch(runner);
  int k = 0;
  double step_ms = 0, drive_ms = 0, worst_ms = 0;
  for (auto _ : state) {
    ++k;
    const uint32_t setpoint = runner.Snapshot().setpoints_accepted + 1;
    const auto t0 = clock.Now();
    tt.MoveToDegAndWait(18.0 * k);
    const auto t1 = clock.Now();
    std::optional<std::chrono::nanoseconds> d;
    for (int i = 0; i < 100 && !(d = watch.DriveTime(setpoint)); ++i) std::this_thread::sleep_for(1ms);
    if (!d) {
      state.SkipWithError("drive time not observed");
      break;
    }
    const double overhead = std::chrono::duration<double>(t1 - t0 - *d).count();
    state.SetIterationTime(overhead);
    step_ms += std::chrono::duration<double, std::milli>(t1 - t0).count();
    drive_ms += std::chrono::duration<double, std::milli>(*d).count();
    worst_ms = std::max(worst_ms, overhead * 1e3);
  }
  tt.Stop();
  if (k > 0) {
    state.counters["step_ms"] = step_ms / k;
    state.counters["drive_ms"] = drive_ms / k;
    state.counters["worst_overhead_ms"] = worst_ms;
  }
}
// Arg 1: PDO mode; arg 0: SDO-only mode (status polled every 5 ms).
void BM_TurntableStepOverhead(benchmark::State& state) { TurntableStepOverhead(state, false); }
void BM_TurntableStepOverheadVcan(benchmark::State& state) { TurntableStepOverhead(state, true); }
BENCHMARK(BM_TurntableStepOverhead)->Arg(1)->Arg(0)->UseManualTime()->Iterations(20)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_TurntableStepOverheadVcan)->Arg(1)->Arg(0)->UseManualTime()->Iterations(20)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
