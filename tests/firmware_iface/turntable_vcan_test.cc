// The turntable contract (turntable_contract.h) over a real SocketCAN interface: the turntable
// in this process (SocketCanBus, SteadyClock, default idle) and the simulated drive as a separate
// process, `ngarig sim drive --can IFACE --faults FILE`. No ground truth crosses the process
// boundary, so the checks that need it are skipped; faults go to the process as SimDriveFaults
// JSON. Label vcan: run by tests/vcan/run-vcan-suite (natively or in its VM). The interface is
// NGARIG_VCAN_IFACE (default vcan0); without it every test is skipped loudly.
#include <gtest/gtest.h>
#include <net/if.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <atomic>
#include <mutex>
#include <thread>

#include "ngarig/firmware_iface/sdo_client.h"
#include "ngarig/firmware_iface/socketcan_bus.h"
#include "ngarig/test/child_process.h"
#include "ngarig/test/support.h"
#include "sim_faults_for.h"
#include "turntable_contract.h"

extern char** environ;

namespace ngarig::test {
namespace {

using namespace std::chrono_literals;

class ProcessRig final : public TurntableRig {
 public:
  explicit ProcessRig(DriveFault f, const std::string& profile) {
    std::vector<std::string> args = {NGARIG_BIN, "--log-level", "warn", "sim",     "drive",
                                     "--can",    VcanIface(),   "--node",    "1", "--profile", profile};
    const auto faults = SimFaultsFor(f, 3000ms);
    if (faults.Any()) {
      const auto path = dir_ / "faults.json";
      std::ofstream(path) << faults.ToJson();
      args.push_back("--faults");
      args.push_back(path.string());
    }
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    if (posix_spawn(&pid_, argv[0], nullptr, nullptr, argv.data(), environ) != 0) {
      pid_ = -1;
      throw std::runtime_error("cannot start " + args[0]);
    }
    fw::SocketCanOptions o;
    o.interface = VcanIface();
    bus_ = std::make_unique<fw::SocketCanBus>(o);
    // The process may take seconds to start (a large binary, maybe under emulation): wait for
    // its first heartbeat before the turntable's own (5 s) boot timeout starts counting.
    const auto deadline = std::chrono::steady_clock::now() + 60s;
    for (;;) {
      if (auto frame = bus_->Receive(100ms); frame && frame->id == 0x701) break;
      int status = 0;
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        throw std::runtime_error("ngarig sim drive exited early (status " + std::to_string(status) + ")");
      }
      if (std::chrono::steady_clock::now() > deadline)
        throw std::runtime_error("ngarig sim drive sent no heartbeat within 60 s of starting");
    }
    // The listener: every frame on the bus (the master's and the drive's), kernel-timestamped.
    fw::SocketCanOptions lo;
    lo.interface = VcanIface();
    lo.error_mask = 0x1FFFFFFF;
    sniffer_ = std::make_unique<fw::SocketCanBus>(lo);
    fw::SocketCanOptions io = lo;
    io.allow_error_frame_send = true;  // a vcan: the rig injects the controller's bus-off this way
    injector_ = std::make_unique<fw::SocketCanBus>(io);
    listen_ = std::thread([this] {
      while (!stop_.load()) {
        try {
          if (auto fr = sniffer_->Receive(10ms)) {
            std::lock_guard lk(mu_);
            wire_.push_back({clock_.Now(), *fr});
          }
        } catch (const std::exception&) {
          std::this_thread::sleep_for(1ms);
        }
      }
    });
  }
  ~ProcessRig() override {
    if (bus_off_thread_.joinable()) bus_off_thread_.join();
    if (bus_off_forever_) Inject(fw::CanErrorMask::kRestarted);
    stop_ = true;
    if (listen_.joinable()) listen_.join();
    bus_.reset();
    if (pid_ > 0) {
      kill(pid_, SIGTERM);
      for (int i = 0; i < 200; ++i) {
        if (waitpid(pid_, nullptr, WNOHANG) == pid_) return;
        std::this_thread::sleep_for(10ms);
      }
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
  }
  fw::CanBus& bus() override { return *bus_; }
  const fw::Clock& clock() override { return clock_; }
  std::function<void()> idle() override { return {}; }  // the Turntable's default: real time
  void Advance(std::chrono::milliseconds d) override { std::this_thread::sleep_for(d); }
  std::vector<WireFrame> Wire() override {
    std::this_thread::sleep_for(20ms);  // what is in flight
    std::lock_guard lk(mu_);
    return wire_;
  }
  bool InjectBusOff(std::optional<std::chrono::milliseconds> d) override {
    Inject(fw::CanErrorMask::kBusOff);
    if (!d) {
      bus_off_forever_ = true;
      return true;
    }
    bus_off_thread_ = std::thread([this, d] {
      std::this_thread::sleep_for(*d);
      Inject(fw::CanErrorMask::kRestarted);
    });
    return true;
  }
  // An SDO read of 0x6041 by the rig's own client (nullopt when the drive does not answer).
  std::optional<uint16_t> DriveStatusword() override {
    fw::SocketCanOptions o;
    o.interface = VcanIface();
    fw::SocketCanBus b(o);
    std::optional<fw::SdoResult> res;
    fw::SdoOptions so;
    so.timeout = 500ms;
    so.retries = 0;
    fw::SdoClient c(1, [&](const fw::CanFrame& f) { b.Send(f); }, so);
    c.Upload(0x6041, 0, [&](const fw::SdoResult& r) { res = r; });
    const auto end = std::chrono::steady_clock::now() + 2s;
    while (!res && std::chrono::steady_clock::now() < end) {
      if (auto f = b.Receive(1ms)) c.OnFrame(*f);
      c.Step(clock_.Now());
    }
    if (!res || !res->ok()) return std::nullopt;
    auto v = fw::SdoValueU32(res->data, 2);
    return v ? std::optional<uint16_t>(static_cast<uint16_t>(*v)) : std::nullopt;
  }

 private:
  void Inject(uint32_t err) {
    fw::CanFrame e;
    e.error = true;
    e.id = err;
    e.dlc = 8;
    injector_->Send(e);
  }
  TempDir dir_{"ngarig-vcan-turntable"};
  pid_t pid_ = -1;
  fw::SteadyClock clock_;
  std::unique_ptr<fw::SocketCanBus> bus_, sniffer_, injector_;
  std::thread listen_, bus_off_thread_;
  std::atomic<bool> stop_{false};
  bool bus_off_forever_ = false;
  std::mutex mu_;
  std::vector<WireFrame> wire_;
};

TurntableBackend ProcessBackend() {
  TurntableBackend b;
  b.name = "SimDriveProcessOnVcan";
  b.unavailable = []() -> std::string {
    if (if_nametoindex(VcanIface().c_str()) == 0)
      return "no interface " + VcanIface() + " (run tests/vcan/run-vcan-suite, which makes one)";
    if (access(NGARIG_BIN, X_OK) != 0) return std::string("no ngarig binary at ") + NGARIG_BIN;
    return {};
  };
  b.make = [](DriveFault f, const std::string& profile) -> std::unique_ptr<TurntableRig> {
    return std::make_unique<ProcessRig>(f, profile);
  };
  // Real time, maybe under software emulation: looser heartbeat and SDO timing.
  b.options.heartbeat_consumer_factor = 3;
  b.options.sdo_timeout = 1000ms;
  // The drive supervises this process's heartbeat: under emulation a thread may wake late.
  b.options.master_heartbeat_period = std::chrono::milliseconds(100);  // the VM: as before the 50 ms default
  b.options.drive_consumer_factor = 3;
  return b;
}

INSTANTIATE_TEST_SUITE_P(Vcan, TurntableContract, ::testing::Values(ProcessBackend()), TurntableBackendName);

}  // namespace
}  // namespace ngarig::test
