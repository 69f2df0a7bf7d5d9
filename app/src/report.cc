#include "ngarig/app/report.h"
#include "ngarig/util/image_write.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <map>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <tuple>
#include <vector>

#include "ngarig/acquisition/file_system.h"
#include "ngarig/acquisition/session.h"
#include "ngarig/util/image_read.h"

namespace ngarig::app {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// Rank colours (BGR for OpenCV, and the same as CSS): rank 1 red, 2 orange, 3 yellow, 4 green, ...
const cv::Scalar kRankBgr[] = {{40, 40, 230}, {0, 140, 255}, {0, 215, 230}, {60, 180, 60},
                               {230, 160, 0},  {200, 60, 160}, {140, 140, 140}};
std::string RankCss(int rank) {
  const cv::Scalar& c = kRankBgr[std::min<std::size_t>(static_cast<std::size_t>(std::max(rank, 1) - 1), std::size(kRankBgr) - 1)];
  return fmt::format("rgb({},{},{})", static_cast<int>(c[2]), static_cast<int>(c[1]), static_cast<int>(c[0]));
}

std::string Escape(const std::string& s) {
  std::string o;
  for (char ch : s) {
    switch (ch) {
      case '<': o += "&lt;"; break;
      case '>': o += "&gt;"; break;
      case '&': o += "&amp;"; break;
      case '"': o += "&quot;"; break;
      default: o += ch;
    }
  }
  return o;
}

std::string Base64(const std::vector<uchar>& data) {
  static const char* k = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((data.size() + 2) / 3 * 4);
  std::size_t i = 0;
  for (; i + 2 < data.size(); i += 3) {
    const unsigned v = (data[i] << 16) | (data[i + 1] << 8) | data[i + 2];
    out += {k[(v >> 18) & 63], k[(v >> 12) & 63], k[(v >> 6) & 63], k[v & 63]};
  }
  if (i + 1 == data.size()) {
    const unsigned v = data[i] << 16;
    out += {k[(v >> 18) & 63], k[(v >> 12) & 63], '=', '='};
  } else if (i + 2 == data.size()) {
    const unsigned v = (data[i] << 16) | (data[i + 1] << 8);
    out += {k[(v >> 18) & 63], k[(v >> 12) & 63], k[(v >> 6) & 63], '='};
  }
  return out;
}

// An <img> with the picture embedded; photographs as JPEG (smaller), drawings as PNG. Empty when
// the file cannot be read.
std::string Img(const fs::path& file, const std::string& caption, int max_width_px = 640, bool photo = false) {
  cv::Mat im = util::ReadImage(file.string(), cv::IMREAD_COLOR);
  if (im.empty()) return {};
  if (im.cols > max_width_px) {
    const double s = static_cast<double>(max_width_px) / im.cols;
    cv::resize(im, im, cv::Size(), s, s, cv::INTER_AREA);
  }
  std::vector<uchar> buf;
  cv::imencode(photo ? ".jpg" : ".png", im, buf, photo ? std::vector<int>{cv::IMWRITE_JPEG_QUALITY, 88} : std::vector<int>{});
  return fmt::format("<figure><img alt=\"{0}\" src=\"data:image/{1};base64,{2}\"><figcaption>{0}</figcaption></figure>\n",
                     Escape(caption), photo ? "jpeg" : "png", Base64(buf));
}

std::optional<json> ReadJson(const fs::path& p) {
  std::ifstream in(p);
  if (!in) return std::nullopt;
  try {
    return json::parse(in);
  } catch (const std::exception&) {
    return std::nullopt;
  }
}

std::vector<fs::path> Pngs(const fs::path& folder, const std::string& contains = "") {
  std::vector<fs::path> out;
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) return out;
  for (const auto& e : fs::directory_iterator(folder, ec))
    if (e.is_regular_file() && e.path().extension() == ".png" &&
        (contains.empty() || e.path().filename().string().find(contains) != std::string::npos))
      out.push_back(e.path());
  std::sort(out.begin(), out.end());
  return out;
}

std::string Num(const json& v, int precision = 3) {
  if (v.is_number()) return fmt::format("{:.{}f}", v.get<double>(), precision);
  if (v.is_boolean()) return v.get<bool>() ? "yes" : "no";
  if (v.is_string()) return Escape(v.get<std::string>());
  return "–";
}

}  // namespace

std::vector<fs::path> DrawAxesOnFrames(const fs::path& dir, int views, const fs::path& axes_json,
                                       const fs::path& out_dir) {
  std::vector<fs::path> written;
  const fs::path folder = out_dir.empty() ? dir / "report" : out_dir;
  const auto axes = ReadJson(axes_json.empty() ? dir / "axes.json" : axes_json);
  if (!axes || !axes->contains("axes") || (*axes)["axes"].empty()) return written;
  acq::Session s;
  try {
    s = acq::LoadSession(dir);
  } catch (const std::exception& e) {
    spdlog::warn("report: cannot read the session for the axes overlay: {}", e.what());
    return written;
  }
  std::vector<const acq::ViewRecord*> calibrated;
  for (const auto& v : s.views)
    if (v.status == acq::ViewStatus::kOk && v.camera && v.camera->table_from_camera)
      calibrated.push_back(&v);
  if (calibrated.empty()) return written;
  fs::create_directories(folder);
  const int n = std::min<int>(views, static_cast<int>(calibrated.size()));
  for (int k = 0; k < n; ++k) {
    const acq::ViewRecord& v = *calibrated[static_cast<std::size_t>(k * static_cast<int>(calibrated.size()) / n)];
    cv::Mat im = util::ReadImage(acq::ConfinedPath(dir, v.file, "view").string(), cv::IMREAD_COLOR);
    if (im.empty()) continue;
    const auto& c = *v.camera;
    const auto& p = *c.table_from_camera;
    // camera_from_table = inverse(table_from_camera): R^T, -R^T t.
    cv::Matx33d R_tc(p.R[0], p.R[1], p.R[2], p.R[3], p.R[4], p.R[5], p.R[6], p.R[7], p.R[8]);
    cv::Matx33d R_ct = R_tc.t();
    cv::Vec3d t_ct = -(R_ct * cv::Vec3d(p.t[0], p.t[1], p.t[2]));
    cv::Vec3d rvec;
    cv::Rodrigues(R_ct, rvec);
    cv::Matx33d K(c.K[0], c.K[1], c.K[2], c.K[3], c.K[4], c.K[5], c.K[6], c.K[7], c.K[8]);
    std::vector<double> dist(c.distortion.begin(), c.distortion.end());
    for (const auto& a : (*axes)["axes"]) {
      const auto& sa = a["segment"]["a"];
      const auto& sb = a["segment"]["b"];
      std::vector<cv::Point3d> pts;
      for (int i = 0; i <= 16; ++i) {  // sampled, so that distortion bends the drawn line correctly
        const double f = i / 16.0;
        pts.emplace_back(sa[0].get<double>() * (1 - f) + sb[0].get<double>() * f,
                         sa[1].get<double>() * (1 - f) + sb[1].get<double>() * f,
                         sa[2].get<double>() * (1 - f) + sb[2].get<double>() * f);
      }
      std::vector<cv::Point2d> px;
      cv::projectPoints(pts, rvec, t_ct, K, dist, px);
      const int rank = a.value("rank", 1);
      const cv::Scalar col = kRankBgr[std::min<std::size_t>(static_cast<std::size_t>(std::max(rank, 1) - 1), std::size(kRankBgr) - 1)];
      for (std::size_t i = 1; i < px.size(); ++i) cv::line(im, px[i - 1], px[i], col, 3, cv::LINE_AA);
      cv::putText(im, fmt::format("#{}", rank), px.back() + cv::Point2d(6, 0), cv::FONT_HERSHEY_SIMPLEX, 0.6, col, 2,
                  cv::LINE_AA);
    }
    const fs::path out = folder / fmt::format("axes_view_{:03d}.png", v.index);
    util::WriteImage(out, im);
    written.push_back(out);
  }
  return written;
}

namespace {

// The page's head: the title and the style.
void ReportHead(std::ostream& h, const fs::path& dir, const RunRecord& run) {
  h << "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>" << Escape(run.title)
    << "</title>\n<style>body{font-family:sans-serif;margin:1.5em;max-width:1400px}h1{font-size:1.5em}"
       "section{margin-bottom:2em}figure{display:inline-block;margin:0 .6em .6em 0;vertical-align:top}"
       "figure img{max-width:100%;border:1px solid #ccc}figcaption{font-size:.8em;color:#555}"
       "table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:.2em .5em;text-align:right}"
       "th{background:#eee}td.l{text-align:left}.ok{color:#080}.failed{color:#c00}.warn{color:#a60}"
       "</style></head><body>\n";
  h << "<h1>" << Escape(run.title) << "</h1>\n<p>" << Escape(run.version) << " · " << Escape(dir.string()) << "</p>\n";
}

// The stages with their status, exit code, time, command and note.
void StagesSection(std::ostream& h, const RunRecord& run) {
  // Stages and timings.
  h << "<section id=\"stages\"><h2>Stages</h2><table><tr><th>stage</th><th>status</th><th>exit</th><th>time (s)</th>"
       "<th>command</th><th>note</th></tr>\n";
  double total = 0;
  for (const auto& s : run.stages) {
    total += s.seconds;
    h << "<tr><td class=\"l\">" << s.name << "</td><td class=\"l " << (s.status == "ok" ? "ok" : s.status == "failed" ? "failed" : "")
      << "\">" << s.status << "</td><td>" << s.exit_code << "</td><td>" << fmt::format("{:.2f}", s.seconds)
      << "</td><td class=\"l\"><code>" << Escape(s.command) << "</code></td><td class=\"l\">" << Escape(s.message)
      << "</td></tr>\n";
  }
  h << fmt::format("<tr><th class=\"l\">total</th><td></td><td></td><td>{:.2f}</td><td class=\"l\">peak memory {:.0f} MiB</td><td></td></tr>",
                   total, run.peak_memory_mib)
    << "</table></section>\n";
}

// The run's warnings.
void WarningsSection(std::ostream& h, const RunRecord& run) {
  // Warnings.
  h << "<section id=\"warnings\"><h2>Warnings</h2>";
  if (run.warnings.empty()) h << "<p>none</p>";
  else {
    h << "<ul>";
    for (const auto& w : run.warnings) h << "<li class=\"warn\">" << Escape(w) << "</li>";
    h << "</ul>";
  }
  h << "</section>\n";
}

// The scan: its status and four of its frames.
void ScanSection(std::ostream& h, const fs::path& dir) {
  // The scan.
  h << "<section id=\"scan\"><h2>Scan</h2>";
  try {
    const acq::Session s = acq::LoadSession(dir);
    h << fmt::format("<p>{} object views ok of {}, {} background views; status {}{}</p>", s.GoodViews(acq::Pass::kObject),
                     s.rig.steps, s.GoodViews(acq::Pass::kBackground), acq::SessionStatusName(s.status),
                     s.incomplete_reason.empty() ? "" : " (" + Escape(s.incomplete_reason) + ")");
    int shown = 0;
    for (const auto& v : s.views) {
      if (v.status != acq::ViewStatus::kOk || shown >= 4) continue;
      if (v.index % std::max(1, s.rig.steps / 4) != 0) continue;
      h << Img(acq::ConfinedPath(dir, v.file, "view"),
               fmt::format("view {} at {:.2f}° (commanded {:.2f}°)", v.index, v.reported_deg.value_or(0),
                           v.commanded_deg.value_or(0)),
               320, true);
      ++shown;
    }
  } catch (const std::exception& e) {
    h << "<p class=\"failed\">no session: " << Escape(e.what()) << "</p>";
  }
  h << "</section>\n";
}

// The calibration: its figures, the tags per view, its pictures.
void CalibrationSection(std::ostream& h, const fs::path& dir) {
  // Calibration: its pictures (detected tags, reprojected corners, per-view error plot, camera ring).
  h << "<section id=\"calibration\"><h2>Calibration</h2>";
  if (auto c = ReadJson(dir / "calibration" / "calibration.json")) {
    h << "<table>";
    for (const char* key : {"rms_px", "reprojection_rms_px", "views_used", "views_excluded", "axis_direction"})
      if (c->contains(key))
        h << "<tr><th class=\"l\">" << key << "</th><td>"
          << ((*c)[key].is_number_integer() ? Num((*c)[key], 0)
              : (*c)[key].is_number() ? Num((*c)[key], 3)
                                      : Escape((*c)[key].dump()))
          << "</td></tr>";
    h << "</table>";
  } else {
    h << "<p>no calibration in this session</p>";
  }
  // Per view: the tags found and used (calibration/detections.json), and why the others were not.
  if (auto d = ReadJson(dir / "calibration" / "detections.json"); d && d->contains("views") && (*d)["views"].is_array()) {
    h << "<h3>Tags per view</h3><table id=\"detections\"><tr><th>view</th><th>status</th><th>tags found</th>"
         "<th>used</th><th>rejected: why</th></tr>\n";
    for (const auto& v : (*d)["views"]) {
      std::map<std::string, int> why;
      if (v.contains("tags") && v["tags"].is_array())
        for (const auto& t : v["tags"])
          if (t.value("status", "") == "rejected") ++why[t.contains("reason") && t["reason"].is_string() ? t["reason"].get<std::string>() : "?"];
      std::string reasons;
      for (const auto& [r, n] : why) reasons += (reasons.empty() ? "" : "; ") + std::to_string(n) + " × " + r;
      const std::string status = v.value("status", "");
      h << "<tr><td class=\"l\">" << Escape(v.value("name", "")) << "</td><td class=\"l " << (status == "used" ? "ok" : "failed")
        << "\">" << Escape(status)
        << (v.contains("reason") && v["reason"].is_string() ? ": " + Escape(v["reason"].get<std::string>()) : "") << "</td><td>"
        << Num(v.value("tags_found", json()), 0) << "</td><td>" << Num(v.value("tags_used", json()), 0)
        << "</td><td class=\"l\">" << Escape(reasons) << "</td></tr>\n";
    }
    h << "</table>";
  }
  for (const auto& p : Pngs(dir / "calibration")) h << Img(p, p.filename().string(), 480);
  for (const auto& p : Pngs(dir / "calibration" / "pictures")) h << Img(p, p.filename().string(), 480);
  h << "</section>\n";
}

// The reconstruction: the self-check, the mesh's figures, the truth where there is one, the pictures.
void ReconstructionSection(std::ostream& h, const fs::path& dir) {
  // Reconstruction: silhouettes over the frames, and the mesh from three viewpoints.
  h << "<section id=\"reconstruction\"><h2>Reconstruction</h2>";
  if (auto q = ReadJson(dir / "reconstruction" / "quality.json")) {
    if (q->value("status", std::string("ok")) == "degraded" && q->contains("self_check"))
      h << "<p class=\"failed\"><b>Degraded:</b> "
        << ((*q)["self_check"].value("fell_back_to_hull", false)
                ? "voxel colouring made the reconstruction worse than its visual hull, so the mesh below is the "
                  "visual hull. "
                : "")
        << "Why: " << Escape((*q)["self_check"].value("reason", std::string())) << "</p>";
    if (q->contains("self_check") && (*q)["self_check"].value("colouring_run", false)) {
      // The self-check's figures: the coloured result beside its visual hull.
      const auto& sc = (*q)["self_check"];
      h << "<table><tr><th class=\"l\">self-check</th><th>visual hull</th><th>coloured</th></tr>";
      for (const auto& [key, label, digits] :
           std::vector<std::tuple<const char*, const char*, int>>{{"reprojection_iou_mean", "reprojection IoU mean", 4},
                                                                 {"reprojection_iou_min", "reprojection IoU min", 4},
                                                                 {"components", "components", 0},
                                                                 {"genus", "genus", 0}})
        h << "<tr><th class=\"l\">" << label << "</th><td>" << Num(sc["hull"].value(key, json()), digits) << "</td><td>"
          << Num(sc["coloured"].value(key, json()), digits) << "</td></tr>";
      h << "<tr><th class=\"l\">result</th><td colspan=\"2\">"
        << (sc.value("fell_back_to_hull", false) ? "the visual hull (fell back)" : "the coloured reconstruction") << "</td></tr>";
      h << "</table>";
    }
    h << "<table>";
    if (q->contains("mesh"))
      for (const char* key : {"vertices", "faces", "components", "genus", "euler_characteristic", "boundary_edges", "closed", "manifold"})
        if ((*q)["mesh"].contains(key)) h << "<tr><th class=\"l\">mesh " << key << "</th><td>" << Num((*q)["mesh"][key], 0) << "</td></tr>";
    if (q->contains("options") && (*q)["options"].contains("voxel_mm") && (*q)["options"]["voxel_mm"].is_number())
      h << "<tr><th class=\"l\">voxel edge (mm)</th><td>" << Num((*q)["options"]["voxel_mm"], 3) << "</td></tr>";
    if (q->contains("voxels"))
      for (const char* key : {"hull_voxels", "carved", "final_voxels"})
        if ((*q)["voxels"].contains(key)) h << "<tr><th class=\"l\">" << key << "</th><td>" << Num((*q)["voxels"][key], 0) << "</td></tr>";
    if (q->contains("against_truth")) {
      // A simulated scan: the reconstruction against the object's true mesh (mm, %).
      const auto& t = (*q)["against_truth"];
      auto row = [&](const std::string& label, const json& v, double scale, int digits) {
        if (v.is_number()) h << "<tr><th class=\"l\">" << label << "</th><td>" << Num(v.get<double>() * scale, digits) << "</td></tr>";
      };
      row("accuracy p90 (mm, vs truth)", t.value("accuracy_p90_m", json()), 1e3, 2);
      row("completeness within 2 mm (%)", t.value("completeness", json()), 100, 1);
      row("volume IoU", t.value("volume_iou", json()), 1, 3);
      if (t.contains("observed")) {
        const auto& o = t["observed"];
        row("observed surface (% of truth)", o.value("fraction_of_truth", json()), 100, 1);
        row("observed: accuracy p90 (mm)", o.value("accuracy_p90_m", json()), 1e3, 2);
        row("observed: completeness (%)", o.value("completeness", json()), 100, 1);
      }
    }
    h << "</table>";
  } else {
    h << "<p>no reconstruction in this session</p>";
  }
  for (const auto& p : Pngs(dir / "reconstruction" / "pictures")) h << Img(p, p.filename().string(), 480);
  h << "</section>\n";
}

// The axes: the mesh with its axes, the axes over the frames, the table.
void AxesSection(std::ostream& h, const fs::path& dir) {
  // The axes: the mesh with its axes, the axes over the frames, the table.
  h << "<section id=\"axes\"><h2>Grasping axes</h2>";
  const auto axes = ReadJson(dir / "axes.json");
  if (axes && axes->contains("axes")) {
    for (const auto& p : Pngs(dir / "plan")) h << Img(p, p.filename().string(), p.filename() == "axes.png" ? 900 : 480);
    for (const auto& p : Pngs(dir / "report", "axes_view_")) h << Img(p, "axes on " + p.stem().string(), 480, true);
    h << "<table><tr><th>rank</th><th>score (cm²)</th><th>direction</th><th>point (mm)</th><th>length (mm)</th>"
         "<th>width (mm)</th><th>eigen-gap</th><th>grasp check</th>"
         "<th title=\"Ferrari-Canny epsilon (L1) of the contacts: the wrench resisted in every direction per unit "
         "normal force, torques over the object's radius (docs/nga.md, Grasp quality)\">epsilon</th></tr>\n";
    for (const auto& a : (*axes)["axes"]) {
      const auto& d = a["direction"];
      const auto& p = a["point"];
      h << "<tr><td style=\"color:" << RankCss(a.value("rank", 1)) << "\">#" << a.value("rank", 0) << "</td><td>"
        << fmt::format("{:.1f}", a.value("score_m2", 0.0) * 1e4) << "</td><td>"
        << fmt::format("({:.3f}, {:.3f}, {:.3f})", d[0].get<double>(), d[1].get<double>(), d[2].get<double>()) << "</td><td>"
        << fmt::format("({:.1f}, {:.1f}, {:.1f})", p[0].get<double>() * 1e3, p[1].get<double>() * 1e3, p[2].get<double>() * 1e3)
        << "</td><td>" << fmt::format("{:.1f}", a["segment"].value("length_m", 0.0) * 1e3) << "</td><td>"
        << fmt::format("{:.1f}", a.value("width_m", 0.0) * 1e3) << "</td><td>" << fmt::format("{:.2f}", a.value("eigen_gap", 0.0))
        << (a.value("ill_defined", false) ? " ill-defined" : "") << "</td><td>"
        << (a.contains("checks") && a["checks"].value("passed", false) ? "passed" : "fails") << "</td><td>"
        << (a.contains("checks") && a["checks"].contains("epsilon") ? fmt::format("{:.4f}", a["checks"].value("epsilon", 0.0)) : "-")
        << "</td></tr>\n";
    }
    h << "</table>";
  } else {
    h << "<p>no axes.json in this session</p>";
  }
}

}  // namespace

fs::path WriteReport(const fs::path& dir, const RunRecord& run) {
  std::ostringstream h;
  ReportHead(h, dir, run);
  StagesSection(h, run);
  WarningsSection(h, run);
  ScanSection(h, dir);
  CalibrationSection(h, dir);
  ReconstructionSection(h, dir);
  AxesSection(h, dir);
  // For checks in a headless browser (tests/app/report_test.cc): how many pictures decoded.
  h << "</section>\n<script>window.addEventListener('load',function(){var im=Array.prototype.slice.call(document.images);"
       "document.body.setAttribute('data-images',im.length);document.body.setAttribute('data-images-decoded',"
       "im.filter(function(i){return i.complete&&i.naturalWidth>0;}).length);});</script>\n</body></html>\n";
  const fs::path path = dir / "report.html";
  acq::PosixFileSystem().WriteFileAtomic(path, h.str());
  return path;
}

}  // namespace ngarig::app
