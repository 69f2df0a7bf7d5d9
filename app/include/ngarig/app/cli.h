#pragma once
// The ngarig command line. Exit codes (docs/cli.md):
//   0 ok, 1 the job failed, 2 bad usage or bad input, 3 hardware fault (CAN, drive, camera),
//   4 completed, but a stage is degraded (the reconstruction fell back to its visual hull: quality.json
//     "status": "degraded" says why); its outputs are usable and complete.
//   5 storage: a file could not be written (disk full, read-only, not permitted); the message names it,
//     every file written before stays whole, the motor is stopped; free space and resume.
#include <string>
#include <vector>

namespace ngarig::app {

enum ExitCode : int {
  kExitOk = 0,
  kExitJobFailed = 1,
  kExitBadInput = 2,
  kExitHardware = 3,
  kExitDegraded = 4,
  kExitStorage = 5,
};

// Runs the command line `args` (args[0] is the program name). Never throws: every error is
// logged with what failed and what to do, and mapped to an exit code.
int RunCli(const std::vector<std::string>& args);

std::string VersionString();

}  // namespace ngarig::app
