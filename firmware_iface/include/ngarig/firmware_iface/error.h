#pragma once
// Typed errors of the firmware interface (CAN transport, CANopen, the turntable drive).
// Every error says what failed (what()) and what to do about it (hint()); the errno of a
// failed system call is kept. The ngarig command maps HardwareError to exit code 3.
#include "ngarig/util/input_error.h"
#include <stdexcept>
#include <string>

namespace ngarig::fw {

class HardwareError : public std::runtime_error {
 public:
  HardwareError(const std::string& what, std::string hint, int err_no = 0)
      : std::runtime_error(what), message_(what), hint_(std::move(hint)), errno_(err_no) {}
  // The message, followed by what became of the motor once the error stopped it (when known):
  // "...; motor stopped: ..." or "...; could not confirm the stop — cut the power: ...".
  const char* what() const noexcept override { return message_.c_str(); }
  const std::string& hint() const noexcept { return hint_; }
  int err_no() const noexcept { return errno_; }
  // Set by the turntable after its halt sequence (fw::HaltReport::Summary()).
  void set_stop_outcome(const std::string& outcome) {
    stop_outcome_ = outcome;
    message_ = std::string(std::runtime_error::what()) + (outcome.empty() ? "" : "; " + outcome);
  }
  const std::string& stop_outcome() const noexcept { return stop_outcome_; }

 private:
  std::string message_;
  std::string stop_outcome_;
  std::string hint_;
  int errno_;
};

// Opening or configuring an interface failed (no such interface, no permission, no AF_CAN).
class CanInitError : public HardwareError {
 public:
  using HardwareError::HardwareError;
};
// A send or receive on an open interface failed (bus-off, buffer full past back-off, closed).
class CanOperationError : public HardwareError {
 public:
  using HardwareError::HardwareError;
};
// A peer did not answer in time (SDO response, heartbeat, target reached).
class CanTimeoutError : public HardwareError {
 public:
  using HardwareError::HardwareError;
};

// Bad input handed to the module (a malformed candump line, an invalid option): exit code 2.
using InputError = util::InputError;  // ngarig/util/input_error.h: the one InputError

}  // namespace ngarig::fw
