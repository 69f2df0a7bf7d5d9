#pragma once
// A rendered sweep written as a session folder (docs/session-format.md, read by acq::LoadSession) plus
// its ground truth (docs/sim-rig.md, "ground_truth.json"):
//
//   SESSION/session.json                 rig.kind "sim", camera.backend "sim", one view per k x step_deg;
//                                        x_sim: {"ground_truth": "ground_truth.json", "rig": the rig}
//   SESSION/frames/view_000.png          8-bit BGR frames (background/view_000.png with the background pass)
//   SESSION/ground_truth.json            K, distortion, table_from_camera and turntable angle per view,
//                                        every board tag's true corners and visibility
//   SESSION/ground_truth/masks/view_000.png   object masks (255 = object: coverage >= 0.5)
//   SESSION/ground_truth/object.ply      the object mesh in the table frame, metres
#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>

#include "ngarig/sim/render.h"

namespace ngarig::sim {

struct SimSessionOptions {
  int views = 20;            // views of the sweep, 1..3600
  double step_deg = 18.0;    // view k at k * step_deg
  uint64_t seed = 1;         // view k uses noise seed seed + k (background: seed + 100000 + k)
  bool background = false;   // also write the background pass (the empty turntable)
  // Put the true K, distortion and table_from_camera into each view record's "camera" (for stages that
  // want known cameras). Default false: the session is what a real scan would write.
  bool truth_cameras = false;
  std::string producer = "ngarig sim render";
  // Frame files: "png" (lossless, ~550 KB a 640x480 frame) or "jpg" (what a
  // webcam's MJPEG stream gives; ~10x smaller, used for the committed recorded
  // session in tests/data). Masks stay PNG.
  std::string image_format = "png";
  int jpeg_quality = 90;  // 1..100, for image_format "jpg"
  // false: the session only, as a recorded scan would be (no ground_truth.json, masks or object
  // mesh; session.json's x_sim keeps the rig). The committed recorded session is made so.
  bool ground_truth = true;

  void Check() const;  // throws std::invalid_argument naming the field
};

struct SimSessionResult {
  std::filesystem::path session_json;
  std::filesystem::path ground_truth_json;  // empty when options.ground_truth is false
  int views = 0;
};

// Renders the sweep into `out` (created if missing). `progress(k, views)` is called after each view.
SimSessionResult WriteSimSession(const Renderer& renderer, const std::filesystem::path& out,
                                 const SimSessionOptions& options,
                                 const std::function<void(int, int)>& progress = {});

// The ground truth of one view as JSON text (the "views[k]" object of ground_truth.json).
std::string ViewTruthToJsonText(const ViewTruth& truth, const calib::BoardLayout& layout);

}  // namespace ngarig::sim
