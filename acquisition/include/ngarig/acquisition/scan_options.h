#pragma once
// Options of a turntable scan. Defaults are the paper's: 20 views, 18° apart.
#include <filesystem>
#include <string>

#include "ngarig/acquisition/errors.h"
#include "ngarig/acquisition/frame_checks.h"

namespace ngarig::acq {

// How the scan finds the turntable's zero.
enum class Homing {
  kHome,           // run the drive's homing procedure; views are at k x step from the home position
  kCurrentIsZero,  // take the position at the start of the scan as 0 (no homing move)
};
const char* HomingName(Homing h);           // "home", "current"
Homing ParseHoming(const std::string& s);   // throws InputError

struct ScanOptions {
  int steps = 20;                 // number of views in one revolution (1..3600)
  double step_deg = 18.0;         // turntable step between views, degrees ((0, 360]; steps x step <= 360)
  double extra_settle_ms = 200;   // wait after "target reached" before capturing, milliseconds (0..60000)
  int flush_frames = 4;           // at most this many frames grabbed and dropped after each move (0..100)
  int capture_retries = 3;        // retries of a frame that fails the frame checks (0..100)
  bool background_pass = false;   // scan the empty turntable first (for silhouettes)
  double move_timeout_s = 30.0;   // one move must reach its target within this, seconds ((0, 3600])
  std::filesystem::path out_dir;  // session folder (required)
  Homing homing = Homing::kHome;  // how the zero is found
  bool return_to_zero = true;     // move back to 0 after the last view
  double position_tolerance_deg = 0.5;  // |reported - commanded| allowed once settled, degrees ((0, 10])
  double poll_interval_ms = 20;   // how often waits look at the cancel flag, milliseconds ((0, 1000])
  // Write view k (PNG encode, frame, sidecar, session.json, each atomically and in that order) on a writer
  // thread while the turntable moves to view k+1. A write error still stops the scan (at the next view).
  bool overlap_writes = true;
  FrameCheckOptions checks;       // frame checks (frame_checks.h)

  // Throws InputError naming the option and the accepted range. Called before any motor moves.
  void Check() const;
};

}  // namespace ngarig::acq
