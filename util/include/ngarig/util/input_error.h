#pragma once
// The one error for bad input (issue #17): an invalid option, a malformed file, a value out of range.
// Every module's InputError is this type (fw::InputError, acq::InputError, calib::InputError,
// planner::InputError, planner::NgaInputError are aliases), so a caller catches one thing, and `ngarig`
// exits 2 with the message, which names the file or option and says what is accepted.
#include <stdexcept>

namespace ngarig::util {

class InputError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

}  // namespace ngarig::util
