// ngarig sim render: a rendered sweep of the simulated rig as a session folder with its ground truth
// (docs/sim-rig.md).
#include <spdlog/spdlog.h>

#include <fstream>
#include <iostream>

#include "command.h"
#include "ngarig/app/cli.h"
#include "ngarig/util/atomic_write.h"
#include "ngarig/sim/render_session.h"

namespace ngarig::app {
namespace {

struct SimRenderArgs {
  std::string object;           // empty: the rig's object (default: the teapot)
  std::string rig = "default";
  int views = -1;               // -1: the rig's
  double step_deg = -1;         // < 0: the rig's
  std::string out;
  int64_t seed = -1;            // -1: the rig's
  bool background = false;
  bool truth_cameras = false;
  int threads = -1;             // -1: the rig's
  bool noise_free = false;
  std::string write_rig;
  std::string image_format = "png";
  int jpeg_quality = 90;
  bool no_ground_truth = false;
};

int RunSimRender(const SimRenderArgs& a) {
  sim::RigConfig rig = sim::LoadRig(a.rig);
  if (!a.object.empty()) rig.object.mesh = a.object;
  if (a.views > 0) rig.views = a.views;
  if (a.step_deg >= 0) rig.step_deg = a.step_deg;
  if (a.seed >= 0) rig.seed = static_cast<uint64_t>(a.seed);
  if (a.threads >= 0) rig.quality.threads = a.threads;
  if (a.noise_free) rig.sensor.noise = false;
  rig.Check();
  if (!a.write_rig.empty()) {
    util::WriteFileAtomic(a.write_rig, sim::RigToJsonText(rig));
    std::cout << "wrote the rig to " << a.write_rig << "\n";
  }
  if (a.out.empty()) {
    if (a.write_rig.empty()) throw std::invalid_argument("ngarig sim render: give --out SESSION (or --write-rig)");
    return kExitOk;
  }
  sim::SimSessionOptions o;
  o.views = rig.views;
  o.step_deg = rig.step_deg;
  o.seed = rig.seed;
  o.background = a.background;
  o.truth_cameras = a.truth_cameras;
  o.image_format = a.image_format;
  o.jpeg_quality = a.jpeg_quality;
  o.ground_truth = !a.no_ground_truth;
  o.producer = VersionString() + " sim render";
  o.Check();
  spdlog::info("sim render: building the scene ({})", rig.object.mesh);
  auto scene = std::make_shared<const sim::Scene>(rig);
  const sim::Renderer renderer(scene);
  const auto r = sim::WriteSimSession(renderer, a.out, o, [](int k, int n) { spdlog::info("sim render: view {}/{}", k, n); });
  std::cout << "wrote " << r.views << " views to " << a.out << " (" << r.session_json.string()
            << (r.ground_truth_json.empty() ? std::string() : ", " + r.ground_truth_json.string()) << ")\n";
  return kExitOk;
}

}  // namespace

void RegisterSimRenderSubcommand(CLI::App& sim, CommandAction& action) {
  auto args = std::make_shared<SimRenderArgs>();
  auto* cmd = sim.add_subcommand("render", "Render a sweep of the simulated rig into a session with ground truth (docs/sim-rig.md)");
  cmd->add_option("--object", args->object, "object mesh (.ply .obj .stl .off, metres) or 'teapot' (the default)");
  cmd->add_option("--rig", args->rig, "rig file (.json, .yaml) or 'default'")->capture_default_str();
  cmd->add_option("--views", args->views, "views in the sweep (default: the rig's, 20)")->check(CLI::Range(1, 3600));
  cmd->add_option("--step-deg", args->step_deg, "degrees between views (default: the rig's, 18)");
  cmd->add_option("--out", args->out, "the session folder to write");
  cmd->add_option("--seed", args->seed, "sensor noise seed (view k uses seed + k; default: the rig's)")->check(CLI::NonNegativeNumber);
  cmd->add_flag("--background", args->background, "also render the background pass (the empty turntable)");
  cmd->add_flag("--truth-cameras", args->truth_cameras,
                "put the true K, distortion and table_from_camera into each view record of session.json");
  cmd->add_flag("--noise-free", args->noise_free, "no sensor noise");
  cmd->add_option("--threads", args->threads, "render threads (0: all cores; default: the rig's, 1)")->check(CLI::Range(0, 256));
  cmd->add_option("--image-format", args->image_format,
                  "frame files: png (lossless) or jpg (a webcam's MJPEG; ~10x smaller)")
      ->check(CLI::IsMember({"png", "jpg"}))
      ->capture_default_str();
  cmd->add_option("--jpeg-quality", args->jpeg_quality, "JPEG quality for --image-format jpg")
      ->check(CLI::Range(1, 100))
      ->capture_default_str();
  cmd->add_flag("--no-ground-truth", args->no_ground_truth,
                "write the session only, as a recorded scan would be (no ground_truth.json, masks, object mesh)");
  cmd->add_option("--write-rig", args->write_rig, "also write the effective rig as JSON to this file");
  cmd->callback([&action, args] { action = [args] { return RunSimRender(*args); }; });
}

}  // namespace ngarig::app
