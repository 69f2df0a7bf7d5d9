#pragma once
// Options of a turntable scan. Defaults are the paper's: 20 views, 18° apart.
#include <filesystem>
#include <stdexcept>
#include <string>

namespace ngarig::acq {

class InputError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

struct ScanOptions {
  int steps = 20;                 // number of views in one revolution
  double step_deg = 18.0;         // turntable step between views, degrees
  double extra_settle_ms = 200;   // wait after "target reached" before capturing, milliseconds
  int flush_frames = 4;           // frames grabbed and dropped after each move (stale buffers)
  int capture_retries = 3;        // retries of a frame that fails the frame checks
  bool background_pass = false;   // scan the empty turntable first (for silhouettes)
  double move_timeout_s = 30.0;   // one move + settle must finish within this, seconds
  std::filesystem::path out_dir;  // session folder (required)

  // Throws InputError naming the option and the accepted range. Called before any motor moves.
  void Check() const;
};

}  // namespace ngarig::acq
