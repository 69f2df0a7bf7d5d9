#pragma once
// The scan: check options and devices -> home (or take the current position as 0) -> for each view: move
// to k x step (absolute), wait for target reached + extra settle, flush stale frames, capture, check,
// persist atomically, report -> back to 0. An optional background pass (the empty turntable) comes first.
// Any error or a cancel request stops the drive at once (quick stop), marks the session incomplete with
// the reason, and rethrows; Resume() continues after the last good view, re-homing only when the drive
// lost its position.
#include <chrono>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>

#include "ngarig/acquisition/camera.h"
#include "ngarig/acquisition/file_system.h"
#include "ngarig/acquisition/rotary_stage.h"
#include "ngarig/acquisition/scan_options.h"
#include "ngarig/acquisition/session.h"
#include "ngarig/firmware_iface/clock.h"

namespace ngarig::acq {

// One view done (or skipped on resume because it was already good).
struct ScanProgress {
  Pass pass = Pass::kObject;
  int index = 0;
  int steps = 0;
  double commanded_deg = 0;
  double reported_deg = 0;
  int attempts = 1;
  std::chrono::nanoseconds view_time{0};  // move command to frame persisted
  std::chrono::nanoseconds elapsed{0};    // since the scan (or the resume) started
};

struct ScanHooks {
  std::function<void(const ScanProgress&)> on_view;       // after each persisted view
  // Between the background and the object pass (the turntable is back at 0): place the object. Called
  // with the session folder; it blocks until the object is in place. Unset: log and continue.
  std::function<void(const std::filesystem::path&)> between_passes;
  // Polled between steps and during waits; a reason ("interrupted by SIGINT") cancels the scan.
  std::function<std::optional<std::string>()> cancel_requested;
  // Called with cancel_requested and once more before the session is marked complete: throws a
  // StorageError when something the scan keeps beside the session (its CAN log) can no longer be
  // written, so the scan stops as on a failed frame write (motor stopped, session resumable).
  std::function<void()> check_storage;
  // Wall-clock time for the records (ISO 8601 UTC); unset: the system clock.
  std::function<std::string()> utc_now;
};

struct ScanEnvironment {
  const fw::Clock* clock = nullptr;  // required; SteadyClock at the edge, ManualClock in tests
  Sleeper sleep;                     // required; real sleep, or ManualClock::Advance in tests
  FileSystem* fs = nullptr;          // unset: DefaultFileSystem()
  std::string producer = "ngarig";   // written to session.json
};

// Where the rig is, for session.json's "rig" block.
struct RigDescription {
  std::string kind = "sim";   // "sim", "can", "recorded"
  std::string can_iface;
  std::string drive;
};

struct ScanResult {
  std::filesystem::path session_dir;
  int views_captured = 0;      // in this run (both passes)
  int views_skipped = 0;       // already good before a resume
  bool resumed = false;
  bool homed = false;
  std::chrono::nanoseconds elapsed{0};      // whole run, on the clock
  std::chrono::nanoseconds home_time{0};    // homing
  std::chrono::nanoseconds move_time{0};    // from move command to target reached, summed (views and returns)
  std::chrono::nanoseconds settle_time{0};  // extra settle, summed
  std::chrono::nanoseconds capture_time{0}; // flush + capture + checks, summed
  std::chrono::nanoseconds persist_time{0}; // encode + write, summed
};

class ScanController {
 public:
  ScanController(ScanOptions options, RigDescription rig, RotaryStage& stage, Camera& camera, ScanEnvironment env,
                 ScanHooks hooks = {});

  // A new session in options.out_dir (which must not exist or be empty).
  ScanResult Run();
  // Continues the session in options.out_dir after its last good view. The geometry (steps, step_deg,
  // background pass, homing) comes from the session; the other options from `options`.
  ScanResult Resume();

 private:
  ScanResult Execute(Session session, bool resumed, const std::function<void(Session&, ScanResult&)>& prepare);
  void CaptureView(Session& session, Pass pass, int k, FrameChecker& checker, ScanResult& result,
                   class ViewWriter& writer);
  void MoveAndSettle(double target_rel_deg, const std::string& what, ScanResult* result,
                     std::chrono::nanoseconds* t_reached, std::chrono::nanoseconds* t_settled);
  void CheckCancel() const;
  void SleepFor(std::chrono::nanoseconds d) const;
  void Persist(const Session& session);
  void OpenDevices();  // camera, then drive; on failure the drive is stopped and the camera closed
  std::string UtcNow() const;

  ScanOptions options_;
  RigDescription rig_;
  RotaryStage& stage_;
  Camera& camera_;
  ScanEnvironment env_;
  ScanHooks hooks_;
  FileSystem* fs_;
  double zero_deg_ = 0;
  int run_ = 0;
  std::chrono::nanoseconds started_{0};
};

// Installs SIGINT and SIGTERM handlers for its lifetime that record the signal (async-signal-safe), and
// restores the previous handlers on destruction. Poll() gives the cancel reason for ScanHooks.
class SignalCancellation {
 public:
  SignalCancellation();
  ~SignalCancellation();
  SignalCancellation(const SignalCancellation&) = delete;
  SignalCancellation& operator=(const SignalCancellation&) = delete;
  // "interrupted by SIGINT" / "terminated by SIGTERM" once a signal arrived.
  std::optional<std::string> Poll() const;
  int signal() const;  // the signal number, 0 when none
};

// Exit code the CLI uses for a scan error (docs/cli.md): 2 bad input, 3 hardware, 1 everything else.
int ExitCodeFor(const std::exception& e);

}  // namespace ngarig::acq
