#pragma once
// Typed errors of the acquisition module, each mapped to an exit code by the CLI (docs/cli.md):
//   InputError   (std::invalid_argument)  bad options, a malformed session      -> 2
//   CameraError  (fw::HardwareError)      camera missing, unplugged, bad frames  -> 3
//   StorageError (std::runtime_error)     a write failed (disk full, read-only)  -> 1
//   ScanCancelled(std::runtime_error)     SIGINT/SIGTERM or a cancel request     -> 1
// Drive faults arrive as fw::HardwareError (and its kinds) from the rotary stage     -> 3
#include "ngarig/util/input_error.h"
#include <stdexcept>
#include <string>

#include "ngarig/firmware_iface/error.h"

namespace ngarig::acq {

// Bad input handed to the module: an invalid option, a malformed session.json (exit code 2).
using InputError = util::InputError;  // ngarig/util/input_error.h: the one InputError

// The camera failed: it cannot be opened, it was unplugged, or its frames failed the checks (exit code 3).
class CameraError : public fw::HardwareError {
 public:
  using fw::HardwareError::HardwareError;
};

// A frame kept failing one of the frame checks (black, saturated, frozen, blurred, wrong size) after
// every retry. `check()` is the name of the failed check, `view()` the view's index.
class FrameCheckError : public CameraError {
 public:
  FrameCheckError(const std::string& what, std::string hint, std::string check, int view)
      : CameraError(what, std::move(hint)), check_(std::move(check)), view_(view) {}
  const std::string& check() const noexcept { return check_; }
  int view() const noexcept { return view_; }

 private:
  std::string check_;
  int view_;
};

// Writing the session failed (disk full, read-only file system, permissions): `ngarig` exits with its
// storage status, 5 (docs/cli.md).
class StorageError : public std::runtime_error {
 public:
  StorageError(const std::string& what, std::string hint, int err_no = 0)
      : std::runtime_error(what), hint_(std::move(hint)), errno_(err_no) {}
  const std::string& hint() const noexcept { return hint_; }
  int err_no() const noexcept { return errno_; }

 private:
  std::string hint_;
  int errno_;
};

// The scan was cancelled (SIGINT, SIGTERM, or a cancel callback); what() holds the reason (exit code 1).
class ScanCancelled : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace ngarig::acq
