#include "ngarig/planner/mesh_preview.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <opencv2/imgproc.hpp>

#include "ngarig/planner/voxel_surface.h"

namespace ngarig::planner {

Eigen::Isometry3d LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target, const Eigen::Vector3d& up) {
  const Eigen::Vector3d z = (target - eye).normalized();  // optical axis
  Eigen::Vector3d x = z.cross(up);                        // image right (OpenCV: y down)
  if (x.norm() < 1e-9) x = z.cross(Eigen::Vector3d::UnitX());
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear().col(0) = x;
  T.linear().col(1) = y;
  T.linear().col(2) = z;
  T.translation() = eye;
  return T;
}

namespace {

struct Projected {
  std::vector<Eigen::Vector2d> px;
  std::vector<Eigen::Vector3d> cam;
  std::vector<uint8_t> ok;
};

Projected ProjectAll(const TriangleMesh& mesh, const calib::CameraIntrinsics& camera, const Eigen::Isometry3d& table_from_camera) {
  const Eigen::Isometry3d camera_from_table = table_from_camera.inverse();
  Projected p;
  p.px.resize(mesh.vertices.size());
  p.cam.resize(mesh.vertices.size());
  p.ok.assign(mesh.vertices.size(), 0);
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    p.cam[i] = camera_from_table * mesh.vertices[i];
    if (p.cam[i].z() <= 1e-6) continue;
    const auto q = camera.Project(p.cam[i]);
    if (!q || !q->allFinite() || std::abs(q->x()) > 1e6 || std::abs(q->y()) > 1e6) continue;
    p.px[i] = *q;
    p.ok[i] = 1;
  }
  return p;
}

}  // namespace

cv::Mat RenderShaded(const TriangleMesh& mesh, const calib::CameraIntrinsics& camera,
                     const Eigen::Isometry3d& table_from_camera, const cv::Scalar& background) {
  const int w = camera.width_px, h = camera.height_px;
  cv::Mat img(h, w, CV_8UC3, background);
  std::vector<float> zbuf(static_cast<std::size_t>(w) * static_cast<std::size_t>(h), std::numeric_limits<float>::infinity());
  const Projected p = ProjectAll(mesh, camera, table_from_camera);
  const bool colours = mesh.HasColors();
  for (const auto& f : mesh.faces) {
    const int a = f[0], b = f[1], c = f[2];
    if (!p.ok[static_cast<std::size_t>(a)] || !p.ok[static_cast<std::size_t>(b)] || !p.ok[static_cast<std::size_t>(c)]) continue;
    const Eigen::Vector3d& A = p.cam[static_cast<std::size_t>(a)];
    const Eigen::Vector3d& B = p.cam[static_cast<std::size_t>(b)];
    const Eigen::Vector3d& C = p.cam[static_cast<std::size_t>(c)];
    Eigen::Vector3d n = (B - A).cross(C - A);
    if (n.norm() <= 0) continue;
    n.normalize();
    const Eigen::Vector3d centroid = (A + B + C) / 3.0;
    const double facing = -n.dot(centroid.normalized());  // > 0: front face (light at the camera)
    Eigen::Vector3d base(0.72, 0.72, 0.72);               // linear RGB
    if (colours)
      base = ((mesh.colors[static_cast<std::size_t>(a)] + mesh.colors[static_cast<std::size_t>(b)] +
               mesh.colors[static_cast<std::size_t>(c)]) / 3.0f).cast<double>();
    Eigen::Vector3d lin;
    if (facing > 0) {
      lin = base * (0.15 + 0.85 * facing);
    } else {
      lin = Eigen::Vector3d(0.35, 0.04, 0.03) * (0.3 + 0.7 * -facing);  // back face: seen through a hole
    }
    const cv::Vec3b col(static_cast<uint8_t>(LinearToSrgb8(static_cast<float>(lin.z()))),
                        static_cast<uint8_t>(LinearToSrgb8(static_cast<float>(lin.y()))),
                        static_cast<uint8_t>(LinearToSrgb8(static_cast<float>(lin.x()))));
    const Eigen::Vector2d& pa = p.px[static_cast<std::size_t>(a)];
    const Eigen::Vector2d& pb = p.px[static_cast<std::size_t>(b)];
    const Eigen::Vector2d& pc = p.px[static_cast<std::size_t>(c)];
    const double area = (pb - pa).x() * (pc - pa).y() - (pb - pa).y() * (pc - pa).x();
    if (std::abs(area) < 1e-12) continue;
    const int x0 = std::max(0, static_cast<int>(std::ceil(std::min({pa.x(), pb.x(), pc.x()}))));
    const int x1 = std::min(w - 1, static_cast<int>(std::floor(std::max({pa.x(), pb.x(), pc.x()}))));
    const int y0 = std::max(0, static_cast<int>(std::ceil(std::min({pa.y(), pb.y(), pc.y()}))));
    const int y1 = std::min(h - 1, static_cast<int>(std::floor(std::max({pa.y(), pb.y(), pc.y()}))));
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        const Eigen::Vector2d q(x, y);
        const double l1 = ((pc - pb).x() * (q - pb).y() - (pc - pb).y() * (q - pb).x()) / area;
        const double l2 = ((pa - pc).x() * (q - pc).y() - (pa - pc).y() * (q - pc).x()) / area;
        const double l3 = 1 - l1 - l2;
        if (l1 < 0 || l2 < 0 || l3 < 0) continue;
        const float z = static_cast<float>(l1 * A.z() + l2 * B.z() + l3 * C.z());
        float& zb = zbuf[static_cast<std::size_t>(y) * static_cast<std::size_t>(w) + static_cast<std::size_t>(x)];
        if (z < zb) {
          zb = z;
          img.at<cv::Vec3b>(y, x) = col;
        }
      }
  }
  return img;
}

cv::Mat RenderThreeViews(const TriangleMesh& mesh, int tile, const std::string& title) {
  const Eigen::AlignedBox3d box = BoundingBox(mesh);
  const Eigen::Vector3d c = box.center();
  const double r = std::max(1e-3, 0.5 * box.sizes().norm());
  calib::CameraIntrinsics cam;
  cam.width_px = tile;
  cam.height_px = tile;
  cam.fx_px = cam.fy_px = 1.25 * tile;
  cam.cx_px = cam.cy_px = (tile - 1) / 2.0;
  const double d = 1.1 * r * 1.25 * 2.0;
  struct V {
    const char* name;
    double az, el;
  };
  const V views[3] = {{"front (from -y)", -90, 12}, {"side (from +x)", 0, 12}, {"above", -60, 65}};
  std::vector<cv::Mat> tiles;
  for (const auto& v : views) {
    const double az = v.az * std::numbers::pi / 180, el = v.el * std::numbers::pi / 180;
    const Eigen::Vector3d eye = c + d * Eigen::Vector3d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
    cv::Mat img = RenderShaded(mesh, cam, LookAt(eye, c));
    cv::putText(img, v.name, cv::Point(10, 24), cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(230, 230, 230), 1, cv::LINE_AA);
    tiles.push_back(img);
  }
  cv::Mat out;
  cv::hconcat(tiles, out);
  if (!title.empty()) {
    cv::Mat bar(28, out.cols, CV_8UC3, cv::Scalar(20, 20, 20));
    cv::putText(bar, title, cv::Point(10, 20), cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(240, 240, 240), 1, cv::LINE_AA);
    cv::vconcat(bar, out, out);
  }
  return out;
}

cv::Mat RenderMask(const TriangleMesh& mesh, const calib::CameraIntrinsics& camera, const Eigen::Isometry3d& table_from_camera) {
  cv::Mat mask(camera.height_px, camera.width_px, CV_8UC1, cv::Scalar(0));
  const Projected p = ProjectAll(mesh, camera, table_from_camera);
  constexpr int kShift = 4;
  constexpr double kScale = 1 << kShift;
  for (const auto& f : mesh.faces) {
    cv::Point pts[3];
    bool ok = true;
    for (int k = 0; k < 3; ++k) {
      const auto i = static_cast<std::size_t>(f[k]);
      if (!p.ok[i]) {
        ok = false;
        break;
      }
      pts[k] = cv::Point(static_cast<int>(std::lround(p.px[i].x() * kScale)), static_cast<int>(std::lround(p.px[i].y() * kScale)));
    }
    if (!ok) continue;
    // A triangle whose pixels (its box, one pixel wider than fillConvexPoly can reach) are all set
    // already changes nothing: skipped (a closed mesh's back and inner faces mostly; the mask is the
    // same, the fill calls are the cost at 1 mm: ~500 k small triangles per view).
    const int x0 = std::max(0, (std::min({pts[0].x, pts[1].x, pts[2].x}) >> kShift) - 1);
    const int x1 = std::min(mask.cols - 1, (std::max({pts[0].x, pts[1].x, pts[2].x}) >> kShift) + 2);
    const int y0 = std::max(0, (std::min({pts[0].y, pts[1].y, pts[2].y}) >> kShift) - 1);
    const int y1 = std::min(mask.rows - 1, (std::max({pts[0].y, pts[1].y, pts[2].y}) >> kShift) + 2);
    bool all_set = x0 <= x1 && y0 <= y1 && x1 - x0 < 8 && y1 - y0 < 8;
    for (int y = y0; all_set && y <= y1; ++y) {
      const uint8_t* row = mask.ptr<uint8_t>(y);
      for (int x = x0; x <= x1; ++x)
        if (!row[x]) {
          all_set = false;
          break;
        }
    }
    if (!all_set) cv::fillConvexPoly(mask, pts, 3, cv::Scalar(255), cv::LINE_8, kShift);
  }
  return mask;
}

cv::Mat MaskOverlay(const cv::Mat& bgr, const cv::Mat& mask, const cv::Mat& other) {
  cv::Mat out = bgr.clone();
  cv::Mat tint(out.size(), CV_8UC3, cv::Scalar(0, 255, 0));
  cv::Mat blended;
  cv::addWeighted(out, 0.75, tint, 0.25, 0, blended);
  blended.copyTo(out, mask);
  std::vector<std::vector<cv::Point>> contours;
  cv::findContours(mask.clone(), contours, cv::RETR_LIST, cv::CHAIN_APPROX_NONE);
  cv::drawContours(out, contours, -1, cv::Scalar(0, 255, 0), 1);
  if (!other.empty()) {
    contours.clear();
    cv::findContours(other.clone(), contours, cv::RETR_LIST, cv::CHAIN_APPROX_NONE);
    cv::drawContours(out, contours, -1, cv::Scalar(0, 0, 255), 1);
  }
  return out;
}

cv::Mat Montage(const std::vector<cv::Mat>& images, int cols, int tile_width) {
  if (images.empty()) return {};
  int tile_h = 0;
  std::vector<cv::Mat> scaled;
  for (const auto& im : images) {
    cv::Mat s;
    const double k = static_cast<double>(tile_width) / im.cols;
    cv::resize(im, s, cv::Size(tile_width, static_cast<int>(std::lround(im.rows * k))), 0, 0, cv::INTER_AREA);
    if (s.channels() == 1) cv::cvtColor(s, s, cv::COLOR_GRAY2BGR);
    tile_h = std::max(tile_h, s.rows);
    scaled.push_back(s);
  }
  const int rows = (static_cast<int>(scaled.size()) + cols - 1) / cols;
  cv::Mat out(rows * tile_h, cols * tile_width, CV_8UC3, cv::Scalar(0, 0, 0));
  for (std::size_t i = 0; i < scaled.size(); ++i) {
    const int r = static_cast<int>(i) / cols, c = static_cast<int>(i) % cols;
    scaled[i].copyTo(out(cv::Rect(c * tile_width, r * tile_h, scaled[i].cols, scaled[i].rows)));
  }
  return out;
}

}  // namespace ngarig::planner
