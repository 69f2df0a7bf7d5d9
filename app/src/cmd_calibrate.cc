// ngarig calibrate: camera intrinsics, the rotation axis and every view's pose from the AprilTag boards in
// a session's frames (docs/calibration.md).
//
//   ngarig calibrate SESSION [--layout FILE] [--out DIR] [detector / solver options]
//   ngarig calibrate intrinsics IMAGES... (--layout FILE | --chessboard 9x6 --square-mm 25) --out DIR
//   ngarig calibrate detect IMAGES... [--layout FILE] [--out detections.json] [--pictures DIR]
#include <spdlog/spdlog.h>

#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <optional>
#include <opencv2/imgcodecs.hpp>

#include "calibrate_stage.h"
#include "command.h"
#include "ngarig/app/cli.h"
#include "ngarig/util/image_write.h"
#include "ngarig/util/atomic_write.h"
#include "ngarig/acquisition/file_system.h"
#include "ngarig/calib/calib_output.h"
#include "ngarig/calib/option_table.h"
#include "ngarig/util/image_read.h"

namespace ngarig::app {
namespace {

namespace fs = std::filesystem;

struct CalibrateArgs {
  std::string session;
  CalibrateStageOptions stage;
  bool no_pictures = false;
  // intrinsics
  std::vector<std::string> images;
  std::string layout;
  std::string chessboard;  // "9x6"
  double square_mm = 25;
  std::string out;
  // detect
  std::string family = "tag36h11";
  std::string pictures_dir;
  std::vector<std::string> set;  // --set KEY=VALUE (calib/option_table.h)
};

// --set KEY=VALUE: any detector_* or calibration key of the tables (rig.yaml's calibration keys); the
// flags above set the same fields. detect takes the detector's keys only. Then both structs checked.
void ApplySets(CalibrateArgs& a, bool detector_only) {
  for (const std::string& kv : a.set) {
    const auto eq = kv.find('=');
    if (eq == std::string::npos || eq == 0)
      throw util::InputError("--set " + kv + ": write KEY=VALUE (e.g. --set outlier_px=2)");
    const std::string key = kv.substr(0, eq), value = kv.substr(eq + 1);
    const bool detector_key = util::FindOption(calib::DetectorOptionFields(), key) != nullptr;
    if (detector_only && !detector_key && util::FindOption(calib::CalibrationOptionFields(), key))
      throw util::InputError("--set " + kv + ": calibrate detect takes the detector's keys only (" +
                       util::OptionKeys(calib::DetectorOptionFields()) + ")");
    if (detector_only && key == "detector_family")
      throw util::InputError("--set " + kv + ": calibrate detect takes the family as --family (or from --layout)");
    bool known = false;
    try {
      known = calib::SetCalibrationKey(a.stage.detector, a.stage.calibration, key, value);
    } catch (const util::InputError& e) {
      throw util::InputError("--set " + kv + ": " + e.what());
    }
    if (!known) throw util::InputError("--set " + kv + ": no option '" + key + "' (known: " + calib::CalibrationKeys() + ")");
  }
  a.stage.detector.Check();
  a.stage.calibration.Check();
}

void AddDetectorOptions(CLI::App* cmd, CalibrateArgs& a) {
  auto& d = a.stage.detector;
  cmd->add_option("--decimation", d.decimation, "apriltag quad_decimate, 1..8")->capture_default_str();
  cmd->add_option("--sigma-px", d.sigma_px, "apriltag quad_sigma, px")->capture_default_str();
  cmd->add_option("--detector-threads", d.threads, "apriltag threads")->capture_default_str();
  cmd->add_option("--max-hamming", d.max_hamming, "bit errors corrected, 0..2")->capture_default_str();
  cmd->add_flag("!--no-refine-edges", d.refine_edges, "apriltag refine_edges off");
  cmd->add_option_function<std::string>(
         "--detect-image", [&d](const std::string& v) { d.image = calib::DetectImageFromName(v); },
         "the image apriltag decodes: both (default: the sRGB-linearised and the raw one, merged per tag), linearised, raw")
      ->check(CLI::IsMember({"both", "linearised", "raw"}));
  cmd->add_flag_callback("--no-linearise", [&d] { d.image = calib::DetectImage::kRaw; },
                         "the same as --detect-image raw");
  cmd->add_option("--max-variant-difference-px", d.max_variant_difference_px,
                  "--detect-image both: a tag whose two decodings differ more is rejected, px")
      ->capture_default_str();
  cmd->add_flag("!--no-refit-edges", d.refit_edges, "keep apriltag's corners (default: each tag's edges refitted)");
  cmd->add_flag("--subpix", d.subpix, "cv::cornerSubPix on the tag corners");
  cmd->add_option("--set", a.set,
                  "any calibration or detector_* option by its rig.yaml key, KEY=VALUE (docs/calibration.md, "
                  "`ngarig config init`), e.g. --set outlier_px=2; repeatable");
}

void AddCommonOptions(CLI::App* cmd, CalibrateArgs& a) {
  auto& c = a.stage.calibration;
  AddDetectorOptions(cmd, a);
  cmd->add_flag("!--no-refit-with-camera", c.refit_with_camera,
                "one solve only (default: the tags' edges refitted through the first solve's distortion, then a second)");
  cmd->add_flag("--signed-jpeg-edges", c.signed_edges_on_jpeg,
                "the refit pass counts JPEG frames' edge gradient with its sign (their ringing; helps long lenses, "
                "hurts wide ones: docs/calibration.md)");
  cmd->add_flag("--refine-boards", c.refine_boards, "always refine the boards' poses on the plate (default: when the check finds one off)");
  cmd->add_flag("!--no-board-check", c.check_boards, "hold the boards at the layout file's poses, unchecked");
  cmd->add_flag("--fix-aspect", c.fix_aspect, "fx = fy");
  cmd->add_flag("!--free-k3", c.fix_k3, "estimate k3 too (default: k3 = 0)");
  cmd->add_flag("--fix-tangential", c.fix_tangential, "p1 = p2 = 0");
  cmd->add_option("--huber-px", c.huber_px, "Huber loss scale, px (0: plain least squares)")->capture_default_str();
  cmd->add_option("--min-views", c.min_views, "fewer usable views is an error")->capture_default_str();
  cmd->add_option("--missed-step-deg", c.missed_step_deg, "flag a step off the commanded one by more, deg")->capture_default_str();
  cmd->add_flag("--no-pictures", a.no_pictures, "skip the pictures");
}

void PrintSummary(const calib::CameraIntrinsics& K, const calib::IntrinsicsSigma& s, double rms, int views,
                  const calib::CrossValidation& cv, const std::vector<std::string>& warnings) {
  std::cout << fmt::format("fx {:.2f} +- {:.2f}  fy {:.2f} +- {:.2f}  cx {:.2f} +- {:.2f}  cy {:.2f} +- {:.2f} px\n",
                           K.fx_px, s.fx_px, K.fy_px, s.fy_px, K.cx_px, s.cx_px, K.cy_px, s.cy_px)
            << fmt::format("k1 {:.5f} k2 {:.5f} p1 {:.6f} p2 {:.6f} k3 {:.5f}\n", K.k1, K.k2, K.p1, K.p2, K.k3)
            << fmt::format("RMS {:.3f} px over {} views", rms, views);
  if (cv.done) std::cout << fmt::format("; cross-validation (two halves) {:.3f} px RMS, {:.3f} px max", cv.rms_px, cv.max_px);
  std::cout << "\n";
  for (const auto& w : warnings) std::cout << "warning: " << w << "\n";
}

// The session command's stage options from its arguments (--set applied, both structs checked).
CalibrateStageOptions SessionStageOptions(CalibrateArgs& a) {
  if (a.session.empty()) throw std::invalid_argument("ngarig calibrate: give SESSION (or 'calibrate intrinsics IMAGES...')");
  ApplySets(a, false);
  a.stage.pictures = !a.no_pictures;
  if (!a.layout.empty()) a.stage.layout = a.layout;
  if (!a.out.empty()) a.stage.out = a.out;
  return a.stage;
}

int RunCalibrateSession(CalibrateArgs& a) { return RunCalibrateStage(a.session, SessionStageOptions(a)); }

}  // namespace

int RunCalibrateStage(const fs::path& session, const CalibrateStageOptions& options) {
  const CalibrateStageResult r = CalibrateSession(session, options);
  const auto& c = r.result.calibration;
  std::cout << "layout: " << r.layout_source << "\n";
  PrintSummary(c.camera, c.sigma, c.rms_px, c.views_used, c.cross_validation, c.warnings);
  std::cout << fmt::format("axis {:.4f} deg from the layout's z (+- {:.4f} deg)\n",
                           std::acos(std::min(1.0, c.axis_in_layout.z())) * 180 / M_PI, c.axis_sigma_deg);
  std::cout << "view  commanded  estimated   error    step err  rms px\n";
  for (const auto& v : c.views) {
    if (!v.used) {
      std::cout << fmt::format("{:4d}  {:9.3f}  excluded: {}\n", v.index, v.commanded_deg, v.excluded);
      continue;
    }
    std::cout << fmt::format("{:4d}  {:9.3f}  {:9.3f}  {:+7.3f}  {:+8.3f}  {:6.3f}{}\n", v.index, v.commanded_deg,
                             v.angle_deg, v.angle_error_deg, v.step_error_deg, v.rms_px, v.missed_step ? "  MISSED STEP?" : "");
  }
  std::cout << fmt::format("detection {:.3f} s, calibration {:.3f} s; wrote {}\n", r.result.detect_s, r.result.solve_s,
                           r.out_dir.string());
  return kExitOk;
}

namespace {

// The target `calibrate intrinsics` looks for: a tag layout (--layout) or a chessboard (--chessboard).
struct IntrinsicsTarget {
  std::optional<calib::BoardLayout> layout;
  std::unique_ptr<calib::TagDetector> det;  // not movable itself
  calib::ChessboardTarget chessboard;
};

IntrinsicsTarget IntrinsicsTargetFor(CalibrateArgs& a) {
  IntrinsicsTarget t;
  if (!a.layout.empty()) {
    t.layout = calib::LoadBoardLayout(a.layout);
    a.stage.detector.family = t.layout->family;
    t.det = std::make_unique<calib::TagDetector>(a.stage.detector);
    return t;
  }
  int cols = 0, rows = 0;
  if (std::sscanf(a.chessboard.c_str(), "%dx%d", &cols, &rows) != 2)
    throw std::invalid_argument("--chessboard must be COLSxROWS (inner corners), e.g. 9x6");
  t.chessboard.cols = cols;
  t.chessboard.rows = rows;
  t.chessboard.square_m = a.square_mm / 1000;
  t.chessboard.Check();
  return t;
}

// Every image read (all of one size) and its target points found.
struct IntrinsicsInput {
  std::vector<calib::IntrinsicsView> views;
  std::vector<std::vector<calib::Correspondence>> board_pts;
  std::vector<cv::Mat> images;
  int w = 0, h = 0;
};

IntrinsicsInput ReadIntrinsicsImages(const CalibrateArgs& a, const IntrinsicsTarget& t) {
  IntrinsicsInput in;
  for (const auto& file : a.images) {
    cv::Mat img = util::ReadImage(file, cv::IMREAD_UNCHANGED);
    if (img.empty()) throw std::invalid_argument("cannot read image " + file);
    if (in.w == 0) {
      in.w = img.cols;
      in.h = img.rows;
    } else if (img.cols != in.w || img.rows != in.h) {
      throw std::invalid_argument(file + " is " + std::to_string(img.cols) + "x" + std::to_string(img.rows) +
                                  ", the first image is " + std::to_string(in.w) + "x" + std::to_string(in.h));
    }
    calib::IntrinsicsView v;
    v.name = fs::path(file).filename().string();
    if (t.layout) {
      const calib::FrameTags ft = calib::FilterForLayout(t.det->Detect(img), *t.layout, in.w, in.h, a.stage.border_px);
      for (const auto& m : ft.warnings) spdlog::warn("{}: {}", v.name, m);
      v.points = calib::TagCorrespondences(ft, *t.layout, false);
      in.board_pts.push_back(calib::TagCorrespondences(ft, *t.layout, true));
    } else if (auto pts = calib::DetectChessboard(img, t.chessboard)) {
      v.points = *pts;
      in.board_pts.emplace_back();
    } else {
      in.board_pts.emplace_back();
    }
    in.views.push_back(v);
    in.images.push_back(img);
  }
  return in;
}

// pictures/reprojection_<image>.png per used view and pictures/errors.png.
void DrawIntrinsicsPictures(const fs::path& out, const calib::IntrinsicsCalibration& c, const std::vector<cv::Mat>& images) {
  fs::create_directories(out / "pictures");
  std::vector<std::string> labels;
  std::vector<double> rms, mx;
  for (std::size_t i = 0; i < c.views.size() && i < images.size(); ++i) {
    const auto& v = c.views[i];
    if (!v.used) continue;
    util::WriteImage(out / "pictures" / ("reprojection_" + fs::path(v.name).stem().string() + ".png"),
                     calib::DrawReprojection(images[i], v.residuals, v.name));
    labels.push_back(fs::path(v.name).stem().string());
    rms.push_back(v.rms_px);
    mx.push_back(v.max_px);
  }
  util::WriteImage(out / "pictures" / "errors.png", calib::DrawErrorPlot(labels, rms, mx));
}

int RunCalibrateIntrinsics(CalibrateArgs& a) {
  if (a.images.empty()) throw std::invalid_argument("ngarig calibrate intrinsics: give the images");
  ApplySets(a, false);
  if (a.layout.empty() == a.chessboard.empty())
    throw std::invalid_argument("ngarig calibrate intrinsics: give either --layout FILE or --chessboard COLSxROWS");
  if (a.out.empty()) throw std::invalid_argument("ngarig calibrate intrinsics: give --out DIR");
  const IntrinsicsTarget target = IntrinsicsTargetFor(a);
  const IntrinsicsInput in = ReadIntrinsicsImages(a, target);
  const calib::IntrinsicsCalibration c = calib::CalibrateIntrinsics(in.w, in.h, in.views, a.stage.calibration, in.board_pts);
  const fs::path out = a.out;
  fs::create_directories(out);
  std::vector<double> per_view;
  for (const auto& v : c.views)
    if (v.used) per_view.push_back(v.rms_px);
  calib::WriteOpenCvCameraYaml(out / "camera.yaml", c.camera, c.rms_px, per_view, a.stage.calibration.fix_aspect);
  calib::WriteRosCameraInfo(out / "camera_info.yaml", c.camera);
  util::WriteFileAtomic(out / "calibration.json", calib::IntrinsicsCalibrationJson(c));
  if (!a.no_pictures) DrawIntrinsicsPictures(out, c, in.images);
  PrintSummary(c.camera, c.sigma, c.rms_px, c.views_used, c.cross_validation, c.warnings);
  for (const auto& v : c.views)
    std::cout << fmt::format("  {:20s} {}\n", v.name, v.used ? fmt::format("{} corners, RMS {:.3f} px", v.corners, v.rms_px)
                                                              : "excluded: " + v.excluded);
  std::cout << "wrote " << out.string() << "\n";
  return kExitOk;
}

// ngarig calibrate detect IMAGES...: what the detector finds in each photo, printed and written as
// detections.json (the same format as a calibration's); with --layout, each tag's verdict for that layout.
int RunCalibrateDetect(CalibrateArgs& a) {
  if (a.images.empty()) throw std::invalid_argument("ngarig calibrate detect: give the images");
  ApplySets(a, true);
  std::optional<calib::BoardLayout> layout;
  if (!a.layout.empty()) {
    layout = calib::LoadBoardLayout(a.layout);
    a.stage.detector.family = layout->family;
  } else {
    a.stage.detector.family = calib::TagFamilyFromName(a.family);
  }
  const calib::TagDetector det(a.stage.detector);
  std::vector<calib::PhotoDetections> photos;
  if (!a.pictures_dir.empty()) fs::create_directories(a.pictures_dir);
  int total = 0;
  for (const auto& file : a.images) {
    const cv::Mat img = util::ReadImage(file, cv::IMREAD_UNCHANGED);
    if (img.empty()) throw std::invalid_argument("cannot read image " + file);
    calib::PhotoDetections p;
    p.file = file;
    p.width_px = img.cols;
    p.height_px = img.rows;
    try {
      p.found = det.Detect(img);
    } catch (const calib::InputError& e) {
      throw calib::InputError(file + ": " + e.what());
    }
    std::vector<calib::TagVerdict> verdicts;
    if (layout) {
      p.filtered = calib::FilterForLayout(p.found, *layout, img.cols, img.rows, a.stage.border_px);
      verdicts = p.filtered->verdicts;
    } else {
      for (const auto& t : p.found) verdicts.push_back({t, -1, !t.inconsistent, t.inconsistent ? "inconsistent" : ""});
    }
    total += static_cast<int>(p.found.size());
    std::cout << fmt::format("{}: {} tags", file, p.found.size());
    if (p.filtered) std::cout << fmt::format(", {} kept for the layout", p.filtered->tags.size());
    std::cout << "\n  id   centre (px)        margin  ham  image       status\n";
    for (const auto& v : verdicts) {
      const Eigen::Vector2d m = v.tag.Centre();
      std::cout << fmt::format("  {:4d} ({:7.2f}, {:7.2f})  {:6.1f}  {:3d}  {:10s}  {}\n", v.tag.id, m.x(), m.y(),
                               v.tag.decision_margin, v.tag.hamming, calib::DetectImageName(v.tag.found_in),
                               v.kept ? (layout ? "kept" : "found") : "rejected: " + v.reason);
    }
    if (!a.pictures_dir.empty())
      util::WriteImage(fs::path(a.pictures_dir) / ("detections_" + fs::path(file).stem().string() + ".png"),
                       calib::DrawDetections(img, verdicts, fs::path(file).filename().string()));
    photos.push_back(std::move(p));
  }
  const fs::path out = a.out.empty() ? fs::path("detections.json") : fs::path(a.out);
  if (out.has_parent_path()) fs::create_directories(out.parent_path());
  acq::PosixFileSystem().WriteFileAtomic(out, calib::PhotoDetectionsJson(photos, layout ? &*layout : nullptr, a.layout,
                                                                         a.stage.detector));
  std::cout << fmt::format("{} tags in {} images; wrote {}\n", total, a.images.size(), out.string());
  return kExitOk;
}

}  // namespace

namespace {

struct CalibrateCommands {
  CLI::App* session;
  CLI::App* intrinsics;
  CLI::App* detect;
};

// The calibrate command and its two subcommands, their options bound to `a`.
CalibrateCommands AddCalibrateCommand(CLI::App& app, const std::shared_ptr<CalibrateArgs>& a) {
  auto* cmd = app.add_subcommand("calibrate", "Calibrate from the AprilTag boards in a session's frames; also `calibrate intrinsics`, `calibrate detect` (docs/calibration.md)");
  cmd->add_option("SESSION", a->session, "session folder");
  cmd->add_option("--layout", a->layout, "board layout file (default: the session's)");
  cmd->add_option("--out", a->out, "output folder (default SESSION/calibration)");
  AddCommonOptions(cmd, *a);
  cmd->add_flag("!--no-session-update", a->stage.write_session, "do not write the cameras into session.json");
  cmd->add_option("--border-px", a->stage.border_px, "tags with a corner nearer the image border are dropped, px")
      ->capture_default_str();
  cmd->add_flag("!--object-views-only", a->stage.background_views,
                "calibrate from the object pass only (default: the background pass's frames too, when the session has one)");
  auto* intr = cmd->add_subcommand("intrinsics", "Intrinsics from a hand-held sequence of a board layout or a chessboard");
  intr->add_option("IMAGES", a->images, "the images")->required();
  intr->add_option("--layout", a->layout, "board layout file (AprilTag boards)");
  intr->add_option("--chessboard", a->chessboard, "a chessboard target instead: inner corners COLSxROWS, e.g. 9x6");
  intr->add_option("--square-mm", a->square_mm, "chessboard square, millimetres")->capture_default_str();
  intr->add_option("--out", a->out, "output folder")->required();
  AddCommonOptions(intr, *a);
  auto* det = cmd->add_subcommand("detect", "The tags found in photos, printed and written as detections.json (repeated ids allowed)");
  det->add_option("IMAGES", a->images, "the images")->required();
  det->add_option("--layout", a->layout, "board layout file: also say which tags it would keep, and why not the others");
  det->add_option("--family", a->family, "tag family without a layout (apriltag's name)")->capture_default_str();
  det->add_option("--out", a->out, "the JSON file to write (default detections.json)");
  det->add_option("--pictures", a->pictures_dir, "also draw each image's detections into this folder");
  det->add_option("--border-px", a->stage.border_px, "with --layout: tags this near the border are rejected, px")->capture_default_str();
  AddDetectorOptions(det, *a);
  return {cmd, intr, det};
}

}  // namespace

CalibrateStageOptions ParseCalibrateCommand(const std::vector<std::string>& args, std::string* session) {
  CLI::App app{"ngarig"};
  auto a = std::make_shared<CalibrateArgs>();
  AddCalibrateCommand(app, a);
  ParseStageArgs(app, args);
  if (session) *session = a->session;
  return SessionStageOptions(*a);
}

void RegisterCalibrateCommand(CLI::App& app, CommandAction& action) {
  auto a = std::make_shared<CalibrateArgs>();
  const CalibrateCommands c = AddCalibrateCommand(app, a);
  c.intrinsics->callback([&action, a] { action = [a] { return RunCalibrateIntrinsics(*a); }; });
  c.detect->callback([&action, a] { action = [a] { return RunCalibrateDetect(*a); }; });
  c.session->callback([&action, a, c] {
    if (c.intrinsics->parsed() || c.detect->parsed()) return;
    action = [a] { return RunCalibrateSession(*a); };
  });
}

}  // namespace ngarig::app
