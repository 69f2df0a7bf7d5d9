// The calibrate stage: session IO around calib::CalibrateTurntableFrames.
#include "calibrate_stage.h"
#include "option_json.h"
#include "parallel_io.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "ngarig/util/atomic_write.h"
#include "ngarig/acquisition/errors.h"
#include "ngarig/util/image_read.h"
#include "ngarig/util/image_write.h"
#include "ngarig/acquisition/file_system.h"
#include "ngarig/calib/calib_output.h"
#include "ngarig/calib/option_table.h"

namespace ngarig::app {

namespace fs = std::filesystem;

calib::BoardLayout SessionBoardLayout(const fs::path& dir, const acq::Session& session, std::string& source) {
  for (const char* name : {"boards.json", "boards.yaml", "boards.yml"})
    if (fs::is_regular_file(dir / name)) {
      source = (dir / name).string();
      return calib::LoadBoardLayout(dir / name);
    }
  if (const auto it = session.extensions.find("x_sim"); it != session.extensions.end()) {
    const auto j = nlohmann::json::parse(it->second, nullptr, false);
    if (j.is_object() && j.contains("rig") && j["rig"].is_object() && j["rig"].contains("boards") && j["rig"]["boards"].is_object()) {
      source = "session.json x_sim.rig.boards";
      return calib::BoardLayoutFromJsonText(j["rig"]["boards"].dump(), source);
    }
  }
  source = "default (the session names no layout: put boards.json in the session or give --layout)";
  spdlog::warn("calibrate: {}", source);
  return calib::DefaultRigLayout();
}

namespace {

acq::Pose ToPose(const Eigen::Isometry3d& T) {
  acq::Pose p;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) p.R[r * 3 + c] = T.linear()(r, c);
  for (int i = 0; i < 3; ++i) p.t[i] = T.translation()(i);
  return p;
}

// The session's good frames of both passes (the background pass's when asked), decoded side by side.
struct CalibrationFrames {
  std::vector<calib::TurntableFrame> frames;
  std::vector<std::string> rel_files;  // as session.json names them
  std::size_t object_frames = 0;
};

CalibrationFrames LoadCalibrationFrames(const fs::path& dir, const acq::Session& session, bool background_views) {
  CalibrationFrames out;
  std::vector<fs::path> files;  // per frame
  auto add_pass = [&](const std::vector<acq::ViewRecord>& records, bool background) {
    const char* pass = background ? "background" : "views";
    for (const auto& v : records) {
      if (v.status != acq::ViewStatus::kOk) {
        spdlog::warn("calibrate: {} view {} failed during the scan ({}): not used", background ? "background" : "object",
                     v.index, v.error);
        continue;
      }
      calib::TurntableFrame f;
      f.index = v.index;
      f.background = background;
      f.commanded_deg = v.commanded_deg ? *v.commanded_deg : v.index * session.rig.step_deg;
      files.push_back(acq::ConfinedPath(dir, v.file, fmt::format("{}[{}].file", pass, v.index)));
      out.rel_files.push_back(v.file);
      out.frames.push_back(std::move(f));
    }
  };
  add_pass(session.views, false);
  out.object_frames = out.frames.size();
  if (background_views) add_pass(session.background, true);
  ForEachParallel(static_cast<int>(out.frames.size()), [&](int k) {
    std::ifstream in(files[k], std::ios::binary);
    const std::vector<uchar> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    out.frames[k].image = util::DecodeImage(bytes, cv::IMREAD_UNCHANGED);
    if (out.frames[k].image.empty()) throw acq::InputError("calibrate: cannot read " + files[k].string());
    // JPEG's start-of-image marker (with signed_edges_on_jpeg the refit treats its edges' ringing).
    out.frames[k].jpeg = bytes.size() > 3 && bytes[0] == 0xFF && bytes[1] == 0xD8 && bytes[2] == 0xFF;
  });
  if (out.frames.size() > out.object_frames)
    spdlog::info("calibrate: {} object views and {} background-pass views", out.object_frames,
                 out.frames.size() - out.object_frames);
  return out;
}

// calibration/pictures: each object view's reprojection, the per-view error plot, the camera ring.
void DrawCalibrationPictures(const fs::path& pics, const calib::TurntableCalibration& c,
                             const std::vector<calib::TurntableFrame>& frames, const calib::BoardLayout& layout) {
  fs::create_directories(pics);
  std::vector<std::string> labels;
  std::vector<double> rms, mx, ae;
  std::vector<std::size_t> drawn;  // frames whose reprojection is drawn
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const auto& v = c.views[i];
    if (!v.used) continue;
    // A background view is in the error plot, not drawn one by one (they look like the object pass's).
    if (!v.background) drawn.push_back(i);
    labels.push_back(fmt::format("{}{}", v.background ? "b" : "", v.index));
    rms.push_back(v.rms_px);
    mx.push_back(v.max_px);
    ae.push_back(v.angle_error_deg);
  }
  ForEachParallel(static_cast<int>(drawn.size()), [&](int k) {
    const auto& v = c.views[drawn[k]];
    const std::string cap = fmt::format("view {} ({:.2f} deg, commanded {:.2f})", v.index, v.angle_deg, v.commanded_deg);
    util::WriteImage(pics / fmt::format("reprojection_{:03d}.png", v.index),
                     calib::DrawReprojection(frames[drawn[k]].image, v.residuals, cap));
  });
  util::WriteImage(pics / "errors.png", calib::DrawErrorPlot(labels, rms, mx, ae));
  util::WriteImage(pics / "camera_ring.png", calib::DrawCameraRing(c, layout));
}

// Every used view gets its calibrated camera; a view excluded from the calibration (no boards) gets the
// camera placed by its commanded angle (table_from_camera = Rz(-commanded) * world_from_camera).
void StoreCamerasInSession(const fs::path& dir, acq::Session& session, const calib::TurntableCalibration& c,
                           const fs::path& out_dir) {
  std::map<std::pair<bool, int>, const calib::TurntableViewResult*> by_index;  // (background, index)
  for (const auto& v : c.views) by_index[{v.background, v.index}] = &v;
  auto place = [&](acq::ViewRecord& r, bool background) {
    if (r.status != acq::ViewStatus::kOk) return;
    const auto it = by_index.find({background, r.index});
    if (it == by_index.end()) return;
    acq::ViewCamera cam;
    cam.K = {c.camera.fx_px, 0, c.camera.cx_px, 0, c.camera.fy_px, c.camera.cy_px, 0, 0, 1};
    cam.distortion = {c.camera.k1, c.camera.k2, c.camera.p1, c.camera.p2, c.camera.k3};
    Eigen::Isometry3d T = it->second->table_from_camera;
    if (!it->second->used) {
      Eigen::Isometry3d rz = Eigen::Isometry3d::Identity();
      rz.linear() = Eigen::AngleAxisd(-it->second->commanded_deg * M_PI / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
      T = rz * c.world_from_camera;
      spdlog::warn("calibrate: {}view {} ({}): its camera is placed by the commanded angle", background ? "background " : "",
                   r.index, it->second->excluded);
    }
    cam.table_from_camera = ToPose(T);
    r.camera = cam;
  };
  for (auto& r : session.views) place(r, false);
  for (auto& r : session.background) place(r, true);
  const fs::path rel = fs::relative(out_dir, dir);
  if (!rel.empty() && rel.native()[0] != '.') {
    session.products["calibration"] = (rel / "calibration.json").generic_string();
    session.products["camera_yaml"] = (rel / "camera.yaml").generic_string();
  }
  acq::SaveSession(session, dir);
}

}  // namespace

CalibrateStageResult CalibrateSession(const fs::path& dir, const CalibrateStageOptions& o) {
  acq::Session session = acq::LoadSession(dir);
  CalibrateStageResult out;
  const calib::BoardLayout layout = o.layout.empty() ? SessionBoardLayout(dir, session, out.layout_source)
                                                     : calib::LoadBoardLayout(o.layout);
  if (!o.layout.empty()) out.layout_source = o.layout;
  const CalibrationFrames in = LoadCalibrationFrames(dir, session, o.background_views);
  out.result = calib::CalibrateTurntableFrames(in.frames, layout, o.detector, o.calibration, o.border_px);
  const calib::TurntableCalibration& c = out.result.calibration;

  out.out_dir = o.out.empty() ? dir / "calibration" : fs::path(o.out);
  fs::create_directories(out.out_dir);
  std::vector<double> per_view;
  for (const auto& v : c.views)
    if (v.used) per_view.push_back(v.rms_px);
  calib::WriteOpenCvCameraYaml(out.out_dir / "camera.yaml", c.camera, c.rms_px, per_view, o.calibration.fix_aspect);
  calib::WriteRosCameraInfo(out.out_dir / "camera_info.yaml", c.camera);
  util::WriteFileAtomic(out.out_dir / "calibration.json", calib::TurntableCalibrationJson(c));
  util::WriteFileAtomic(out.out_dir / "detections.json",
                        calib::TurntableDetectionsJson(out.result, in.frames, in.rel_files, layout, out.layout_source,
                                                       o.detector));
  if (o.pictures) DrawCalibrationPictures(out.out_dir / "pictures", c, in.frames, layout);
  if (o.write_session) StoreCamerasInSession(dir, session, c, out.out_dir);
  return out;
}

std::vector<std::string> CalibrateStageCommand(const fs::path& session, const CalibrateStageOptions& o) {
  std::vector<std::string> cmd = {"ngarig", "calibrate", session.string()};
  const CalibrateStageOptions d;
  if (!o.layout.empty()) cmd.insert(cmd.end(), {"--layout", o.layout});
  if (!o.out.empty()) cmd.insert(cmd.end(), {"--out", o.out});
  if (o.border_px != d.border_px) cmd.insert(cmd.end(), {"--border-px", util::FormatOptionNumber(o.border_px)});
  if (!o.pictures) cmd.push_back("--no-pictures");
  if (!o.write_session) cmd.push_back("--no-session-update");
  if (!o.background_views) cmd.push_back("--object-views-only");
  AddSetWords(calib::CalibrationOptionFields(), o.calibration, d.calibration, cmd);
  AddSetWords(calib::DetectorOptionFields(), o.detector, d.detector, cmd);
  return cmd;
}

nlohmann::json ToJson(const CalibrateStageOptions& o) {
  nlohmann::json calibration = nlohmann::json::object(), detector = nlohmann::json::object();
  AddOptionsJson(calib::CalibrationOptionFields(), o.calibration, calibration);
  AddOptionsJson(calib::DetectorOptionFields(), o.detector, detector);
  return {{"layout", o.layout},
          {"out", o.out},
          {"border_px", o.border_px},
          {"pictures", o.pictures},
          {"write_session", o.write_session},
          {"background_views", o.background_views},
          {"calibration", calibration},
          {"detector", detector}};
}

}  // namespace ngarig::app
