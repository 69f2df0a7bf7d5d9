// `ngarig ARGS...` in-process, for the tests that drive the command line (RunCli). Header-only: the test
// support library does not link the app; the tests that include this do.
#pragma once

#include <string>
#include <vector>

#include "ngarig/app/cli.h"

namespace ngarig::test {

// RunCli with the program name in front; returns the exit status.
inline int Ngarig(std::vector<std::string> args) {
  args.insert(args.begin(), "ngarig");
  return app::RunCli(args);
}

}  // namespace ngarig::test
