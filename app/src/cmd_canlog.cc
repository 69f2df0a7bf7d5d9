// ngarig canlog decode FILE [--node N] [--gaps]: a session's can.log (candump -l format) read as
// CiA 301 / CiA 402 (fw::DecodeCanopenLog): NMT, SDO with object names, controlword and statusword
// decoded, PDOs through the mapping the log configured, EMCY, heartbeats and their gaps (issue #22).
#include <iostream>
#include <memory>

#include "command.h"
#include "ngarig/app/cli.h"
#include "ngarig/firmware_iface/candump_log.h"
#include "ngarig/firmware_iface/canopen_decode.h"

namespace ngarig::app {
namespace {

struct CanlogArgs {
  std::string file;
  int node = 0;
  bool gaps_only = false;
};

int RunCanlogDecode(const CanlogArgs& a) {
  const auto records = fw::ReadCandumpLog(a.file);  // InputError (exit 2) naming the file and line
  const fw::CanopenTimeline t = fw::DecodeCanopenLog(records);
  std::cout << fw::FormatCanopenTimeline(t, a.node, !a.gaps_only);
  return kExitOk;
}

}  // namespace

void RegisterCanlogCommand(CLI::App& app, CommandAction& action) {
  auto* canlog = app.add_subcommand("canlog", "Read a CAN log (a session's can.log, candump -l format)");
  canlog->require_subcommand(1);
  auto a = std::make_shared<CanlogArgs>();
  auto* decode = canlog->add_subcommand(
      "decode", "The CiA 301/402 timeline: NMT, SDO with object names, controlword/statusword, PDOs, EMCY, heartbeat gaps");
  decode->add_option("file", a->file, "the log (e.g. SESSION/can.log)")->required();
  decode->add_option("--node", a->node, "only this node's frames (and broadcasts)")->check(CLI::Range(1, 127));
  decode->add_flag("--gaps", a->gaps_only, "only the summary: counts and heartbeat gaps");
  decode->callback([&action, a] { action = [a] { return RunCanlogDecode(*a); }; });
}

}  // namespace ngarig::app
