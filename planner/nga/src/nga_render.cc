// A small software rasteriser for the plan's pictures (OpenCV for drawing lines/text and PNG).
#include "ngarig/planner/nga_render.h"
#include "ngarig/util/image_write.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <stdexcept>

namespace ngarig::planner {
namespace {

struct View {
  const char* name;
  Eigen::Vector3d right, up, forward;  // orthographic camera basis (forward into the scene)
};

View MakeView(const char* name, double azimuth_deg, double elevation_deg) {
  // Camera placed at azimuth (from +x towards +y... measured so that azimuth -90 looks along +y) and
  // elevation above the plate, looking at the object.
  const double az = azimuth_deg * std::numbers::pi / 180, el = elevation_deg * std::numbers::pi / 180;
  const Eigen::Vector3d to_camera(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
  View v{name, {}, {}, -to_camera};
  const Eigen::Vector3d world_up = std::abs(el) > 1.5 ? Eigen::Vector3d::UnitY() : Eigen::Vector3d::UnitZ();
  v.right = v.forward.cross(world_up).normalized();
  v.up = v.right.cross(v.forward);
  return v;
}

cv::Scalar Color(int rank) {
  uint8_t c[3];
  RankColor(rank, c);
  return cv::Scalar(c[0], c[1], c[2]);
}

std::string Fmt(double v, int precision = 2) {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(precision);
  s << v;
  return s.str();
}

void RenderView(const TriangleMesh& mesh, const std::vector<Eigen::Vector3d>& normals, const NgaResult& r,
                const View& view, const Eigen::AlignedBox3d& box, const NgaRenderOptions& o, cv::Mat& img) {
  const int w = img.cols, h = img.rows;
  // Fit the box's projection with a margin.
  double lo_x = std::numeric_limits<double>::infinity(), hi_x = -lo_x, lo_y = lo_x, hi_y = -lo_x;
  for (int k = 0; k < 8; ++k) {
    const Eigen::Vector3d c = box.corner(static_cast<Eigen::AlignedBox3d::CornerType>(k));
    lo_x = std::min(lo_x, c.dot(view.right));
    hi_x = std::max(hi_x, c.dot(view.right));
    lo_y = std::min(lo_y, c.dot(view.up));
    hi_y = std::max(hi_y, c.dot(view.up));
  }
  const double scale = 0.86 * std::min(w / std::max(hi_x - lo_x, 1e-9), (h - 30) / std::max(hi_y - lo_y, 1e-9));
  const double cx = 0.5 * (lo_x + hi_x), cy = 0.5 * (lo_y + hi_y);
  auto project = [&](const Eigen::Vector3d& p) {
    return Eigen::Vector3d(0.5 * (w - 1) + scale * (p.dot(view.right) - cx),
                           0.5 * (h - 1) + 15 - scale * (p.dot(view.up) - cy), p.dot(view.forward));
  };
  cv::Mat zbuf(h, w, CV_64F, cv::Scalar(std::numeric_limits<double>::infinity()));
  const Eigen::Vector3d light = (-view.forward + 0.6 * view.up + 0.3 * view.right).normalized();
  std::vector<Eigen::Vector3d> pv(mesh.vertices.size());
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) pv[i] = project(mesh.vertices[i]);
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
    const Eigen::Vector3d& a = pv[mesh.faces[f][0]];
    const Eigen::Vector3d& b = pv[mesh.faces[f][1]];
    const Eigen::Vector3d& c = pv[mesh.faces[f][2]];
    const double area = (b.x() - a.x()) * (c.y() - a.y()) - (b.y() - a.y()) * (c.x() - a.x());
    if (std::abs(area) < 1e-12) continue;
    const Eigen::Vector3d& n = normals[f];
    const bool front = n.dot(view.forward) < 0;
    const double lambert = std::max(0.0, (front ? n : Eigen::Vector3d(-n)).dot(light));
    const double shade = front ? 0.28 + 0.72 * lambert : 0.15 + 0.3 * lambert;  // back faces: dark
    const cv::Vec3b col(static_cast<uint8_t>(std::min(255.0, 205 * shade)),
                        static_cast<uint8_t>(std::min(255.0, 200 * shade)),
                        static_cast<uint8_t>(std::min(255.0, 190 * shade)));
    const int x0 = std::max(0, static_cast<int>(std::floor(std::min({a.x(), b.x(), c.x()}))));
    const int x1 = std::min(w - 1, static_cast<int>(std::ceil(std::max({a.x(), b.x(), c.x()}))));
    const int y0 = std::max(0, static_cast<int>(std::floor(std::min({a.y(), b.y(), c.y()}))));
    const int y1 = std::min(h - 1, static_cast<int>(std::ceil(std::max({a.y(), b.y(), c.y()}))));
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        // Barycentric coordinates of the pixel centre (x, y) (OpenCV convention).
        const double w0 = ((b.x() - x) * (c.y() - y) - (b.y() - y) * (c.x() - x)) / area;
        const double w1 = ((c.x() - x) * (a.y() - y) - (c.y() - y) * (a.x() - x)) / area;
        const double w2 = 1 - w0 - w1;
        if (w0 < -1e-9 || w1 < -1e-9 || w2 < -1e-9) continue;
        const double z = w0 * a.z() + w1 * b.z() + w2 * c.z();
        double& zb = zbuf.at<double>(y, x);
        if (z < zb) {
          zb = z;
          img.at<cv::Vec3b>(y, x) = col;
        }
      }
  }
  auto pt = [&](const Eigen::Vector3d& p) {
    const Eigen::Vector3d q = project(p);
    return cv::Point(static_cast<int>(std::lround(q.x())), static_cast<int>(std::lround(q.y())));
  };
  // The plate (z = 0): a ring around the object.
  const double plate_r = 0.6 * std::max(box.sizes().x(), box.sizes().y()) + 0.01;
  std::vector<cv::Point> ring;
  for (int k = 0; k <= 72; ++k) {
    const double t = 2 * std::numbers::pi * k / 72;
    ring.push_back(pt(Eigen::Vector3d(0.5 * (box.min().x() + box.max().x()) + plate_r * std::cos(t),
                                      0.5 * (box.min().y() + box.max().y()) + plate_r * std::sin(t), 0)));
  }
  cv::polylines(img, ring, false, cv::Scalar(120, 120, 120), 1, cv::LINE_AA);
  // Axes: lowest rank drawn last (on top). The segments are inside the object: drawn as an x-ray.
  for (auto it = r.axes.rbegin(); it != r.axes.rend(); ++it) {
    const NgaAxis& a = *it;
    const cv::Scalar col = Color(a.rank);
    const Eigen::Vector3d ext = 0.12 * std::max(a.segment.length(), 0.02) * a.direction;
    cv::line(img, pt(a.segment.a - ext), pt(a.segment.b + ext), col, 1, cv::LINE_AA);
    cv::line(img, pt(a.segment.a), pt(a.segment.b), cv::Scalar(20, 20, 20), 7, cv::LINE_AA);
    cv::line(img, pt(a.segment.a), pt(a.segment.b), col, 4, cv::LINE_AA);
    if (o.draw_contacts && a.checks.contacts_found) {
      cv::line(img, pt(a.checks.contact_a), pt(a.checks.contact_b), col, 1, cv::LINE_AA);
      for (const auto& c : {a.checks.contact_a, a.checks.contact_b}) {
        cv::circle(img, pt(c), 5, cv::Scalar(20, 20, 20), cv::FILLED, cv::LINE_AA);
        cv::circle(img, pt(c), 3, col, cv::FILLED, cv::LINE_AA);
      }
    }
    const cv::Point label = pt(a.segment.b + ext) + cv::Point(4, -4);
    cv::putText(img, std::to_string(a.rank), label, cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(20, 20, 20), 3,
                cv::LINE_AA);
    cv::putText(img, std::to_string(a.rank), label, cv::FONT_HERSHEY_SIMPLEX, 0.55, col, 1, cv::LINE_AA);
  }
  cv::putText(img, view.name, cv::Point(8, 20), cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(230, 230, 230), 1,
              cv::LINE_AA);
}

}  // namespace

void RankColor(int rank, uint8_t bgr[3]) {
  static const uint8_t kColors[][3] = {{40, 40, 235},  {0, 150, 255},  {0, 230, 230}, {60, 200, 60},
                                       {230, 200, 0},  {235, 90, 40},  {210, 70, 210}, {150, 150, 255}};
  const auto& c = kColors[(std::max(rank, 1) - 1) % 8];
  bgr[0] = c[0];
  bgr[1] = c[1];
  bgr[2] = c[2];
}

BgrImage RenderAxes(const TriangleMesh& mesh, const NgaResult& r, const NgaRenderOptions& o) {
  if (o.view_width_px < 64 || o.view_height_px < 64 || o.view_width_px > 4096 || o.view_height_px > 4096)
    throw std::invalid_argument("render: view size must be 64..4096 px");
  const auto normals = FaceNormals(mesh);
  Eigen::AlignedBox3d box = BoundingBox(mesh);
  box.extend(Eigen::Vector3d(box.min().x(), box.min().y(), 0.0));  // keep the plate in view
  const View views[] = {MakeView("front (from -y)", -90, 0), MakeView("top (from +z)", -90, 89.9),
                        MakeView("oblique", -60, 30)};
  const int legend_h = 22 + 16 * static_cast<int>(std::min<std::size_t>(r.axes.size(), 12));
  const int title_h = o.title.empty() ? 0 : 26;
  cv::Mat canvas(title_h + o.view_height_px + legend_h, 3 * o.view_width_px, CV_8UC3, cv::Scalar(48, 44, 40));
  for (int k = 0; k < 3; ++k) {
    cv::Mat view = canvas(cv::Rect(k * o.view_width_px, title_h, o.view_width_px, o.view_height_px));
    view.setTo(cv::Scalar(64, 58, 52));
    RenderView(mesh, normals, r, views[k], box, o, view);
    cv::rectangle(canvas, cv::Rect(k * o.view_width_px, title_h, o.view_width_px, o.view_height_px),
                  cv::Scalar(30, 30, 30), 1);
  }
  if (!o.title.empty())
    cv::putText(canvas, o.title, cv::Point(8, 18), cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(240, 240, 240), 1,
                cv::LINE_AA);
  int y = title_h + o.view_height_px + 18;
  if (r.axes.empty())
    cv::putText(canvas, "no axes", cv::Point(8, y), cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0, 0, 255), 1,
                cv::LINE_AA);
  for (std::size_t k = 0; k < r.axes.size() && k < 12; ++k, y += 16) {
    const NgaAxis& a = r.axes[k];
    std::ostringstream line;
    line << "#" << a.rank << "  dir (" << Fmt(a.direction.x()) << ", " << Fmt(a.direction.y()) << ", "
         << Fmt(a.direction.z()) << ")  score " << Fmt(a.score_m2 * 1e4, 1) << " cm2  gap " << Fmt(a.eigen_gap)
         << (a.ill_defined ? " ILL-DEFINED" : "") << "  width " << Fmt(a.checks.width_m * 1000, 0) << " mm  "
         << (a.checks.passed ? "grasp ok" : "grasp FAILS");
    const std::string s = line.str();
    cv::rectangle(canvas, cv::Rect(8, y - 10, 12, 12), Color(a.rank), cv::FILLED);
    cv::putText(canvas, s, cv::Point(26, y), cv::FONT_HERSHEY_SIMPLEX, 0.42, cv::Scalar(230, 230, 230), 1,
                cv::LINE_AA);
  }
  BgrImage out;
  out.width = canvas.cols;
  out.height = canvas.rows;
  out.data.assign(canvas.data, canvas.data + canvas.total() * canvas.elemSize());
  return out;
}

void RenderAxesPng(const TriangleMesh& mesh, const NgaResult& r, const std::filesystem::path& png,
                   const NgaRenderOptions& o) {
  BgrImage img = RenderAxes(mesh, r, o);
  const cv::Mat m(img.height, img.width, CV_8UC3, img.data.data());
  if (png.has_parent_path()) std::filesystem::create_directories(png.parent_path());
  util::WriteImage(png, m);
}

}  // namespace ngarig::planner
