// camera.yaml (OpenCV FileStorage), camera_info.yaml (ROS), calibration.json and the pictures.
#include "ngarig/calib/calib_output.h"
#include "ngarig/util/atomic_write.h"
#include "ngarig/util/utc_now.h"

#include <spdlog/spdlog.h>

#include <chrono>
#include <cmath>
#include <ctime>
#include <fstream>
#include <sstream>
#include <nlohmann/json.hpp>
#include <numbers>
#include <filesystem>
#include <opencv2/imgproc.hpp>

namespace ngarig::calib {
namespace {

using json = nlohmann::json;

json PoseJson(const Eigen::Isometry3d& T) {
  json R = json::array(), t = json::array();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) R.push_back(T.linear()(r, c));
  for (int i = 0; i < 3; ++i) t.push_back(T.translation()(i));
  return {{"R", R}, {"t", t}};
}

json IntrinsicsJson(const CameraIntrinsics& K, const IntrinsicsSigma& s) {
  return {{"width_px", K.width_px},
          {"height_px", K.height_px},
          {"K", {K.fx_px, 0.0, K.cx_px, 0.0, K.fy_px, K.cy_px, 0.0, 0.0, 1.0}},
          {"distortion", {K.k1, K.k2, K.p1, K.p2, K.k3}},
          {"fx_px", K.fx_px},
          {"fy_px", K.fy_px},
          {"cx_px", K.cx_px},
          {"cy_px", K.cy_px},
          {"sigma", {{"fx_px", s.fx_px}, {"fy_px", s.fy_px}, {"cx_px", s.cx_px}, {"cy_px", s.cy_px}, {"k1", s.k1},
                     {"k2", s.k2}, {"p1", s.p1}, {"p2", s.p2}, {"k3", s.k3}}}};
}

json CrossValidationJson(const CrossValidation& c) {
  json j = {{"done", c.done}, {"views_a", c.views_a}, {"views_b", c.views_b}};
  if (c.done) {
    j["rms_px"] = c.rms_px;
    j["max_px"] = c.max_px;
    j["method"] = "calibrate on the even and on the odd views; each pixel of a 32x24 grid unprojected by one, projected by the other";
  } else {
    j["note"] = c.note;
  }
  return j;
}

std::string UtcNow() { return util::UtcNowIso8601(); }

void WriteText(const std::filesystem::path& path, const std::string& text) { util::WriteFileAtomic(path, text); }


json DetectorJson(const DetectorOptions& d) {
  return {{"family", FamilyInfo(d.family).name}, {"image", DetectImageName(d.image)}, {"decimation", d.decimation},
          {"sigma_px", d.sigma_px}, {"refine_edges", d.refine_edges}, {"refit_edges", d.refit_edges},
          {"decode_sharpening", d.decode_sharpening}, {"max_hamming", d.max_hamming}, {"subpix", d.subpix},
          {"max_variant_difference_px", d.max_variant_difference_px}};
}

json TagJson(const TagDetection& t, const BoardLayout* layout, int board, const std::string& status, const std::string& reason) {
  json c = json::array();
  for (const auto& p : t.corners_px) c.push_back({p.x(), p.y()});
  const Eigen::Vector2d m = t.Centre();
  json o = {{"id", t.id},
            {"corners_px", c},
            {"centre_px", {m.x(), m.y()}},
            {"decision_margin", t.decision_margin},
            {"hamming", t.hamming},
            {"found_in", DetectImageName(t.found_in)},
            {"variant_difference_px", t.found_in == DetectImage::kBoth ? json(t.variant_difference_px) : json(nullptr)},
            {"edges_refitted", t.edges_refitted},
            {"board", layout && board >= 0 && static_cast<std::size_t>(board) < layout->boards.size()
                          ? json(layout->boards[static_cast<std::size_t>(board)].name)
                          : json(nullptr)},
            {"status", status},
            {"reason", reason.empty() ? json(nullptr) : json(reason)}};
  return o;
}

json DetectionsHeader(const DetectorOptions& d, const std::string& layout_source) {
  return {{"format", "ngarig-detections"},
          {"version", 1},
          {"created_utc", UtcNow()},
          {"pixel_convention", "OpenCV: pixel (0, 0) is the centre of the top-left pixel, x right, y down"},
          {"corner_order", "apriltag's: 0 bottom-left, 1 bottom-right, 2 top-right, 3 top-left of the upright tag"},
          {"detector", DetectorJson(d)},
          {"layout", layout_source.empty() ? json(nullptr) : json(layout_source)}};
}

}  // namespace

std::string TurntableDetectionsJson(const FramesCalibration& r, const std::vector<TurntableFrame>& frames,
                                    const std::vector<std::string>& files, const BoardLayout& layout,
                                    const std::string& layout_source, const DetectorOptions& detector) {
  json j = DetectionsHeader(detector, layout_source);
  json views = json::array();
  for (std::size_t k = 0; k < r.detections.size() && k < frames.size(); ++k) {
    const auto& f = frames[k];
    const FrameTags& d = r.detections[k];
    const TurntableViewResult* v = k < r.calibration.views.size() ? &r.calibration.views[k] : nullptr;
    const bool used = v && v->used;
    json tags = json::array();
    int n_used = 0;
    for (const auto& t : d.verdicts) {
      std::string status = "used", reason;
      if (!t.kept) {
        status = "rejected";
        reason = t.reason;
      } else if (!used) {
        status = "rejected";
        reason = "its view was not used" + (v && !v->excluded.empty() ? ": " + v->excluded : std::string());
      } else if (const auto it = v->tags_left_out.find(t.tag.id); it != v->tags_left_out.end()) {
        status = "rejected";
        reason = it->second;
      }
      n_used += status == "used";
      tags.push_back(TagJson(t.tag, &layout, t.board, status, reason));
    }
    json o = {{"name", fmt::format("{}view {}", f.background ? "background " : "", f.index)},
              {"file", k < files.size() ? json(files[k]) : json(nullptr)},
              {"index", f.index},
              {"pass", f.background ? "background" : "object"},
              {"width_px", f.image.cols},
              {"height_px", f.image.rows},
              {"jpeg", f.jpeg},
              {"status", used ? "used" : "excluded"},
              {"reason", used || !v ? json(nullptr) : json(v->excluded)},
              {"tags_found", d.verdicts.size()},
              {"tags_used", n_used},
              {"warnings", d.warnings},
              {"tags", tags}};
    views.push_back(o);
  }
  j["views"] = views;
  return j.dump(2) + "\n";
}

std::string PhotoDetectionsJson(const std::vector<PhotoDetections>& photos, const BoardLayout* layout,
                                const std::string& layout_source, const DetectorOptions& detector) {
  json j = DetectionsHeader(detector, layout ? layout_source : std::string());
  json views = json::array();
  for (const auto& p : photos) {
    json tags = json::array();
    int n_used = 0;
    std::vector<std::string> warnings;
    if (p.filtered) {
      for (const auto& t : p.filtered->verdicts) {
        tags.push_back(TagJson(t.tag, layout, t.board, t.kept ? "used" : "rejected", t.reason));
        n_used += t.kept;
      }
      warnings = p.filtered->warnings;
    } else {
      for (const auto& t : p.found) tags.push_back(TagJson(t, nullptr, -1, t.inconsistent ? "rejected" : "found",
                                                       t.inconsistent ? fmt::format("the linearised and raw decodings disagree by {:.2f} px", t.variant_difference_px) : ""));
    }
    views.push_back({{"name", std::filesystem::path(p.file).filename().string()},
                     {"file", p.file},
                     {"index", nullptr},
                     {"pass", nullptr},
                     {"width_px", p.width_px},
                     {"height_px", p.height_px},
                     {"status", "detected"},
                     {"reason", nullptr},
                     {"tags_found", p.filtered ? p.filtered->verdicts.size() : p.found.size()},
                     {"tags_used", p.filtered ? json(n_used) : json(nullptr)},
                     {"warnings", warnings},
                     {"tags", tags}});
  }
  j["views"] = views;
  return j.dump(2) + "\n";
}

cv::Mat DrawDetections(const cv::Mat& frame, const std::vector<TagVerdict>& verdicts, const std::string& caption) {
  cv::Mat out;
  if (frame.channels() == 1) cv::cvtColor(frame, out, cv::COLOR_GRAY2BGR);
  else out = frame.clone();
  const int sh = 4, one = 1 << sh;  // sub-pixel drawing
  auto P = [&](const Eigen::Vector2d& p) { return cv::Point(static_cast<int>(std::lround(p.x() * one)), static_cast<int>(std::lround(p.y() * one))); };
  for (const auto& v : verdicts) {
    const cv::Scalar col = v.board < 0 && v.reason.empty() ? cv::Scalar(0, 220, 255) : v.kept ? cv::Scalar(60, 200, 60) : cv::Scalar(40, 40, 230);
    std::vector<cv::Point> q;
    for (const auto& c : v.tag.corners_px) q.push_back(P(c));
    cv::polylines(out, q, true, col, 1, cv::LINE_AA, sh);
    cv::circle(out, P(v.tag.corners_px[0]), 3 * one, col, 1, cv::LINE_AA, sh);
    const Eigen::Vector2d m = v.tag.Centre();
    cv::putText(out, std::to_string(v.tag.id), cv::Point(static_cast<int>(m.x()) - 6, static_cast<int>(m.y()) + 4),
                cv::FONT_HERSHEY_SIMPLEX, 0.4, col, 1, cv::LINE_AA);
  }
  cv::putText(out, caption, cv::Point(8, 18), cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(255, 255, 255), 2, cv::LINE_AA);
  cv::putText(out, caption, cv::Point(8, 18), cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  return out;
}

void WriteOpenCvCameraYaml(const std::filesystem::path& path, const CameraIntrinsics& K, double rms_px,
                           const std::vector<double>& per_view, bool fix_aspect) {
  cv::FileStorage fs(path.string(), cv::FileStorage::WRITE);
  if (!fs.isOpened()) throw InputError("could not write " + path.string());
  fs << "calibration_time" << UtcNow();
  fs << "nframes" << static_cast<int>(per_view.size());
  fs << "image_width" << K.width_px;
  fs << "image_height" << K.height_px;
  if (fix_aspect) fs << "aspectRatio" << 1.0;
  fs << "flags" << (fix_aspect ? 2 : 0);  // cv::CALIB_FIX_ASPECT_RATIO
  fs << "camera_matrix" << (cv::Mat_<double>(3, 3) << K.fx_px, 0, K.cx_px, 0, K.fy_px, K.cy_px, 0, 0, 1);
  fs << "distortion_coefficients" << (cv::Mat_<double>(5, 1) << K.k1, K.k2, K.p1, K.p2, K.k3);
  fs << "avg_reprojection_error" << rms_px;
  fs << "per_view_reprojection_errors" << cv::Mat(per_view, true);
}

CameraIntrinsics ReadOpenCvCameraYaml(const std::filesystem::path& path) {
  cv::FileStorage fs;
  try {
    fs.open(path.string(), cv::FileStorage::READ);
  } catch (const cv::Exception& e) {
    throw InputError(path.string() + ": not an OpenCV FileStorage file: " + e.what());
  }
  if (!fs.isOpened()) throw InputError("could not read " + path.string());
  cv::Mat Km, D;
  fs["camera_matrix"] >> Km;
  fs["distortion_coefficients"] >> D;
  if (Km.rows != 3 || Km.cols != 3 || D.total() < 4) throw InputError(path.string() + ": needs camera_matrix (3x3) and distortion_coefficients");
  Km.convertTo(Km, CV_64F);
  D.convertTo(D, CV_64F);
  CameraIntrinsics K;
  K.width_px = static_cast<int>(fs["image_width"]);
  K.height_px = static_cast<int>(fs["image_height"]);
  K.fx_px = Km.at<double>(0, 0);
  K.fy_px = Km.at<double>(1, 1);
  K.cx_px = Km.at<double>(0, 2);
  K.cy_px = Km.at<double>(1, 2);
  const double* d = D.ptr<double>();
  K.k1 = d[0];
  K.k2 = d[1];
  K.p1 = d[2];
  K.p2 = d[3];
  K.k3 = D.total() > 4 ? d[4] : 0.0;
  K.Check();
  return K;
}

void WriteRosCameraInfo(const std::filesystem::path& path, const CameraIntrinsics& K, const std::string& name) {
  std::ostringstream o;
  o.precision(12);
  o << "image_width: " << K.width_px << "\nimage_height: " << K.height_px << "\ncamera_name: " << name
    << "\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [" << K.fx_px << ", 0, " << K.cx_px << ", 0, " << K.fy_px
    << ", " << K.cy_px << ", 0, 0, 1]\ndistortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n"
    << "  data: [" << K.k1 << ", " << K.k2 << ", " << K.p1 << ", " << K.p2 << ", " << K.k3 << "]\n"
    << "rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n"
    << "projection_matrix:\n  rows: 3\n  cols: 4\n  data: [" << K.fx_px << ", 0, " << K.cx_px << ", 0, 0, " << K.fy_px
    << ", " << K.cy_px << ", 0, 0, 0, 1, 0]\n";
  WriteText(path, o.str());
}

std::string TurntableCalibrationJson(const TurntableCalibration& c) {
  json j;
  j["format"] = "ngarig-calibration";
  j["version"] = 1;
  j["kind"] = "turntable";
  j["created_utc"] = UtcNow();
  j["camera"] = IntrinsicsJson(c.camera, c.sigma);
  j["initial_camera"] = IntrinsicsJson(c.initial_camera, {});
  j["rms_px"] = c.rms_px;
  j["views_used"] = c.views_used;
  j["corners"] = c.corners;
  j["iterations"] = c.iterations;
  j["outlier_tags"] = c.outlier_tags;
  j["axis"] = {{"direction_in_layout", {c.axis_in_layout.x(), c.axis_in_layout.y(), c.axis_in_layout.z()}},
               {"tilt_from_layout_z_deg", std::acos(std::clamp(c.axis_in_layout.z(), -1.0, 1.0)) * 180 / std::numbers::pi},
               {"direction_sigma_deg", c.axis_sigma_deg},
               {"layout_from_table", PoseJson(c.layout_from_table)}};
  j["world_from_camera"] = PoseJson(c.world_from_camera);
  j["cross_validation"] = CrossValidationJson(c.cross_validation);
  json views = json::array();
  for (const auto& v : c.views) {
    json o = {{"index", v.index}, {"pass", v.background ? "background" : "object"}, {"used", v.used}, {"commanded_deg", v.commanded_deg}, {"tags", v.tags}};
    if (!v.used) {
      o["excluded"] = v.excluded;
    } else {
      o["angle_deg"] = v.angle_deg;
      o["angle_sigma_deg"] = v.angle_sigma_deg;
      o["angle_error_deg"] = v.angle_error_deg;
      o["step_error_deg"] = v.step_error_deg;
      o["missed_step"] = v.missed_step;
      o["corners"] = v.corners;
      o["rms_px"] = v.rms_px;
      o["max_px"] = v.max_px;
      o["table_from_camera"] = PoseJson(v.table_from_camera);
      o["position_sigma_m"] = {v.position_sigma_m.x(), v.position_sigma_m.y(), v.position_sigma_m.z()};
    }
    views.push_back(o);
  }
  j["views"] = views;
  json boards = json::array();
  for (const auto& b : c.boards)
    boards.push_back({{"name", b.name}, {"refined", b.refined}, {"views", b.views},
                      {"layout_from_board_file", PoseJson(b.layout_from_board_nominal)},
                      {"layout_from_board", PoseJson(b.layout_from_board)}, {"shift_mm", b.shift_mm},
                      {"rotation_deg", b.rotation_deg}});
  j["boards"] = boards;
  j["boards_refined"] = c.boards_refined;
  json check = json::array();
  for (const auto& b : c.board_check)
    check.push_back({{"name", b.name}, {"refined", b.refined}, {"shift_mm", b.shift_mm}, {"rotation_deg", b.rotation_deg}});
  j["board_check"] = check;
  if (c.passes.done)
    j["passes"] = {{"shift_mm", c.passes.shift_mm}, {"rotation_deg", c.passes.rotation_deg}, {"camera_moved", c.passes.moved}};
  j["warnings"] = c.warnings;
  return j.dump(2) + "\n";
}

std::string IntrinsicsCalibrationJson(const IntrinsicsCalibration& c) {
  json j;
  j["format"] = "ngarig-calibration";
  j["version"] = 1;
  j["kind"] = "intrinsics";
  j["created_utc"] = UtcNow();
  j["camera"] = IntrinsicsJson(c.camera, c.sigma);
  j["rms_px"] = c.rms_px;
  j["views_used"] = c.views_used;
  j["corners"] = c.corners;
  j["cross_validation"] = CrossValidationJson(c.cross_validation);
  json views = json::array();
  for (const auto& v : c.views) {
    json o = {{"name", v.name}, {"used", v.used}};
    if (!v.used)
      o["excluded"] = v.excluded;
    else
      o.update({{"corners", v.corners}, {"rms_px", v.rms_px}, {"max_px", v.max_px},
                {"camera_from_target", PoseJson(v.camera_from_target)}});
    views.push_back(o);
  }
  j["views"] = views;
  j["warnings"] = c.warnings;
  return j.dump(2) + "\n";
}

cv::Mat DrawReprojection(const cv::Mat& frame, const ViewResiduals& r, const std::string& caption) {
  cv::Mat img;
  if (frame.channels() == 1)
    cv::cvtColor(frame, img, cv::COLOR_GRAY2BGR);
  else
    img = frame.clone();
  constexpr int kShift = 4;  // sub-pixel drawing
  auto P = [](const Eigen::Vector2d& p) {
    // OpenCV's drawing puts integer coordinates on pixel centres: our convention, no offset
    return cv::Point(static_cast<int>(std::lround(p.x() * (1 << kShift))), static_cast<int>(std::lround(p.y() * (1 << kShift))));
  };
  double ss = 0;
  for (std::size_t i = 0; i < r.observed_px.size(); ++i) {
    const Eigen::Vector2d o = r.observed_px[i], q = r.reprojected_px[i];
    ss += (o - q).squaredNorm();
    cv::circle(img, P(o), 4 << kShift, cv::Scalar(0, 220, 0), 1, cv::LINE_AA, kShift);
    cv::line(img, P(o), P(o + 10 * (q - o)), cv::Scalar(0, 230, 255), 1, cv::LINE_AA, kShift);
    const int s = 3 << kShift;
    const cv::Point c = P(q);
    cv::line(img, c - cv::Point(s, 0), c + cv::Point(s, 0), cv::Scalar(0, 0, 255), 1, cv::LINE_AA, kShift);
    cv::line(img, c - cv::Point(0, s), c + cv::Point(0, s), cv::Scalar(0, 0, 255), 1, cv::LINE_AA, kShift);
  }
  const double rms = r.observed_px.empty() ? 0 : std::sqrt(ss / r.observed_px.size());
  const std::string text = caption + fmt::format("  {} corners, RMS {:.3f} px", r.observed_px.size(), rms);
  cv::rectangle(img, cv::Rect(0, 0, img.cols, 32), cv::Scalar(0, 0, 0), cv::FILLED);
  cv::putText(img, text, cv::Point(4, 13), cv::FONT_HERSHEY_SIMPLEX, 0.38, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  cv::putText(img, "green: detected, red: model, yellow: error x10", cv::Point(4, 27), cv::FONT_HERSHEY_SIMPLEX, 0.38,
              cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  return img;
}

cv::Mat DrawErrorPlot(const std::vector<std::string>& labels, const std::vector<double>& rms,
                      const std::vector<double>& mx, const std::vector<double>& angle_err) {
  const int n = static_cast<int>(labels.size());
  const bool angles = !angle_err.empty();
  const int W = std::max(480, 60 + 26 * n), H1 = 260, H2 = angles ? 200 : 0, H = H1 + H2 + 40;
  cv::Mat img(H, W, CV_8UC3, cv::Scalar(255, 255, 255));
  double top = 0.1;
  for (int i = 0; i < n; ++i) top = std::max({top, rms[i], mx[i]});
  top *= 1.1;
  const int x0 = 50, y0 = 20, ph = H1 - 50;
  const double bw = (W - x0 - 10.0) / std::max(1, n);
  auto Y = [&](double v) { return static_cast<int>(y0 + ph - v / top * ph); };
  cv::putText(img, "reprojection error per view (px): RMS (blue), max (grey)", cv::Point(x0, 14), cv::FONT_HERSHEY_SIMPLEX,
              0.42, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  for (int k = 0; k <= 4; ++k) {
    const double v = top * k / 4;
    cv::line(img, cv::Point(x0, Y(v)), cv::Point(W - 10, Y(v)), cv::Scalar(225, 225, 225));
    cv::putText(img, fmt::format("{:.2f}", v), cv::Point(4, Y(v) + 4), cv::FONT_HERSHEY_SIMPLEX, 0.35, cv::Scalar(0, 0, 0));
  }
  for (int i = 0; i < n; ++i) {
    const int xa = static_cast<int>(x0 + i * bw + 2), xb = static_cast<int>(x0 + (i + 1) * bw - 2);
    cv::rectangle(img, cv::Point(xa, Y(mx[i])), cv::Point(xb, Y(0)), cv::Scalar(200, 200, 200), cv::FILLED);
    cv::rectangle(img, cv::Point(xa + 3, Y(rms[i])), cv::Point(xb - 3, Y(0)), cv::Scalar(200, 90, 20), cv::FILLED);
    cv::putText(img, labels[i], cv::Point(xa, Y(0) + 14), cv::FONT_HERSHEY_SIMPLEX, 0.33, cv::Scalar(0, 0, 0));
  }
  if (angles) {
    double a = 0.01;
    for (double e : angle_err) a = std::max(a, std::abs(e));
    a *= 1.2;
    const int yc = H1 + H2 / 2 + 10, hh = H2 / 2 - 20;
    cv::putText(img, fmt::format("estimated - commanded angle (deg), full scale +-{:.3f}", a), cv::Point(x0, H1 + 14),
                cv::FONT_HERSHEY_SIMPLEX, 0.42, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
    cv::line(img, cv::Point(x0, yc), cv::Point(W - 10, yc), cv::Scalar(0, 0, 0));
    for (int i = 0; i < n; ++i) {
      const int xc = static_cast<int>(x0 + (i + 0.5) * bw);
      const int y = static_cast<int>(yc - angle_err[i] / a * hh);
      cv::line(img, cv::Point(xc, yc), cv::Point(xc, y), cv::Scalar(60, 60, 200), 2);
      cv::circle(img, cv::Point(xc, y), 3, cv::Scalar(60, 60, 200), cv::FILLED);
    }
  }
  return img;
}

cv::Mat DrawCameraRing(const TurntableCalibration& c, const BoardLayout& layout) {
  const int S = 640;
  cv::Mat img(S, S, CV_8UC3, cv::Scalar(255, 255, 255));
  double R = 0.2;
  for (const auto& v : c.views)
    if (v.used) R = std::max(R, v.table_from_camera.translation().head<2>().norm());
  R *= 1.15;
  // table frame seen from above: x right, y up
  auto P = [&](const Eigen::Vector3d& p) {
    return cv::Point(static_cast<int>(S / 2 + p.x() / R * (S / 2 - 20)), static_cast<int>(S / 2 - p.y() / R * (S / 2 - 20)));
  };
  const Eigen::Isometry3d table_from_layout = c.layout_from_table.inverse();
  for (const auto& t : layout.AllTags()) {
    std::vector<cv::Point> q;
    for (const auto& k : t.corners_table) q.push_back(P(table_from_layout * k));
    cv::polylines(img, q, true, cv::Scalar(60, 60, 60), 1, cv::LINE_AA);
  }
  cv::line(img, P({0, 0, 0}), P({0.1, 0, 0}), cv::Scalar(0, 0, 255), 2, cv::LINE_AA);
  cv::line(img, P({0, 0, 0}), P({0, 0.1, 0}), cv::Scalar(0, 160, 0), 2, cv::LINE_AA);
  cv::circle(img, P({0, 0, 0}), 3, cv::Scalar(0, 0, 0), cv::FILLED);
  for (const auto& v : c.views) {
    if (!v.used) continue;
    const Eigen::Vector3d o = v.table_from_camera.translation();
    const Eigen::Vector3d z = v.table_from_camera.linear().col(2);
    const cv::Scalar col = v.missed_step ? cv::Scalar(0, 0, 255) : cv::Scalar(200, 90, 20);
    if (v.background) {  // the background pass: a ring around the object pass's camera at the same angle
      cv::circle(img, P(o), 8, col, 1, cv::LINE_AA);
      continue;
    }
    cv::circle(img, P(o), 5, col, cv::FILLED, cv::LINE_AA);
    cv::arrowedLine(img, P(o), P(o + 0.12 * R * z / std::max(1e-9, z.head<2>().norm())), col, 1, cv::LINE_AA);
    cv::putText(img, std::to_string(v.index), P(o) + cv::Point(6, -6), cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar(0, 0, 0), 1,
                cv::LINE_AA);
  }
  cv::putText(img, fmt::format("camera ring, table frame from above ({:.2f} m across)", 2 * R), cv::Point(8, 16),
              cv::FONT_HERSHEY_SIMPLEX, 0.42, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  cv::putText(img, "x red, y green; cameras blue (rings: background pass), red = missed step", cv::Point(8, 34), cv::FONT_HERSHEY_SIMPLEX, 0.42,
              cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  return img;
}

}  // namespace ngarig::calib
