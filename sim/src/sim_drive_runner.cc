// SimDriveRunner: a SimDrive in its own thread, in real time.
#include <spdlog/spdlog.h>

#include "ngarig/sim/sim_drive.h"

namespace ngarig::sim {

SimDriveRunner::SimDriveRunner(fw::CanBus& bus, SimDriveOptions options) : bus_(bus) {
  if (options.held_up_after.count() == 0) options.held_up_after = kRunnerHeldUpAfter;
  drive_ = std::make_unique<SimDrive>(bus_, steady_, std::move(options));
  Start();
}

SimDriveRunner::SimDriveRunner(fw::CanBus& bus, const fw::Clock& clock, SimDriveOptions options) : bus_(bus) {
  drive_ = std::make_unique<SimDrive>(bus_, clock, std::move(options));
  Start();
}

SimDriveRunner::~SimDriveRunner() { Stop(); }

void SimDriveRunner::Start() {
  if (running_.load()) return;
  if (thread_.joinable()) thread_.join();
  stop_ = false;
  running_ = true;
  {
    std::lock_guard lk(mu_);
    drive_->PowerOn();  // the boot-up message goes out before Start() returns
  }
  thread_ = std::thread([this] { Loop(); });
}

void SimDriveRunner::Stop() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  running_ = false;
}

void SimDriveRunner::Loop() {
  using namespace std::chrono_literals;
  while (!stop_.load()) {
    try {
      std::optional<fw::CanFrame> f = bus_.Receive(1ms);
      std::lock_guard lk(mu_);
      drive_->Poll(f);
    } catch (const std::exception& e) {
      const uint64_t n = ++bus_errors_;
      {
        std::lock_guard lk(mu_);
        last_bus_error_ = e.what();
      }
      if (n == 1 || n % 1000 == 0) spdlog::warn("sim drive: bus error #{}: {} (the drive keeps running)", n, e.what());
      std::this_thread::sleep_for(1ms);  // do not spin on a dead bus
    }
  }
  running_ = false;
}

SimDriveSnapshot SimDriveRunner::Snapshot() const {
  std::lock_guard lk(mu_);
  return drive_->Snapshot();
}

void SimDriveRunner::Inspect(const std::function<void(const SimDrive&)>& f) const {
  std::lock_guard lk(mu_);
  f(*drive_);
}

std::string SimDriveRunner::last_bus_error() const {
  std::lock_guard lk(mu_);
  return last_bus_error_;
}

}  // namespace ngarig::sim
