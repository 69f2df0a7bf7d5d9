#pragma once
// DIR/report.html of `ngarig run` / `ngarig serve`: one self-contained page (every image embedded as
// a data: URI) with the frames, the calibration figures, the silhouettes, the mesh renders with the
// axes, the axes projected onto the captured frames, the axes table, the stage timings and the
// warnings. It is written after every run, also a failed one (then it shows what exists and why it
// stopped). docs/report.md.
#include <filesystem>
#include <string>
#include <vector>

namespace ngarig::app {

struct StageRecord {
  std::string name;     // scan, calibrate, reconstruct, plan, export
  std::string status;   // ok, failed, skipped, not_run
  int exit_code = 0;
  double seconds = 0;
  std::string command;  // the equivalent command line
  std::string message;  // why it failed or was skipped
  std::string options_json;  // the stage's effective options (JSON text; run.json stages[].options)
};

struct RunRecord {
  std::string title;            // "ngarig run --sim"
  std::string version;
  std::vector<StageRecord> stages;
  std::vector<std::string> warnings;
  double peak_memory_mib = 0;
};

// Draws the axes of `axes_json` (default DIR/axes.json) onto up to `views` calibrated frames of the
// session DIR (each view's camera from session.json) and writes them as
// `out_dir`/axes_view_NNN.png (default DIR/report). Returns the files written (none when there are
// no axes or no calibrated views).
std::vector<std::filesystem::path> DrawAxesOnFrames(const std::filesystem::path& dir, int views = 3,
                                                    const std::filesystem::path& axes_json = {},
                                                    const std::filesystem::path& out_dir = {});

// Writes DIR/report.html and returns its path.
std::filesystem::path WriteReport(const std::filesystem::path& dir, const RunRecord& run);

}  // namespace ngarig::app
