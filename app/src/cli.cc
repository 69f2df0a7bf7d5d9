#include "ngarig/app/cli.h"

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cerrno>
#include <filesystem>
#include <cstdlib>
#include <stdexcept>

#include "command.h"
#include "ngarig/acquisition/errors.h"
#include "ngarig/util/atomic_write.h"
#include "ngarig/app/stages.h"
#include "ngarig/firmware_iface/error.h"
#include "version.h"

namespace ngarig::app {
namespace {

void SetupLogging(const std::string& level) {
  auto logger = spdlog::get("ngarig");
  if (!logger) logger = spdlog::stderr_color_mt("ngarig");
  logger->set_pattern("[%H:%M:%S.%e] [%^%l%$] %v");
  spdlog::set_default_logger(logger);
  spdlog::set_level(spdlog::level::from_str(level));
}

}  // namespace

std::string VersionString() { return std::string("ngarig ") + NGARIG_VERSION; }

int RunCli(const std::vector<std::string>& args) {
  CLI::App app{"ngarig — scan an object on a turntable and plan Natural Grasping Axes for a gripper.\n"
               "Exit codes: 0 ok, 1 job failed, 2 bad usage or input, 3 hardware fault, 4 completed but degraded,\n"
               "5 storage (a file could not be written); docs/cli.md.",
               "ngarig"};
  app.set_version_flag("--version", VersionString());
  std::string log_level = "info";
  app.add_option("--log-level", log_level, "trace, debug, info, warn, error, critical or off")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "critical", "off"}))
      ->capture_default_str();
  app.require_subcommand(1);

  CommandAction action;
  RegisterRunCommand(app, action);
  RegisterScanCommand(app, action);
  RegisterCalibrateCommand(app, action);
  RegisterReconstructCommand(app, action);
  RegisterPlanCommand(app, action);
  RegisterExportCommand(app, action);
  RegisterSimCommand(app, action);
  RegisterDriveCommand(app, action);
  RegisterBoardCommand(app, action);
  RegisterServeCommand(app, action);
  RegisterBenchCommand(app, action);
  RegisterConfigCommand(app, action);
  RegisterCanlogCommand(app, action);

  std::vector<std::string> argv_rest(args.begin() + (args.empty() ? 0 : 1), args.end());
  std::reverse(argv_rest.begin(), argv_rest.end());  // CLI11 parses a reversed vector
  try {
    app.parse(argv_rest);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return kExitBadInput;
  }

  SetupLogging(log_level);
  return action ? RunStageGuarded(action) : kExitOk;
}

int RunStageGuarded(const std::function<int()>& stage) {
  try {
    return stage();
  } catch (const NotBuiltError& e) {
    spdlog::error("{} (planned in issue {}); see docs/cli.md for what exists today", e.what(), e.issue());
    return kExitJobFailed;
  } catch (const fw::InputError& e) {
    spdlog::error("{}", e.what());
    return kExitBadInput;
  } catch (const fw::HardwareError& e) {
    spdlog::error("hardware fault: {} — {}", e.what(), e.hint());
    return kExitHardware;
  } catch (const util::WriteError& e) {
    spdlog::error("{}", e.what());
    return kExitStorage;
  } catch (const acq::StorageError& e) {
    spdlog::error("{} — {}", e.what(), e.hint());
    return kExitStorage;
  } catch (const std::filesystem::filesystem_error& e) {
    // A folder or a copy that could not be made: the disk, not the input (a file or folder in the
    // way of an output folder, ENOTDIR/EEXIST, as a folder in the way of an output file is).
    const int err = e.code().value();
    spdlog::error("{}", e.what());
    return err == ENOSPC || err == EDQUOT || err == EFBIG || err == EROFS || err == EACCES || err == EPERM ||
                   err == EIO || err == ENOTDIR || err == EEXIST || err == EISDIR || err == ENAMETOOLONG
               ? kExitStorage
               : kExitJobFailed;
  } catch (const std::invalid_argument& e) {  // every module's InputError derives from it
    spdlog::error("{}", e.what());
    return kExitBadInput;
  } catch (const std::exception& e) {
    spdlog::error("failed: {}", e.what());
    return kExitJobFailed;
  }
}

void ParseStageArgs(CLI::App& app, const std::vector<std::string>& args) {
  std::vector<std::string> rest(args.rbegin(), args.rend());  // CLI11 parses a reversed vector
  try {
    app.parse(rest);
  } catch (const CLI::ParseError& e) {
    throw fw::InputError(fmt::format("{}: {}", ShellJoined(args), e.what()));
  }
}

std::string CliNumber(double v) {
  const std::string shortest = fmt::format("{}", v);
  if (static_cast<double>(std::strtold(shortest.c_str(), nullptr)) == v) return shortest;
  return fmt::format("{:.17g}", v);
}

std::string ShellJoined(const std::vector<std::string>& args) {
  std::string s;
  for (const auto& a : args) {
    // Quoted unless every character is one a POSIX shell takes literally in a word.
    const bool quote = a.empty() || a.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ"
                                                          "0123456789_-./:=,+@%") != std::string::npos;
    std::string q = a;
    if (quote) {
      q = "'";
      for (char c : a) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
      q += "'";
    }
    s += (s.empty() ? "" : " ") + q;
  }
  return s;
}

}  // namespace ngarig::app
