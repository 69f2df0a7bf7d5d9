#pragma once
// Appliance mode (`ngarig serve`): waits for the panel button's PanelStart frame on the CAN bus,
// runs the pipeline, and reports RigStatus frames (idle / busy with the stage and progress / done
// with the axis count / error with the exit code) — frame layouts in firmware_iface/gripper.dbc.
// It survives a failed run (the next press starts a new one) and stops cleanly on request.
//
// The loop is a non-blocking state machine over a CanBus and an injectable Clock: Poll() reads the
// frames that are there, sends the status that is due, and returns. The pipeline runs on its own
// thread (a RunFn), so status frames keep flowing while it works; an Abort press during a run
// calls the AbortFn (the CLI raises SIGINT in its own process, which stops the motor and leaves
// the session resumable).
#include <atomic>
#include <chrono>
#include <functional>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "ngarig/firmware_iface/can_bus.h"
#include "ngarig/firmware_iface/clock.h"
#include "ngarig/firmware_iface/gripper_export.h"

namespace ngarig::app {

struct ApplianceOptions {
  int node = 1;  // the panel's node in the gripper id block, 1..fw::kMaxNode
  // RigStatus is sent on every change and at least this often. Default 500 ms.
  std::chrono::milliseconds status_period{500};
  void Check() const;  // throws InputError naming the field
};

// What one run reports back: its exit code (0 ok) and the axes it found.
struct RunOutcome {
  int exit_code = 0;
  int axes = 0;
};
// Progress from inside a run: the stage and 0..100 %.
using ProgressFn = std::function<void(fw::gripper::RigStage stage, int percent)>;
// Runs the pipeline once (the `run_index`-th press); never throws (exceptions become exit 1).
using RunFn = std::function<RunOutcome(int run_index, const ProgressFn& progress)>;

class Appliance {
 public:
  Appliance(fw::CanBus& bus, const fw::Clock& clock, RunFn run, std::function<void()> abort,
            ApplianceOptions options = {});
  ~Appliance();  // joins a run in progress
  Appliance(const Appliance&) = delete;
  Appliance& operator=(const Appliance&) = delete;

  // Reads every frame waiting on the bus (Receive with timeout 0), starts a run on a new Start
  // press when idle, forwards Abort, and sends the status that is due. Never blocks.
  void Poll();
  bool busy() const { return busy_.load(); }
  int runs_started() const { return runs_; }
  int runs_failed() const { return failed_; }
  fw::gripper::RigStatus status() const;
  // Waits for the run in progress to end (the CLI's shutdown path).
  void Join();

 private:
  void Send(std::chrono::nanoseconds now);
  void Set(const fw::gripper::RigStatus& s);

  fw::CanBus& bus_;
  const fw::Clock& clock_;
  RunFn run_;
  std::function<void()> abort_;
  ApplianceOptions options_;
  mutable std::mutex mu_;
  fw::gripper::RigStatus status_;  // guarded by mu_
  bool dirty_ = true;              // guarded by mu_
  std::optional<std::chrono::nanoseconds> last_sent_;
  std::optional<uint8_t> last_press_;
  std::atomic<bool> busy_{false};
  std::thread worker_;
  int runs_ = 0;
  std::atomic<int> failed_{0};
  uint8_t counter_ = 0;
};

}  // namespace ngarig::app
