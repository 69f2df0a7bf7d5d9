#pragma once
// Typed errors of the CANopen master and the CiA 402 drive master. All are HardwareErrors
// (exit code 3) except InterruptedError (a stop asked for by the user: exit code 1). Each says
// what failed (what()) and what to do (hint()).
#include <cstdint>
#include <stdexcept>
#include <string>

#include "ngarig/firmware_iface/error.h"

namespace ngarig::fw {

// The readable text of a CiA 301 SDO abort code ("Toggle bit not alternated", ...); codes that
// CiA 301 does not define read "unknown abort code 0x........".
std::string SdoAbortText(uint32_t code);

// An SDO transfer was aborted: by the drive (the server refused: object missing, read-only, out
// of range, ...) or by this client (the server broke the protocol: toggle bit, command specifier).
class SdoAbortError : public HardwareError {
 public:
  SdoAbortError(uint8_t node, uint16_t index, uint8_t subindex, uint32_t code, bool by_client);
  uint8_t node() const noexcept { return node_; }
  uint16_t index() const noexcept { return index_; }
  uint8_t subindex() const noexcept { return subindex_; }
  uint32_t code() const noexcept { return code_; }
  bool by_client() const noexcept { return by_client_; }  // true: this master sent the abort
  const std::string& text() const noexcept { return text_; }

 private:
  uint8_t node_;
  uint16_t index_;
  uint8_t subindex_;
  uint32_t code_;
  bool by_client_;
  std::string text_;
};

// No SDO response within the timeout, on every attempt (the client sent abort 0x05040000 after
// each). Whether a timed-out download took effect on the drive is unknown.
class SdoTimeoutError : public CanTimeoutError {
 public:
  SdoTimeoutError(uint8_t node, uint16_t index, uint8_t subindex, bool download, int64_t timeout_ms,
                  int attempts = 1);
  uint16_t index() const noexcept { return index_; }
  uint8_t subindex() const noexcept { return subindex_; }
  bool download() const noexcept { return download_; }

 private:
  uint16_t index_;
  uint8_t subindex_;
  bool download_;
};

// The drive never announced itself (no boot-up, no heartbeat) or its heartbeat stopped.
class HeartbeatTimeoutError : public CanTimeoutError {
 public:
  using CanTimeoutError::CanTimeoutError;
};

// The drive sent a boot-up message while configured: it rebooted (power, brown-out, watchdog)
// and lost its PDO mapping and state. Connect() again.
class NodeRebootError : public HardwareError {
 public:
  using HardwareError::HardwareError;
};

// The drive's NMT state (from its heartbeat) is not the one required (e.g. it went to stopped or
// pre-operational while the master expected operational).
class NmtStateError : public HardwareError {
 public:
  using HardwareError::HardwareError;
};

// A CiA 402 state-machine transition did not happen (enable refused, state left unexpectedly).
class DriveStateError : public HardwareError {
 public:
  DriveStateError(const std::string& what, std::string hint, uint16_t statusword)
      : HardwareError(what, std::move(hint)), statusword_(statusword) {}
  uint16_t statusword() const noexcept { return statusword_; }

 private:
  uint16_t statusword_;
};

// The drive is in Fault / Fault reaction active. Carries the last EMCY error code (0 if none).
class DriveFaultError : public HardwareError {
 public:
  DriveFaultError(const std::string& what, std::string hint, uint16_t statusword, uint16_t emcy_code)
      : HardwareError(what, std::move(hint)), statusword_(statusword), emcy_code_(emcy_code) {}
  uint16_t statusword() const noexcept { return statusword_; }
  uint16_t emcy_code() const noexcept { return emcy_code_; }

 private:
  uint16_t statusword_;
  uint16_t emcy_code_;
};

// Statusword bit 13 in profile position mode: the position following error exceeded its window.
class FollowingError : public DriveFaultError {
 public:
  using DriveFaultError::DriveFaultError;
};

// Statusword bit 11: an internal limit (software/hardware position limit, current, velocity) is active.
class DriveLimitError : public DriveFaultError {
 public:
  using DriveFaultError::DriveFaultError;
};

// Homing failed: statusword bit 13 in homing mode, or the drive refused every homing method.
class HomingError : public DriveFaultError {
 public:
  using DriveFaultError::DriveFaultError;
};

// A motion or homing did not finish (target reached) within its timeout: a stall, an obstruction,
// or a window too tight for the mechanics.
class MotionTimeoutError : public CanTimeoutError {
 public:
  using CanTimeoutError::CanTimeoutError;
};

// The operation was interrupted by SIGINT/SIGTERM (or Turntable::RequestStop); the motor was
// stopped. Not a hardware fault: the ngarig command exits 1.
class InterruptedError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace ngarig::fw
