// ngarig board: printable AprilTag boards at true scale from a layout file (docs/boards.md).
#include <spdlog/spdlog.h>

#include <filesystem>
#include <iostream>

#include "command.h"
#include "ngarig/app/cli.h"
#include "ngarig/calib/board.h"

namespace ngarig::app {
namespace {

struct BoardArgs {
  std::string layout = "default";
  std::string out;
  std::string board;  // one board by name; empty = all
  double dpi = 300;
  bool no_scale_bar = false;
  std::string write_layout;
};

int RunBoard(const BoardArgs& a) {
  const calib::BoardLayout layout = calib::LoadBoardLayout(a.layout);  // Check()ed
  if (!a.write_layout.empty()) {
    calib::SaveBoardLayout(layout, a.write_layout);
    std::cout << "wrote the layout to " << a.write_layout << "\n";
  }
  if (a.out.empty()) {
    if (a.write_layout.empty()) throw std::invalid_argument("ngarig board: give --out FILE.svg|.pdf|.png (or --write-layout)");
    return kExitOk;
  }
  calib::BoardDrawOptions opt;
  opt.dpi = a.dpi;
  opt.scale_bar = !a.no_scale_bar;
  const std::filesystem::path out = a.out;
  calib::DrawingFormatFromPath(out);  // bad extension -> exit 2 before anything is written
  std::vector<int> which;
  if (!a.board.empty()) {
    const auto i = layout.BoardIndex(a.board);
    if (!i) {
      std::string names;
      for (const auto& b : layout.boards) names += (names.empty() ? "" : ", ") + b.name;
      throw std::invalid_argument("ngarig board: no board named '" + a.board + "' in the layout (boards: " + names + ")");
    }
    which.push_back(*i);
  } else {
    for (int i = 0; i < static_cast<int>(layout.boards.size()); ++i) which.push_back(i);
  }
  if (!out.parent_path().empty()) std::filesystem::create_directories(out.parent_path());
  for (int i : which) {
    std::filesystem::path p = out;
    if (which.size() > 1) p = out.parent_path() / (out.stem().string() + "-" + layout.boards[i].name + out.extension().string());
    calib::DrawBoard(layout, i, p, opt);
    const auto& b = layout.boards[i];
    std::cout << "wrote " << p.string() << ": board '" << b.name << "', " << b.TagCount() << " " << layout.Family().name
              << " tags of " << b.tag_size_m * 1000 << " mm; print at 100 % and check the 100 mm bar\n";
  }
  return kExitOk;
}

}  // namespace

void RegisterBoardCommand(CLI::App& app, CommandAction& action) {
  auto args = std::make_shared<BoardArgs>();
  auto* cmd = app.add_subcommand("board", "Draw printable AprilTag boards at true scale from a layout file (docs/boards.md)");
  cmd->add_option("--layout", args->layout, "layout file (.json, .yaml) or 'default' (the default rig's boards)")
      ->capture_default_str();
  cmd->add_option("--out", args->out,
                  "output drawing: .svg (mm), .pdf (vector) or .png (--dpi); with several boards one file per board, "
                  "named OUT-<board>.EXT");
  cmd->add_option("--board", args->board, "draw only the board with this name");
  cmd->add_option("--dpi", args->dpi, "PNG resolution, dots per inch (50..2400)")->capture_default_str();
  cmd->add_flag("--no-scale-bar", args->no_scale_bar, "leave out the caption and the 100 mm scale bar");
  cmd->add_option("--write-layout", args->write_layout, "also write the (checked) layout as JSON to this file");
  cmd->callback([&action, args] { action = [args] { return RunBoard(*args); }; });
}

}  // namespace ngarig::app
