// ngarig reconstruct: silhouettes, visual hull (coarse to fine), voxel colouring and a hole-keeping
// mesh (docs/reconstruction.md). Input: a session whose views carry their cameras (a calibrated scan,
// `ngarig sim render --truth-cameras`, an imported data set), or a Middlebury par file (--middlebury).
// Output: SESSION/reconstruction/{masks/, voxels.ply, mesh.ply, quality.json, pictures/}.
#include <spdlog/spdlog.h>

#include <filesystem>
#include <optional>
#include <fstream>
#include <iostream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "command.h"
#include "ngarig/app/stages.h"
#include "parallel_io.h"
#include "ngarig/acquisition/session.h"
#include "ngarig/util/image_write.h"
#include "ngarig/app/cli.h"
#include "ngarig/planner/mesh_io.h"
#include "ngarig/planner/mesh_preview.h"
#include "ngarig/planner/reconstruction_eval.h"
#include "ngarig/planner/middlebury.h"
#include "ngarig/planner/reconstruction.h"
#include "ngarig/planner/reconstruction_io.h"
#include "ngarig/planner/reconstruction_option_table.h"
#include "ngarig/planner/silhouette.h"
#include "ngarig/util/image_read.h"

namespace ngarig::app {
namespace {

namespace fs = std::filesystem;
using planner::CalibratedView;

struct ReconstructArgs {
  std::string session;
  std::string middlebury;
  std::string out;
  std::string truth;
  double voxel_mm = planner::ReconstructionOptions{}.voxel_mm;
  double max_voxel_px = planner::ReconstructionOptions{}.max_voxel_px;
  double threshold = planner::ReconstructionOptions{}.threshold;
  bool adaptive = false;
  double adaptive_gain = planner::ReconstructionOptions{}.adaptive_gain;
  std::string measure = planner::ConsistencyMeasureName(planner::ReconstructionOptions{}.measure);
  double min_support = planner::ReconstructionOptions{}.min_support;
  double close_mm = planner::ReconstructionOptions{}.close_radius_mm;
  bool free_topology = false;
  bool no_self_check = false;
  bool no_silhouette_rule = false;
  bool no_repair = false;
  std::string region;          // "x0,y0,z0,x1,y1,z1", metres
  bool ignore_readme_box = false;
  int max_hole_px = planner::SilhouetteOptions{}.max_hole_px;
  bool hull_only = false;
  bool raw_shading = false;
  std::optional<bool> exclude_highlights;
  std::string surface = "marching-cubes";
  std::string silhouette = "auto";
  int coarse_levels = planner::ReconstructionOptions{}.coarse_levels;
  int min_views = planner::ReconstructionOptions{}.min_views;
  int threads = 0;
  bool no_pictures = false;
  bool all_views = false;
  std::vector<std::string> set;  // KEY=VALUE, any field of the option table
};

// The session's views with their cameras and, when scanned, their background frames.
std::vector<CalibratedView> SessionViews(const fs::path& dir, acq::Session& session) {
  session = acq::LoadSession(dir);
  std::vector<CalibratedView> views;
  struct Files {
    fs::path image, background;  // background empty: none
    std::string image_error, background_error;
  };
  std::vector<Files> files;  // per view, decoded side by side below
  for (const auto& r : session.views) {
    if (r.status != acq::ViewStatus::kOk) {
      spdlog::warn("view {} failed during the scan ({}); reconstructing without it", r.index, r.error);
      continue;
    }
    const std::string field = "session.json: views[" + std::to_string(r.index) + "]";
    if (!r.camera || !r.camera->table_from_camera)
      throw planner::InputError(field + " has no camera (K and table_from_camera): calibrate the session first "
                                "(`ngarig calibrate SESSION`, issue #6), or render it with `ngarig sim render "
                                "--truth-cameras`");
    const auto& K = r.camera->K;
    if (std::abs(K[1]) > 1e-9 || K[3] != 0 || K[6] != 0 || K[7] != 0 || K[8] != 1)
      throw planner::InputError(field + ".camera.K must be [fx 0 cx, 0 fy cy, 0 0 1] (no skew)");
    CalibratedView v;
    v.name = fs::path(r.file).stem().string();
    v.source = r.file;
    v.camera.width_px = r.width_px;
    v.camera.height_px = r.height_px;
    v.camera.fx_px = K[0];
    v.camera.cx_px = K[2];
    v.camera.fy_px = K[4];
    v.camera.cy_px = K[5];
    const auto& d = r.camera->distortion;
    for (std::size_t k = 5; k < d.size(); ++k)
      if (d[k] != 0)
        throw planner::InputError(field + ".camera.distortion: only k1 k2 p1 p2 k3 are supported (coefficient " +
                                  std::to_string(k) + " is not zero)");
    double* dst[5] = {&v.camera.k1, &v.camera.k2, &v.camera.p1, &v.camera.p2, &v.camera.k3};
    for (std::size_t k = 0; k < d.size() && k < 5; ++k) *dst[k] = d[k];
    const auto& p = *r.camera->table_from_camera;
    Eigen::Matrix3d R;
    R << p.R[0], p.R[1], p.R[2], p.R[3], p.R[4], p.R[5], p.R[6], p.R[7], p.R[8];
    v.table_from_camera.linear() = R;
    v.table_from_camera.translation() = Eigen::Vector3d(p.t[0], p.t[1], p.t[2]);
    Files f;
    f.image = acq::ConfinedPath(dir, r.file, field + ".file");
    f.image_error = field + ": cannot decode " + r.file;
    if (const auto* bg = session.Find(acq::Pass::kBackground, r.index); bg && bg->status == acq::ViewStatus::kOk) {
      f.background = acq::ConfinedPath(dir, bg->file, "background");
      f.background_error = "session.json: background view " + std::to_string(r.index) + ": cannot decode " + bg->file;
    }
    files.push_back(std::move(f));
    views.push_back(std::move(v));
  }
  if (views.empty()) throw planner::InputError(dir.string() + ": the session has no usable view");
  ForEachParallel(static_cast<int>(views.size()), [&](int k) {
    views[k].image = util::ReadImage(files[k].image.string(), cv::IMREAD_COLOR);
    if (views[k].image.empty()) throw planner::InputError(files[k].image_error);
    if (!files[k].background.empty()) {
      views[k].background = util::ReadImage(files[k].background.string(), cv::IMREAD_COLOR);
      if (views[k].background.empty()) throw planner::InputError(files[k].background_error);
    }
  });
  return views;
}

ReconstructStageOptions ToStageOptions(const ReconstructArgs& a) {
  ReconstructStageOptions so;
  so.session = a.session;
  so.middlebury = a.middlebury;
  so.out = a.out;
  so.truth = a.truth;
  so.use_readme_box = !a.ignore_readme_box;
  so.all_views = a.all_views;
  so.pictures = !a.no_pictures;
  planner::ReconstructionOptions& o = so.reconstruction;
  o.voxel_mm = a.voxel_mm;
  o.max_voxel_px = a.max_voxel_px;
  o.threshold = a.threshold;
  o.adaptive_threshold = a.adaptive;
  o.adaptive_gain = a.adaptive_gain;
  o.measure = planner::ConsistencyMeasureFromName(a.measure);
  o.min_support = a.min_support;
  o.close_radius_mm = a.close_mm;
  o.preserve_topology = !a.free_topology;
  o.self_check = !a.no_self_check;
  o.silhouette_rule = !a.no_silhouette_rule;
  o.repair_silhouettes = !a.no_repair;
  o.silhouette.max_hole_px = a.max_hole_px;
  if (!a.region.empty()) {
    std::vector<double> v;
    std::stringstream in(a.region);
    for (std::string tok; std::getline(in, tok, ',');) {
      try {
        std::size_t used = 0;
        v.push_back(std::stod(tok, &used));
        if (used != tok.size()) throw std::invalid_argument(tok);
      } catch (const std::exception&) {
        throw std::invalid_argument("--region: '" + tok + "' is not a number (give x0,y0,z0,x1,y1,z1 in metres)");
      }
    }
    if (v.size() != 6 || !(v[3] > v[0] && v[4] > v[1] && v[5] > v[2]))
      throw std::invalid_argument("--region: give six numbers x0,y0,z0,x1,y1,z1 (metres) with x1 > x0, y1 > y0, z1 > z0");
    o.region = Eigen::AlignedBox3d(Eigen::Vector3d(v[0], v[1], v[2]), Eigen::Vector3d(v[3], v[4], v[5]));
  }
  o.colouring = !a.hull_only;
  o.normalise_shading = !a.raw_shading;
  if (a.exclude_highlights) o.exclude_highlights = *a.exclude_highlights;
  o.surface = planner::SurfaceMethodFromName(a.surface);
  o.silhouette.method = planner::SilhouetteMethodFromName(a.silhouette);
  o.coarse_levels = a.coarse_levels;
  o.min_views = a.min_views;
  o.threads = a.threads;
  for (const std::string& kv : a.set) {
    const auto eq = kv.find('=');
    if (eq == std::string::npos || eq == 0)
      throw std::invalid_argument("--set " + kv + ": write KEY=VALUE (e.g. --set silhouette_min_blob_px=80)");
    planner::SetReconstructionOption(o, kv.substr(0, eq), kv.substr(eq + 1));
  }
  return so;
}

// The views to reconstruct and where the results go: a Middlebury set (its world frame has no plate; its
// README's box is the region) or a session's calibrated views. `o` takes what the input implies.
struct ReconstructInput {
  std::vector<CalibratedView> views;
  acq::Session session;  // a session's (to record the products in)
  fs::path out;
};

ReconstructInput LoadReconstructInput(const ReconstructStageOptions& so, planner::ReconstructionOptions& o) {
  ReconstructInput in;
  if (so.middlebury.empty()) {
    in.views = SessionViews(so.session, in.session);
    in.out = so.out.empty() ? so.session / "reconstruction" : so.out;
    return in;
  }
  if (so.out.empty()) throw std::invalid_argument("ngarig reconstruct --middlebury: give --out DIR for the results");
  planner::MiddleburySet set = planner::LoadMiddleburySet(so.middlebury, so.all_views, so.use_readme_box);
  if (!set.good_list.empty())
    for (const auto& name : set.left_out)
      spdlog::info("{}: not in {} (the data set's list of good silhouettes): left out", name, set.good_list);
  in.views = std::move(set.views);
  o.ground_plane = false;  // the data set's world frame has no turntable plate
  if (o.region.isEmpty() && set.region) {
    // The README's tight bounding box, padded: the region searched and the silhouettes' limit.
    o.region = *set.region;
    spdlog::info("region: the data set's bounding box (README.txt) padded by 3 mm");
  }
  if (o.silhouette.method == planner::SilhouetteMethod::kAuto) o.silhouette.method = planner::SilhouetteMethod::kDarkThreshold;
  in.out = so.out;
  return in;
}

// The result against a true mesh when there is one (--truth, or a simulated session's), and the
// silhouettes against a simulated session's true masks.
struct TruthComparison {
  std::optional<planner::Evaluation> eval;
  planner::TriangleMesh mesh;
  std::vector<planner::ObservingCamera> cameras;
};

void CompareSilhouettesWithTrueMasks(const fs::path& session, const std::vector<CalibratedView>& views,
                                     const planner::ReconstructionResult& r, TruthComparison& c) {
  const fs::path gt = session / "ground_truth" / "masks";
  if (session.empty() || !fs::exists(gt)) return;
  double sum = 0, mn = 1;
  int n = 0;
  for (std::size_t i = 0; i < views.size(); ++i) {
    const cv::Mat m = util::ReadImage((gt / (views[i].name + ".png")).string(), cv::IMREAD_GRAYSCALE);
    if (m.empty() || m.size() != r.masks[i].size()) continue;
    const double iou = planner::MaskIoU(m, r.masks[i]);
    sum += iou;
    mn = std::min(mn, iou);
    ++n;
  }
  if (!n) return;
  spdlog::info("silhouettes against the true masks: IoU mean {:.4f}, min {:.4f} ({} views)", sum / n, mn, n);
  if (!c.eval) c.eval = planner::Evaluation{};
  c.eval->silhouette_iou_mean = sum / n;
  c.eval->silhouette_iou_min = mn;
  c.eval->silhouette_views = n;
}

TruthComparison CompareWithTruth(const ReconstructStageOptions& so, const std::vector<CalibratedView>& views,
                                 const planner::ReconstructionResult& r) {
  TruthComparison c;
  for (const auto& v : views) c.cameras.push_back({v.camera, v.table_from_camera});
  fs::path truth = so.truth;
  if (truth.empty() && !so.session.empty() && fs::exists(so.session / "ground_truth" / "object.ply"))
    truth = so.session / "ground_truth" / "object.ply";
  if (!truth.empty()) {
    c.mesh = planner::LoadMesh(truth);
    c.eval = planner::EvaluateAgainstTruth(r.mesh, c.mesh, c.cameras);
    const planner::Evaluation& e = *c.eval;
    spdlog::info("against the truth ({}): accuracy p90 {:.2f} mm, completeness (2 mm) {:.1f} %, volume IoU {:.3f}",
                 truth.string(), e.accuracy_p90_m * 1e3, e.completeness * 100, e.volume_iou);
    spdlog::info("on the observed surface ({:.1f} % of the truth's area, seen by >= {} views): accuracy p90 {:.2f} mm, "
                 "completeness (2 mm) {:.1f} %",
                 e.observed_fraction * 100, e.observed_min_views, e.observed_accuracy_p90_m * 1e3,
                 e.observed_completeness * 100);
  }
  CompareSilhouettesWithTrueMasks(so.session, views, r, c);
  return c;
}

void PrintReconstruction(const fs::path& out, const planner::ReconstructionResult& r,
                         const std::optional<planner::Evaluation>& eval) {
  const auto& t = r.topology;
  std::cout << "wrote " << (out / "mesh.ply").string() << ": " << t.vertices << " vertices, " << t.faces << " faces, "
            << t.components << " component(s), genus " << t.genus << ", " << t.boundary_edges << " boundary edges, "
            << (t.closed && t.manifold && t.oriented ? "closed 2-manifold" : "NOT a closed 2-manifold") << "\n"
            << "reprojection IoU against the silhouettes: mean " << r.mean_reprojection_iou << ", min "
            << r.min_reprojection_iou << "; " << r.timings.total << " s\n";
  if (eval && eval->against_mesh)
    std::cout << "against the truth: accuracy p90 " << eval->accuracy_p90_m * 1e3 << " mm, completeness "
              << eval->completeness * 100 << " % within 2 mm, volume IoU " << eval->volume_iou << "\n"
              << "on the observed surface (" << eval->observed_fraction * 100 << " % of the truth, seen by >= "
              << eval->observed_min_views << " views): accuracy p90 " << eval->observed_accuracy_p90_m * 1e3
              << " mm, completeness " << eval->observed_completeness * 100 << " % within 2 mm\n";
  if (r.self_check.degraded())
    std::cout << "DEGRADED: " << r.self_check.reason << (r.self_check.fell_back ? "; mesh.ply is the visual hull" : "")
              << " (exit 4; quality.json \"status\": \"degraded\")\n";
}

}  // namespace

int RunReconstructStage(const ReconstructStageOptions& so) {
  if (so.session.empty() == so.middlebury.empty())
    throw std::invalid_argument("ngarig reconstruct: give a SESSION folder or --middlebury PAR_FILE (one of them)");
  planner::ReconstructionOptions o = so.reconstruction;
  o.Check();  // bad options are reported before any file is read
  ReconstructInput in = LoadReconstructInput(so, o);
  o.Check();
  const auto& views = in.views;
  spdlog::info("reconstruct: {} views, {} mm voxels, silhouettes '{}', {}", views.size(), planner::EffectiveVoxelMm(views, o),
               planner::SilhouetteMethodName(planner::ResolveSilhouetteMethod(views, o.silhouette.method)),
               o.colouring ? fmt::format("voxel colouring (threshold {})", o.threshold) : std::string("visual hull only"));
  const planner::ReconstructionResult r = planner::Reconstruct(views, o);
  const TruthComparison truth = CompareWithTruth(so, views, r);

  planner::OutputOptions oo;
  oo.pictures = so.pictures;
  planner::WriteReconstruction(in.out, r, views, o, oo, truth.eval ? &*truth.eval : nullptr);
  if (oo.pictures && !truth.mesh.faces.empty()) {
    // Where the reconstruction misses the truth: green within 2 mm, yellow to red beyond, dark blue
    // where no two views see the truth.
    const cv::Mat map = planner::RenderThreeViews(
        planner::TruthErrorMap(r.mesh, truth.mesh, truth.cameras), 420,
        "truth vs reconstruction: green <= 2 mm, yellow 4 mm, red >= 6 mm, blue unobserved");
    util::WriteImage(in.out / "pictures" / "truth_error.png", map);
  }
  if (!so.session.empty()) {
    const fs::path rel = fs::relative(in.out, so.session);
    if (!rel.empty() && rel.native()[0] != '.') {
      in.session.products["reconstruction_mesh"] = (rel / "mesh.ply").generic_string();
      in.session.products["reconstruction_quality"] = (rel / "quality.json").generic_string();
      acq::SaveSession(in.session, so.session);
    }
  }
  PrintReconstruction(in.out, r, truth.eval);
  return r.self_check.degraded() ? kExitDegraded : kExitOk;
}

namespace {

CLI::App* AddReconstructCommand(CLI::App& app, const std::shared_ptr<ReconstructArgs>& a) {
  auto* cmd = app.add_subcommand("reconstruct", "Reconstruct the object (silhouettes, voxel colouring) and write mesh.ply");
  cmd->add_option("SESSION", a->session, "session folder whose views carry their cameras");
  cmd->add_option("--middlebury", a->middlebury, "a Middlebury *_par.txt file instead of a session (needs --out)");
  cmd->add_option("--out", a->out, "output folder (default SESSION/reconstruction)");
  cmd->add_option("--voxel-mm", a->voxel_mm, "finest voxel edge, millimetres")->capture_default_str();
  cmd->add_option("--max-voxel-px", a->max_voxel_px,
                  "make the voxels finer than --voxel-mm where they would project to more than this many pixels in "
                  "the typical view (0: off)")
      ->capture_default_str();
  cmd->add_option("--threshold", a->threshold, "colour consistency threshold: dR+dG+dB, 8-bit levels")->capture_default_str();
  cmd->add_flag("--adaptive", a->adaptive, "adaptive threshold: + gain x the footprints' own texture");
  cmd->add_option("--adaptive-gain", a->adaptive_gain, "weight of the texture term of --adaptive")->capture_default_str();
  cmd->add_option("--measure", a->measure, "what eq. (4) is taken over: pixels (the paper), view-means, robust")->capture_default_str();
  cmd->add_option("--min-support", a->min_support, "carve an inconsistent voxel only if this fraction of its neighbours is inconsistent too")->capture_default_str();
  cmd->add_option("--region", a->region,
                  "the box the object lies in, x0,y0,z0,x1,y1,z1 in metres (views' frame): searched for the hull, and "
                  "silhouettes are cleared outside its projection (default: found from the cameras; Middlebury: "
                  "README.txt's bounding box)");
  cmd->add_option("--max-hole-px", a->max_hole_px,
                  "silhouettes: holes smaller than this are filled, pixels (the handle's hole is larger)")
      ->capture_default_str();
  cmd->add_flag("--ignore-readme-box", a->ignore_readme_box, "Middlebury: do not use README.txt's bounding box");
  cmd->add_flag("--no-preserve-topology", a->free_topology,
                "let carving and closing change the visual hull's topology (the paper: every inconsistent voxel goes)");
  cmd->add_flag("--no-self-check", a->no_self_check,
                "keep the coloured result even where it is worse than its visual hull (the self-check still says so)");
  cmd->add_flag("--no-repair", a->no_repair,
                "do not fill the silhouette pixels one view misses and the other views see as object");
  cmd->add_flag("--no-silhouette-rule", a->no_silhouette_rule,
                "let carving remove the last voxel a silhouette pixel's ray crosses (the paper)");
  cmd->add_option("--close-mm", a->close_mm, "after carving, close pits narrower than a ball of this radius, millimetres (0: none)")->capture_default_str();
  cmd->add_flag("--hull-only", a->hull_only, "the visual hull only (no voxel colouring)");
  cmd->add_flag("--raw-shading", a->raw_shading, "compare raw RGB (the paper) instead of brightness-normalised colours");
  cmd->add_flag_callback("--exclude-highlights", [a] { a->exclude_highlights = true; },
                         "leave views that see a specular highlight on a voxel out of its test");
  cmd->add_flag_callback("--keep-highlights", [a] { a->exclude_highlights = false; },
                         "test every view, highlights included");
  cmd->add_option("--surface", a->surface, "marching-cubes (keeps holes) or convex-hull (the paper's Delaunay)")->capture_default_str();
  cmd->add_option("--silhouette", a->silhouette, "auto, background, predicted (no background pass), colour-model, dark (Middlebury recipe), given")->capture_default_str();
  cmd->add_option("--coarse-levels", a->coarse_levels, "coarse-to-fine levels above the finest (0: the plain pass)")->capture_default_str();
  cmd->add_option("--min-views", a->min_views, "views a voxel must lie in to be kept")->capture_default_str();
  cmd->add_option("--truth", a->truth, "a true mesh to measure the result against (default: SESSION/ground_truth/object.ply)");
  cmd->add_option("--threads", a->threads, "worker threads (0: all cores)")->capture_default_str();
  cmd->add_flag("--no-pictures", a->no_pictures, "skip the pictures");
  cmd->add_flag("--all-views", a->all_views, "Middlebury: use every view, not only the data set's good-silhouette list");
  cmd->add_option("--set", a->set,
                  "any reconstruction option by its rig.yaml key, KEY=VALUE (repeatable; `ngarig config init` lists "
                  "them), applied after the flags above");
  return cmd;
}

}  // namespace

void RegisterReconstructCommand(CLI::App& app, CommandAction& action) {
  auto a = std::make_shared<ReconstructArgs>();
  CLI::App* cmd = AddReconstructCommand(app, a);
  cmd->callback([&action, a] { action = [a] { return RunReconstructStage(ToStageOptions(*a)); }; });
}

ReconstructStageOptions ParseReconstructCommand(const std::vector<std::string>& args) {
  CLI::App app{"ngarig"};
  auto a = std::make_shared<ReconstructArgs>();
  AddReconstructCommand(app, a);
  ParseStageArgs(app, args);
  return ToStageOptions(*a);
}

std::vector<std::string> ReconstructStageCommand(const ReconstructStageOptions& so) {
  const planner::ReconstructionOptions d, &o = so.reconstruction;
  std::vector<std::string> v = {"ngarig", "reconstruct"};
  if (!so.session.empty()) v.push_back(so.session.string());
  if (!so.middlebury.empty()) v.insert(v.end(), {"--middlebury", so.middlebury});
  if (!so.out.empty()) v.insert(v.end(), {"--out", so.out.string()});
  if (!so.truth.empty()) v.insert(v.end(), {"--truth", so.truth.string()});
  auto number = [&v](const char* flag, double value, double def) {
    if (value != def) v.insert(v.end(), {flag, CliNumber(value)});
  };
  auto on = [&v](const char* flag, bool when) {
    if (when) v.emplace_back(flag);
  };
  number("--voxel-mm", o.voxel_mm, d.voxel_mm);
  number("--max-voxel-px", o.max_voxel_px, d.max_voxel_px);
  number("--threshold", o.threshold, d.threshold);
  on("--adaptive", o.adaptive_threshold);
  number("--adaptive-gain", o.adaptive_gain, d.adaptive_gain);
  if (o.measure != d.measure) v.insert(v.end(), {"--measure", planner::ConsistencyMeasureName(o.measure)});
  number("--min-support", o.min_support, d.min_support);
  number("--close-mm", o.close_radius_mm, d.close_radius_mm);
  on("--no-preserve-topology", !o.preserve_topology);
  on("--no-self-check", !o.self_check);
  on("--no-silhouette-rule", !o.silhouette_rule);
  on("--no-repair", !o.repair_silhouettes);
  number("--max-hole-px", o.silhouette.max_hole_px, d.silhouette.max_hole_px);
  if (!o.region.isEmpty())
    v.insert(v.end(), {"--region", fmt::format("{},{},{},{},{},{}", CliNumber(o.region.min().x()), CliNumber(o.region.min().y()),
                                               CliNumber(o.region.min().z()), CliNumber(o.region.max().x()),
                                               CliNumber(o.region.max().y()), CliNumber(o.region.max().z()))});
  on("--hull-only", !o.colouring);
  on("--raw-shading", !o.normalise_shading);
  if (o.exclude_highlights != d.exclude_highlights)
    v.emplace_back(o.exclude_highlights ? "--exclude-highlights" : "--keep-highlights");
  if (o.surface != d.surface) v.insert(v.end(), {"--surface", planner::SurfaceMethodName(o.surface)});
  if (o.silhouette.method != d.silhouette.method)
    v.insert(v.end(), {"--silhouette", planner::SilhouetteMethodName(o.silhouette.method)});
  number("--coarse-levels", o.coarse_levels, d.coarse_levels);
  number("--min-views", o.min_views, d.min_views);
  number("--threads", o.threads, d.threads);
  on("--ignore-readme-box", !so.use_readme_box);
  on("--all-views", so.all_views);
  on("--no-pictures", !so.pictures);
  // Whatever the flags above do not reach, by its key: the line then reads back into every field.
  const planner::ReconstructionOptions by_flags = ParseReconstructCommand({v.begin() + 1, v.end()}).reconstruction;
  for (const auto& f : planner::ReconstructionOptionFields())
    if (f.get(by_flags) != f.get(o)) v.insert(v.end(), {"--set", f.key + "=" + f.get(o)});
  return v;
}

}  // namespace ngarig::app
