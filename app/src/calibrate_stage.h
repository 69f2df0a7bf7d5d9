#pragma once
#include <nlohmann/json.hpp>
// The calibrate stage on a session folder (docs/calibration.md): reads session.json and the frames,
// calibrates from the AprilTag boards (calib::CalibrateTurntableFrames), writes SESSION/calibration/
// {camera.yaml, camera_info.yaml, calibration.json, pictures/} and every view's camera (K, distortion,
// table_from_camera) into session.json (atomically), which `ngarig reconstruct` reads. Shared by
// `ngarig calibrate` and `ngarig run`.
#include <filesystem>
#include <string>
#include <vector>

#include "ngarig/acquisition/session.h"
#include "ngarig/calib/calibrate_frames.h"

namespace ngarig::app {

struct CalibrateStageOptions {
  std::string layout;                  // layout file; empty: the session's (see SessionBoardLayout)
  calib::DetectorOptions detector;
  calib::CalibrationOptions calibration;
  double border_px = 3.0;              // tags with a corner nearer the image border are dropped, px
  bool pictures = true;                // write calibration/pictures/*.png
  bool write_session = true;           // write the cameras into session.json
  // Calibrate from the background pass's frames too (when the session has one): the boards seen
  // again by the same camera, with fresh noise; twice the corners (the distortion's effect at the
  // image's corners drops from 0.24 to 0.18 px on the wide and tele test rigs, docs/calibration.md).
  bool background_views = true;
  std::string out;                     // output folder; empty: SESSION/calibration
};

struct CalibrateStageResult {
  calib::FramesCalibration result;
  std::filesystem::path out_dir;
  std::string layout_source;           // where the layout came from
};

// The session's board layout: SESSION/boards.{json,yaml,yml} if present, else the simulated rig's boards
// (session.json x_sim.rig.boards), else the default rig layout (with a warning). `source` says which.
calib::BoardLayout SessionBoardLayout(const std::filesystem::path& dir, const acq::Session& session, std::string& source);

// The command line that re-runs the stage with these options ("ngarig", "calibrate", SESSION, ...): the
// layout, the flags that differ from the defaults, and --set KEY=VALUE for every table key that differs
// (calib/option_table.h); and the options as JSON, every key of both tables (run.json).
std::vector<std::string> CalibrateStageCommand(const std::filesystem::path& session, const CalibrateStageOptions& o);
nlohmann::json ToJson(const CalibrateStageOptions& o);
// Reads such a command back (args start at "calibrate"; SESSION into *session). Throws InputError.
CalibrateStageOptions ParseCalibrateCommand(const std::vector<std::string>& args, std::string* session = nullptr);

// Throws InputError (bad session, too few usable views).
CalibrateStageResult CalibrateSession(const std::filesystem::path& dir, const CalibrateStageOptions& options);
// CalibrateSession with what `ngarig calibrate SESSION` prints (the camera, the axis, every view); exit code.
int RunCalibrateStage(const std::filesystem::path& dir, const CalibrateStageOptions& options);

}  // namespace ngarig::app
