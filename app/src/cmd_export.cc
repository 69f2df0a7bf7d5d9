// ngarig export AXES.json (--can IFACE [--node N] | --jsonl FILE|- | --candump FILE|-)
// Sends the panel of an axes.json to the gripper controller as CAN frames (layout:
// firmware_iface/gripper.dbc; protocol: docs/gripper-export.md), and/or writes it as JSON lines
// for controllers that take files.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>

#include "axes_records.h"
#include "command.h"
#include "ngarig/firmware_iface/open_can_bus.h"
#include "ngarig/app/stages.h"
#include "ngarig/app/cli.h"
#include "ngarig/util/atomic_write.h"
#include "ngarig/firmware_iface/clock.h"
#include "ngarig/firmware_iface/gripper_export.h"
#include "ngarig/firmware_iface/socketcan_bus.h"

namespace ngarig::app {
namespace {

// The flag of a table key: --max-axes for max_axes.
std::string FlagOf(std::string key) {
  for (char& c : key)
    if (c == '_') c = '-';
  return "--" + key;
}

// Writes text to PATH atomically, or to stdout for "-".
void WriteTextFile(const std::string& path, const std::string& text) {
  if (path == "-") {
    std::cout << text << std::flush;
    return;
  }
  const std::filesystem::path p = path;
  if (p.has_parent_path()) std::filesystem::create_directories(p.parent_path());
  util::WriteFileAtomic(p, text);
}

// What the exporter takes of the stage's options.
fw::GripperExportOptions ExporterOptions(const ExportStageOptions& a) {
  fw::GripperExportOptions o;
  o.node = a.node;
  o.retransmit_timeout = std::chrono::milliseconds(a.retransmit_ms);
  o.max_tries = a.max_tries;
  o.window = a.window;
  o.max_attempts = a.max_attempts;
  o.timeout = std::chrono::milliseconds(static_cast<int64_t>(std::llround(a.timeout_s * 1000)));
  o.transfer_id = a.transfer_id;
  return o;
}

}  // namespace

void ExportStageOptions::Check() const {
  if (frame != "robot" && frame != "table")
    throw std::invalid_argument("export options: frame must be robot or table, got '" + frame + "'");
  if (max_axes < 0 || max_axes > 100)
    throw std::invalid_argument("export options: max_axes must be in 0..100, got " + std::to_string(max_axes));
  using G = fw::GripperExportOptions;
  if (!(timeout_s >= 0.001 && timeout_s * 1000 <= G::kMaxTimeoutMs))
    throw std::invalid_argument(fmt::format("export options: timeout_s must be in [0.001, {}] s, got {}",
                                            G::kMaxTimeoutMs / 1000, CliNumber(timeout_s)));
  // the exporter's ranges (its constants), named by this table's keys
  auto whole = [](const char* key, int v, int lo, int hi) {
    if (v < lo || v > hi)
      throw std::invalid_argument(fmt::format("export options: {} must be in {}..{}, got {}", key, lo, hi, v));
  };
  whole("node", node, 1, fw::gripper::kMaxNode);
  whole("retransmit_ms", retransmit_ms, 1, G::kMaxRetransmitMs);
  whole("max_tries", max_tries, 1, G::kMaxTries);
  whole("window", window, 1, fw::gripper::kMaxWindow);
  whole("max_attempts", max_attempts, 1, G::kMaxAttempts);
  whole("transfer_id", transfer_id, -1, 255);
}

int RunExportStage(const ExportStageOptions& a) {
  if (a.can.empty() && a.jsonl.empty() && a.candump.empty())
    throw std::invalid_argument(
        "ngarig export: give --can IFACE (send to the gripper controller) and/or --jsonl FILE|- or --candump FILE|-");
  if (a.jsonl == "-" && a.candump == "-")
    throw std::invalid_argument("ngarig export: --jsonl - and --candump - cannot both write to stdout");
  a.Check();  // the options before any file is read
  AxesRecordOptions ro;
  ro.frame = a.frame == "table" ? fw::PanelFrame::kTable : fw::PanelFrame::kRobot;
  ro.max_axes = a.max_axes;
  const fw::GripperPanel panel = ReadAxesJson(a.axes.string(), ro);
  fw::CheckPanel(panel);  // out-of-range values: exit 2, before anything is sent or written
  const fw::GripperExportOptions o = ExporterOptions(a);

  // With the panel on stdout, the summary goes to the log (stderr) so stdout stays JSON lines.
  const bool quiet_stdout = a.jsonl == "-" || a.candump == "-";
  if (!a.jsonl.empty()) {
    WriteTextFile(a.jsonl, fw::PanelToJsonLines(panel));
    if (!quiet_stdout) std::cout << "wrote " << panel.axes.size() << " axes to " << a.jsonl << "\n";
  }
  if (!a.candump.empty()) {
    // The frames in transfer order, 1 ms apart from t = 0 (candump -L has a time on every line).
    const auto frames = fw::gripper::EncodeTransfer(panel, a.node, static_cast<uint8_t>(std::max(a.transfer_id, 0)));
    std::string text;
    for (std::size_t k = 0; k < frames.size(); ++k) {
      fw::CanFrame f = frames[k];
      f.timestamp = std::chrono::milliseconds(static_cast<int64_t>(k));
      text += fw::FormatCandumpLogLine(f, "can0") + "\n";
    }
    WriteTextFile(a.candump, text);
    if (!quiet_stdout) std::cout << "wrote the " << frames.size() << " frames of the transfer to " << a.candump << "\n";
  }
  if (a.can.empty()) return kExitOk;

  const std::unique_ptr<fw::CanBus> bus_owner = fw::OpenCanBus(a.can);  // CanInitError (exit 3) without CAN
  fw::CanBus& bus = *bus_owner;
  bus.SetFilters({fw::CanFilter{fw::gripper::CanId(fw::gripper::Msg::kPanelAck, a.node), fw::CanFrame::kMaxStandardId,
                                false}});
  fw::SteadyClock clock;
  const auto t0 = std::chrono::steady_clock::now();
  const fw::GripperExportStats s = fw::ExportPanel(bus, clock, panel, o);
  const double wall_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  const std::string line = fmt::format(
      "exported {} axes ({} frame) to gripper node {} on {}: {} frames ({} retransmitted), {} acks, {} attempt(s), "
      "{:.1f} ms",
      panel.axes.size(), fw::ToString(panel.frame), a.node, bus.Name(), s.frames_sent, s.retransmissions,
      s.acks_received, s.attempts, wall_ms);
  if (quiet_stdout)
    spdlog::info("{}", line);
  else
    std::cout << line << "\n";
  return kExitOk;
}

std::vector<std::string> ExportStageCommand(const ExportStageOptions& o) {
  const ExportStageOptions d;
  std::vector<std::string> v = {"ngarig", "export", o.axes.string()};
  if (!o.can.empty()) v.insert(v.end(), {"--can", o.can});
  if (!o.jsonl.empty()) v.insert(v.end(), {"--jsonl", o.jsonl});
  if (!o.candump.empty()) v.insert(v.end(), {"--candump", o.candump});
  if (o.transfer_id != d.transfer_id) v.insert(v.end(), {"--transfer-id", std::to_string(o.transfer_id)});
  if (o.frame != d.frame) v.insert(v.end(), {"--frame", o.frame});  // before --node, as earlier records have it
  if (o.node != d.node) v.insert(v.end(), {"--node", std::to_string(o.node)});
  for (const auto& f : ExportOptionFields())
    if (f.key != "frame" && f.get(o) != f.get(d)) v.insert(v.end(), {FlagOf(f.key), f.get(o)});
  return v;
}

void RegisterExportCommand(CLI::App& app, CommandAction& action) {
  auto args = std::make_shared<ExportStageOptions>();
  auto* cmd = app.add_subcommand(
      "export", "Send axes.json to the gripper controller over CAN (firmware_iface/gripper.dbc) or as JSON lines");
  cmd->add_option("axes", args->axes, "axes.json written by `ngarig plan`")->required()->check(CLI::ExistingFile);
  cmd->add_option("--can", args->can, "CAN interface of the gripper controller (e.g. can0, vcan0; virtual:NAME: in-process)");
  cmd->add_option("--node", args->node, "gripper controller node")->check(CLI::Range(1, 8))->capture_default_str();
  cmd->add_option("--jsonl", args->jsonl, "also write the panel as JSON lines to FILE, or - for stdout");
  cmd->add_option("--candump", args->candump,
                  "also write the transfer's frames (what --can sends first) as candump -L lines to FILE, or - for "
                  "stdout; needs no CAN (canplayer replays it)");
  cmd->add_option("--transfer-id", args->transfer_id,
                  "the transfer id, 0..255 (default: from the clock and the panel; 0 for --candump alone)")
      ->check(CLI::Range(0, 255));
  // The table's fields as flags (--max-axes for max_axes, ...), ranges checked by ExportStageOptions::Check.
  const ExportStageOptions defaults;
  for (const auto& f : ExportOptionFields()) {
    auto* opt = cmd->add_option_function<std::string>(
        FlagOf(f.key), [args, &f](const std::string& text) { f.set(*args, text); },
        f.help + (f.unit.empty() ? "" : " (" + f.unit + ")"));
    opt->default_str(f.get(defaults));
    // the text read as the table reads it (a parse error, exit 2, naming the flag); ranges: Check()
    opt->check(CLI::Validator(
        [&f](std::string& text) {
          ExportStageOptions scratch;
          try {
            f.set(scratch, text);
          } catch (const std::invalid_argument& e) {
            return std::string(e.what());
          }
          return std::string();
        },
        ""));
    opt->type_name(f.kind == "name" ? "robot|table" : f.kind == "integer" ? "INT" : "NUMBER");
  }
  cmd->callback([&action, args] { action = [args] { return RunExportStage(*args); }; });
}

}  // namespace ngarig::app
