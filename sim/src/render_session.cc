#include "ngarig/sim/render_session.h"
#include "ngarig/util/image_write.h"
#include "ngarig/util/atomic_write.h"

#include <chrono>
#include <cmath>
#include <ctime>
#include <fstream>
#include <vector>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "ngarig/acquisition/session.h"
#include "ngarig/planner/mesh_io.h"
#include "ngarig/util/utc_now.h"

namespace ngarig::sim {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

json PoseJson(const Eigen::Isometry3d& T) {
  json R = json::array(), t = json::array();
  for (int i = 0; i < 9; ++i) R.push_back(T.linear()(i / 3, i % 3));
  for (int i = 0; i < 3; ++i) t.push_back(T.translation()[i]);
  return {{"R", R}, {"t", t}};
}

json CameraJson(const calib::CameraIntrinsics& c) {
  return {{"width_px", c.width_px},
          {"height_px", c.height_px},
          {"K", {c.fx_px, 0.0, c.cx_px, 0.0, c.fy_px, c.cy_px, 0.0, 0.0, 1.0}},
          {"distortion", {c.k1, c.k2, c.p1, c.p2, c.k3}},
          {"distortion_model", "opencv k1 k2 p1 p2 k3"},
          {"pixel_convention", "OpenCV: (0, 0) is the centre of the top-left pixel"}};
}

json TruthJson(const ViewTruth& vt, const calib::BoardLayout& layout) {
  json v;
  v["turntable_deg"] = vt.turntable_deg;
  v["table_from_camera"] = PoseJson(vt.table_from_camera);
  v["tags"] = json::array();
  for (const TagTruth& t : vt.tags) {
    json corners = json::array(), vis = json::array(), table = json::array();
    for (int k = 0; k < 4; ++k) {
      corners.push_back({t.corners_px[k].x(), t.corners_px[k].y()});
      vis.push_back(t.corner_visible[k]);
      table.push_back({t.corners_table[k].x(), t.corners_table[k].y(), t.corners_table[k].z()});
    }
    v["tags"].push_back({{"id", t.id},
                         {"board", layout.boards.at(t.board).name},
                         {"corners_px", corners},
                         {"corners_table_m", table},
                         {"corner_visible", vis},
                         {"facing", t.facing},
                         {"in_image", t.in_image},
                         {"unoccluded", t.unoccluded},
                         {"fully_visible", t.fully_visible},
                         {"detectable", t.detectable},
                         {"min_side_px", t.min_side_px},
                         {"cell_px", t.cell_px},
                         {"view_angle_deg", t.view_angle_deg},
                         {"shadowed_fraction", t.shadowed_fraction}});
  }
  return v;
}

std::string UtcNow() { return util::UtcNowIso8601(); }

void WriteImage(const fs::path& path, const cv::Mat& image, const std::vector<int>& params = {}) {
  fs::create_directories(path.parent_path());
  util::WriteImage(path, image, params);
}

}  // namespace

void SimSessionOptions::Check() const {
  if (views < 1 || views > 3600) throw std::invalid_argument("sim render: views must be in 1..3600, got " + std::to_string(views));
  if (!std::isfinite(step_deg) || std::abs(step_deg) * views > 360.0 + 1e-9)
    throw std::invalid_argument("sim render: views x step_deg must not exceed 360 deg (got " + std::to_string(views) +
                                " x " + std::to_string(step_deg) + ")");
  if (image_format != "png" && image_format != "jpg")
    throw std::invalid_argument("sim render: image format must be png or jpg, got '" + image_format + "'");
  if (jpeg_quality < 1 || jpeg_quality > 100)
    throw std::invalid_argument("sim render: jpeg quality must be in 1..100, got " + std::to_string(jpeg_quality));
}

std::string ViewTruthToJsonText(const ViewTruth& truth, const calib::BoardLayout& layout) {
  return TruthJson(truth, layout).dump(2);
}

SimSessionResult WriteSimSession(const Renderer& renderer, const fs::path& out, const SimSessionOptions& o,
                                 const std::function<void(int, int)>& progress) {
  o.Check();
  const Scene& scene = renderer.scene();
  const RigConfig& rig = scene.rig();
  fs::create_directories(out);

  acq::Session session;
  session.producer = o.producer;
  session.created_utc = UtcNow();
  session.status = acq::SessionStatus::kComplete;
  session.rig.kind = "sim";
  session.rig.drive = "none: rendered at exact angles (ngarig sim render)";
  session.rig.steps = o.views;
  session.rig.step_deg = o.step_deg;
  session.rig.background_pass = o.background;
  session.camera.backend = "sim";
  session.camera.device = "sim";
  session.camera.width_px = rig.camera.width_px;
  session.camera.height_px = rig.camera.height_px;
  session.camera.exposure = rig.sensor.exposure;
  session.camera.exposure_locked = true;
  session.camera.white_balance_locked = true;

  json gt;
  gt["format"] = "ngarig-sim-truth";
  gt["version"] = 1;
  gt["camera"] = CameraJson(rig.camera);
  gt["world_from_camera"] = PoseJson(rig.WorldFromCamera());
  gt["conventions"] = {
      {"table_from_camera", "x_table = R x_camera + t; the table turns by turntable_deg counter-clockwise seen from above"},
      {"corners", "apriltag order: 0 bottom-left, 1 bottom-right, 2 top-right, 3 top-left of the upright tag"},
      {"apriltag_offset_px", "apriltag 3.3 (quad_decimate 1) reports corners at OpenCV position + (0.5, 0.5)"}};
  gt["object_mesh"] = "ground_truth/object.ply";
  gt["rig"] = json::parse(RigToJsonText(rig));
  gt["views"] = json::array();
  if (o.ground_truth && !scene.object().faces.empty()) {
    fs::create_directories(out / "ground_truth");
    planner::SaveMesh(scene.object(), out / "ground_truth" / "object.ply");
  }

  const bool jpg = o.image_format == "jpg";
  const std::vector<int> frame_params =
      jpg ? std::vector<int>{cv::IMWRITE_JPEG_QUALITY, o.jpeg_quality} : std::vector<int>{};
  const auto frame_name = [jpg](acq::Pass pass, int k) {
    std::string f = acq::ViewFileName(pass, k);
    if (jpg) f = fs::path(f).replace_extension(".jpg").string();
    return f;
  };
  for (int k = 0; k < o.views; ++k) {
    const double angle = k * o.step_deg;
    const LinearFrame f = renderer.RenderLinear(angle);
    const std::string file = frame_name(acq::Pass::kObject, k);
    WriteImage(out / file, renderer.Expose(f.radiance, o.seed + static_cast<uint64_t>(k)), frame_params);
    char mask_name[64];
    std::snprintf(mask_name, sizeof mask_name, "ground_truth/masks/view_%03d.png", k);
    if (o.ground_truth) WriteImage(out / mask_name, Renderer::Mask(f.coverage));
    const ViewTruth vt = renderer.Truth(angle);
    json jv = TruthJson(vt, rig.boards);
    jv["index"] = k;
    jv["frame"] = file;
    jv["mask"] = mask_name;
    gt["views"].push_back(jv);

    acq::ViewRecord rec;
    rec.pass = acq::Pass::kObject;
    rec.index = k;
    rec.status = acq::ViewStatus::kOk;
    rec.file = file;
    rec.commanded_deg = angle;
    rec.reported_deg = angle;
    rec.width_px = rig.camera.width_px;
    rec.height_px = rig.camera.height_px;
    rec.captured_utc = UtcNow();
    if (o.truth_cameras) {
      acq::ViewCamera vc;
      const auto& c = rig.camera;
      vc.K = {c.fx_px, 0, c.cx_px, 0, c.fy_px, c.cy_px, 0, 0, 1};
      vc.distortion = {c.k1, c.k2, c.p1, c.p2, c.k3};
      acq::Pose p;
      for (int i = 0; i < 9; ++i) p.R[i] = vt.table_from_camera.linear()(i / 3, i % 3);
      for (int i = 0; i < 3; ++i) p.t[i] = vt.table_from_camera.translation()[i];
      vc.table_from_camera = p;
      rec.camera = vc;
    }
    session.views.push_back(rec);

    if (o.background) {
      const std::string bfile = frame_name(acq::Pass::kBackground, k);
      WriteImage(out / bfile, renderer.Expose(renderer.RenderBackground(angle).radiance, o.seed + 100000u + static_cast<uint64_t>(k)),
                 frame_params);
      acq::ViewRecord b = rec;
      b.pass = acq::Pass::kBackground;
      b.file = bfile;
      b.camera.reset();
      session.background.push_back(b);
    }
    if (progress) progress(k + 1, o.views);
  }
  if (!o.ground_truth) {
    session.extensions["x_sim"] = json{{"rig", gt["rig"]}}.dump();
    acq::SaveSession(session, out);
    return {out / acq::kSessionFileName, {}, o.views};
  }
  session.extensions["x_sim"] = json{{"ground_truth", "ground_truth.json"}, {"rig", gt["rig"]}}.dump();

  util::WriteFileAtomic(out / "ground_truth.json", gt.dump(1) + "\n");
  acq::SaveSession(session, out);
  return {out / acq::kSessionFileName, out / "ground_truth.json", o.views};
}

}  // namespace ngarig::sim
