// CAN transport benchmarks.
//   BM_VirtualBusRoundTrip        send on one VirtualBus endpoint, receive on another (same thread)
//   BM_VirtualBusPingPong         request/response through an echo thread (two hand-offs)
//   BM_VirtualBusLoggedRoundTrip  the round trip through LoggingCanBus on both ends, to a log file
//   BM_SocketCanRoundTrip         the same on a vcan (NGARIG_VCAN_IFACE, default vcan0) through
//                                 SocketCanBus; skipped where the interface (or AF_CAN) is missing
#include <benchmark/benchmark.h>

#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>
#include <thread>
#include <unistd.h>

#include "ngarig/firmware_iface/candump_log.h"
#include "ngarig/firmware_iface/error.h"
#include "ngarig/firmware_iface/socketcan_bus.h"
#include "ngarig/firmware_iface/virtual_bus.h"

namespace {

using namespace std::chrono_literals;
using ngarig::fw::CanFrame;

CanFrame Sdo() {
  const uint8_t d[] = {0x40, 0x41, 0x60, 0x00, 0, 0, 0, 0};
  return CanFrame::Make(0x602, d);
}

void RoundTrip(benchmark::State& state, ngarig::fw::CanBus& a, ngarig::fw::CanBus& b) {
  const CanFrame f = Sdo();
  for (auto _ : state) {
    a.Send(f);
    auto r = b.Receive(1s);
    if (!r) {
      state.SkipWithError("frame lost");
      break;
    }
    benchmark::DoNotOptimize(r);
  }
  state.SetItemsProcessed(state.iterations());
}

void BM_VirtualBusRoundTrip(benchmark::State& state) {
  ngarig::fw::VirtualBus a("bench-rt"), b("bench-rt");
  RoundTrip(state, a, b);
}
BENCHMARK(BM_VirtualBusRoundTrip);

void BM_VirtualBusPingPong(benchmark::State& state) {
  ngarig::fw::VirtualBus a("bench-pp"), b("bench-pp");
  std::atomic<bool> stop{false};
  std::thread echo([&] {
    while (!stop) {
      if (auto f = b.Receive(10ms)) {
        f->id = 0x582;
        b.Send(*f);
      }
    }
  });
  const CanFrame f = Sdo();
  for (auto _ : state) {
    a.Send(f);
    auto r = a.Receive(1s);
    if (!r) {
      state.SkipWithError("no echo");
      break;
    }
    benchmark::DoNotOptimize(r);
  }
  stop = true;
  echo.join();
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_VirtualBusPingPong)->UseRealTime();

void BM_VirtualBusLoggedRoundTrip(benchmark::State& state) {
  const auto path = std::filesystem::temp_directory_path() / ("ngarig-bench-" + std::to_string(::getpid()) + ".log");
  {
    ngarig::fw::VirtualBus a("bench-log"), b("bench-log");
    ngarig::fw::CandumpLogger logger(path);
    ngarig::fw::LoggingCanBusOptions o;
    o.log_iface = "vcan0";
    ngarig::fw::LoggingCanBus la(a, logger, o), lb(b, logger, o);
    RoundTrip(state, la, lb);
  }
  std::filesystem::remove(path);
}
BENCHMARK(BM_VirtualBusLoggedRoundTrip);

void BM_SocketCanRoundTrip(benchmark::State& state) {
  const char* env = std::getenv("NGARIG_VCAN_IFACE");
  ngarig::fw::SocketCanOptions o;
  o.interface = env && *env ? env : "vcan0";
  std::unique_ptr<ngarig::fw::SocketCanBus> a, b;
  try {
    a = std::make_unique<ngarig::fw::SocketCanBus>(o);
    b = std::make_unique<ngarig::fw::SocketCanBus>(o);
  } catch (const ngarig::fw::CanInitError& e) {
    state.SkipWithError((std::string("no vcan here (runs in the vcan VM): ") + e.what()).c_str());
    for (auto _ : state) {
    }
    return;
  }
  RoundTrip(state, *a, *b);
}
BENCHMARK(BM_SocketCanRoundTrip);

}  // namespace

BENCHMARK_MAIN();
