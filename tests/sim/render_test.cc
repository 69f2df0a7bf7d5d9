// The simulated rig: the teapot's topology, the renderer's pixel convention, ground truth consistency,
// determinism, the sensor model, AprilTag detection against ground truth, the rig file, SimCamera and the
// session writer (docs/sim-rig.md).
#include <apriltag/apriltag.h>
#include <apriltag/tag36h11.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <numbers>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "ngarig/acquisition/session.h"
#include "ngarig/planner/mesh.h"
#include "ngarig/sim/render.h"
#include "ngarig/sim/render_camera.h"
#include "ngarig/sim/render_session.h"
#include "ngarig/sim/rig.h"
#include "ngarig/sim/teapot.h"
#include "ngarig/test/support.h"

namespace ngarig::sim {
namespace {

constexpr double kPi = std::numbers::pi;

// Moller-Trumbore against every triangle (the tests do not use the renderer's BVH).
bool RayHitsMesh(const planner::TriangleMesh& m, const Eigen::Vector3d& o, const Eigen::Vector3d& d) {
  for (const auto& f : m.faces) {
    const Eigen::Vector3d a = m.vertices[f[0]], e1 = m.vertices[f[1]] - a, e2 = m.vertices[f[2]] - a;
    const Eigen::Vector3d p = d.cross(e2);
    const double det = e1.dot(p);
    if (std::abs(det) < 1e-18) continue;
    const Eigen::Vector3d s = o - a;
    const double u = s.dot(p) / det;
    if (u < 0 || u > 1) continue;
    const Eigen::Vector3d q = s.cross(e1);
    const double v = d.dot(q) / det;
    if (v < 0 || u + v > 1) continue;
    if (e2.dot(q) / det > 0) return true;
  }
  return false;
}

// One scene for the tests that use the default rig (building the teapot and the BVH takes a moment).
std::shared_ptr<const Scene> DefaultScene(bool noise) {
  static std::shared_ptr<const Scene> with_noise, without;
  auto& s = noise ? with_noise : without;
  if (!s) {
    RigConfig rig;
    rig.sensor.noise = noise;
    s = std::make_shared<const Scene>(rig);
  }
  return s;
}

// ------------------------------------------------------------------------------------------ teapot

TEST(Teapot, IsAClosedOrientedSolidOfGenusOne) {
  const planner::TriangleMesh m = MakeTeapot();
  const planner::MeshTopology t = planner::AnalyzeTopology(m);
  EXPECT_TRUE(t.closed);
  EXPECT_TRUE(t.manifold);
  EXPECT_TRUE(t.oriented);
  EXPECT_EQ(t.components, 1);
  EXPECT_EQ(t.euler, 0);  // V - E + F = 2 - 2g
  EXPECT_EQ(t.genus, 1);
  EXPECT_GT(planner::SignedVolume(m), 0);
  EXPECT_GT(m.faces.size(), 15000u);  // the benchmark's ~20k-triangle object
  EXPECT_LT(m.faces.size(), 25000u);
  std::cout << "[teapot] " << m.vertices.size() << " vertices, " << m.faces.size() << " triangles, volume "
            << planner::SignedVolume(m) * 1e3 << " L, area " << planner::SurfaceArea(m) << " m^2\n";
}

TEST(Teapot, HasThePapersSizeAndStandsOnThePlate) {
  const planner::TriangleMesh m = MakeTeapot();
  const auto box = planner::BoundingBox(m);
  // Newell's units x 0.055 (body radius 2.0 -> 0.11 m): base at z = 0, knob at 3.15, body +-2 in y,
  // handle to -3.0, spout to ~3.43 in x.
  EXPECT_NEAR(box.min().z(), 0.0, 1e-12);
  EXPECT_NEAR(box.max().z(), 3.15 * 0.055, 1e-9);
  EXPECT_NEAR(box.max().y(), 0.11, 2e-4);
  EXPECT_NEAR(box.min().y(), -0.11, 2e-4);
  EXPECT_NEAR(box.min().x(), -3.0 * 0.055, 1e-3);
  EXPECT_GT(box.max().x(), 3.3 * 0.055);
  // the body is round about the turntable axis: at the widest (z = 0.9 units) every body vertex lies
  // at radius 0.11
  int n = 0;
  for (const auto& v : m.vertices)
    if (std::abs(v.z() - 0.9 * 0.055) < 1e-9 && std::abs(v.y()) > 0.05) {
      EXPECT_NEAR(std::hypot(v.x(), v.y()), 0.11, 1e-9);
      ++n;
    }
  EXPECT_GT(n, 20);
  // flat base: the bottom disc is at z = 0
  int base = 0;
  for (const auto& v : m.vertices) base += std::abs(v.z()) < 1e-12;
  EXPECT_GT(base, 100);
}

TEST(Teapot, HandleHoleIsOpenAndSpoutIsSolid) {
  const planner::TriangleMesh m = MakeTeapot();
  const double s = 0.055;
  // through the handle's hole (between the handle and the body, at x = -2.35, z = 1.35 units) along y
  EXPECT_FALSE(RayHitsMesh(m, Eigen::Vector3d(-2.35 * s, -1.0, 1.35 * s), Eigen::Vector3d(0, 1, 0)));
  // through the handle itself (x = -2.85) it hits
  EXPECT_TRUE(RayHitsMesh(m, Eigen::Vector3d(-2.85 * s, -1.0, 1.5 * s), Eigen::Vector3d(0, 1, 0)));
  // down into the spout's tip (capped: a solid spout) it hits the cap
  EXPECT_TRUE(RayHitsMesh(m, Eigen::Vector3d(3.0 * s, 0, 1.0), Eigen::Vector3d(0, 0, -1)));
}

TEST(Teapot, PatchParserNamesBadLines) {
  EXPECT_EQ(NewellTeapotPatches().patches.size(), 32u);
  EXPECT_EQ(NewellTeapotPatches().points.size(), 306u);
  EXPECT_THROW(ParseBezierPatches("1\n1,2,3\n", "bad"), std::invalid_argument);
  EXPECT_THROW(ParseBezierPatches("1\n1,2,3,4,5,6,7,8,9,10,11,12,13,14,15,99\n1\n0,0,0\n", "bad"), std::invalid_argument);
  TeapotOptions o;
  o.tube_around = 7;
  EXPECT_THROW(o.Check(), std::invalid_argument);
}

// ------------------------------------------------------------------------------------------ renderer

// A rig with a black room and flat ambient light: only the object shows, with albedo x 1.
RigConfig DarkRig() {
  RigConfig rig;
  rig.plate.color = Eigen::Vector3d::Zero();
  rig.background.floor_color = Eigen::Vector3d::Zero();
  rig.background.backdrop_color = Eigen::Vector3d::Zero();
  rig.light.intensity = 0;
  rig.light.ambient = 1;
  rig.light.shadows = false;
  rig.sensor.noise = false;
  rig.object.material = "uniform";
  rig.object.color = Eigen::Vector3d(1, 1, 1);
  rig.object.specular = 0;
  // one board, hidden below the floor
  calib::BoardLayout L;
  calib::Board b;
  b.name = "hidden";
  b.rows = 1;
  b.cols = 1;
  b.table_from_board = calib::BoardPose({0.3, 0, -5.0}, -90, 0);
  L.boards.push_back(b);
  rig.boards = L;
  return rig;
}

// A flat disc of radius r (a 64-gon) around c_cam in the plane z_cam = const, facing the camera: under
// the pinhole model its image is a scaled copy, so its centroid is the projection of its centre
// (a 3D dot would not be: perspective shifts the centroid of a solid by ~(r/z)^2 f tan(angle)).
void AddDisc(planner::TriangleMesh& m, const Eigen::Isometry3d& world_from_camera, const Eigen::Vector3d& c_cam,
             double r) {
  const int o = static_cast<int>(m.vertices.size());
  m.vertices.push_back(world_from_camera * c_cam);
  constexpr int kN = 64;
  for (int i = 0; i < kN; ++i) {
    const double a = 2 * kPi * i / kN;
    m.vertices.push_back(world_from_camera * (c_cam + r * Eigen::Vector3d(std::cos(a), std::sin(a), 0)));
  }
  for (int i = 0; i < kN; ++i) m.faces.emplace_back(o, o + 1 + (i + 1) % kN, o + 1 + i);
}

// The pixel convention: small flat dots at known 3D points appear (intensity centroid) at Project() of
// their centres, in the middle and towards the distorted corners of the image.
TEST(Render, DotsAppearAtTheirProjectedPosition) {
  const RigConfig rig = DarkRig();
  const calib::CameraIntrinsics& K = rig.camera;
  const Eigen::Isometry3d wc = rig.WorldFromCamera();
  const std::vector<Eigen::Vector2d> targets = {{320.3, 240.7}, {100.2, 80.6}, {560.8, 420.1}, {30.4, 450.3}, {610.6, 25.9}};
  planner::TriangleMesh dots;
  std::vector<Eigen::Vector3d> centres_cam;
  for (const auto& px : targets) {
    const Eigen::Vector3d ray = K.Unproject(px);
    const Eigen::Vector3d c_cam = ray * (0.42 / ray.z());
    centres_cam.push_back(c_cam);
    AddDisc(dots, wc, c_cam, 0.005);  // world = table at 0 deg; 6.7 px radius
  }
  auto scene = std::make_shared<const Scene>(rig, dots);
  const Renderer r(scene);
  const LinearFrame f = r.RenderLinear(0.0);
  double worst = 0;
  for (std::size_t i = 0; i < targets.size(); ++i) {
    const Eigen::Vector2d expect = *K.Project(centres_cam[i]);
    double sw = 0, sx = 0, sy = 0;
    for (int y = static_cast<int>(expect.y()) - 12; y <= static_cast<int>(expect.y()) + 12; ++y)
      for (int x = static_cast<int>(expect.x()) - 12; x <= static_cast<int>(expect.x()) + 12; ++x) {
        if (x < 0 || y < 0 || x >= K.width_px || y >= K.height_px) continue;
        const double w = f.radiance.at<cv::Vec3f>(y, x)[1];
        sw += w;
        sx += w * x;
        sy += w * y;
      }
    ASSERT_GT(sw, 1.0) << "dot " << i << " not rendered";
    const Eigen::Vector2d got(sx / sw, sy / sw);
    const double e = (got - expect).norm();
    worst = std::max(worst, e);
    EXPECT_LT(e, 0.05) << "dot " << i << " at " << got.transpose() << ", Project() says " << expect.transpose();
    // its area is the 64-gon's, scaled by the distortion's local Jacobian
    const Eigen::Vector2d xn(centres_cam[i].x() / centres_cam[i].z(), centres_cam[i].y() / centres_cam[i].z());
    constexpr double h = 1e-6;
    Eigen::Matrix2d J;
    J.col(0) = (K.Distort(xn + Eigen::Vector2d(h, 0)) - K.Distort(xn - Eigen::Vector2d(h, 0))) / (2 * h);
    J.col(1) = (K.Distort(xn + Eigen::Vector2d(0, h)) - K.Distort(xn - Eigen::Vector2d(0, h))) / (2 * h);
    const double polygon = 0.5 * 64 * std::sin(2 * kPi / 64) * std::pow(0.005 / 0.42, 2);
    EXPECT_NEAR(sw, polygon * K.fx_px * K.fy_px * J.determinant(), 0.01 * sw) << "dot " << i;
  }
  std::cout << "[pixel convention] worst dot centroid error " << worst << " px (5 dots, 6.7 px radius)\n";
}

// The silhouette of a mesh projected with Project(): the fraction of an s x s grid of sample points in
// each pixel that fall inside a projected triangle (straight edges between projected vertices: for
// triangles a few pixels wide the distortion's curvature is ~1e-3 px).
cv::Mat ProjectedCoverage(const planner::TriangleMesh& m, const calib::CameraIntrinsics& K,
                          const Eigen::Isometry3d& camera_from_table, int s) {
  cv::Mat hits(K.height_px * s, K.width_px * s, CV_8UC1, cv::Scalar(0));
  std::vector<Eigen::Vector2d> p(m.vertices.size());
  for (std::size_t i = 0; i < p.size(); ++i) p[i] = *K.Project(camera_from_table * m.vertices[i]);
  for (const auto& f : m.faces) {
    const Eigen::Vector2d a = p[f[0]], b = p[f[1]], c = p[f[2]];
    const double area = (b - a).x() * (c - a).y() - (b - a).y() * (c - a).x();
    if (area == 0) continue;
    // sample (i, j) sits at image position ((i + 0.5) / s - 0.5, (j + 0.5) / s - 0.5)
    const Eigen::Vector2d lo = a.cwiseMin(b).cwiseMin(c), hi = a.cwiseMax(b).cwiseMax(c);
    const int i0 = std::max(0, static_cast<int>(std::floor((lo.x() + 0.5) * s - 0.5)));
    const int i1 = std::min(hits.cols - 1, static_cast<int>(std::ceil((hi.x() + 0.5) * s - 0.5)));
    const int j0 = std::max(0, static_cast<int>(std::floor((lo.y() + 0.5) * s - 0.5)));
    const int j1 = std::min(hits.rows - 1, static_cast<int>(std::ceil((hi.y() + 0.5) * s - 0.5)));
    for (int j = j0; j <= j1; ++j)
      for (int i = i0; i <= i1; ++i) {
        const Eigen::Vector2d q((i + 0.5) / s - 0.5, (j + 0.5) / s - 0.5);
        const double w0 = ((b - q).x() * (c - q).y() - (b - q).y() * (c - q).x()) / area;
        const double w1 = ((c - q).x() * (a - q).y() - (c - q).y() * (a - q).x()) / area;
        if (w0 >= 0 && w1 >= 0 && w0 + w1 <= 1) hits.at<uint8_t>(j, i) = 1;
      }
  }
  cv::Mat cov(K.height_px, K.width_px, CV_32FC1, cv::Scalar(0));
  for (int y = 0; y < K.height_px; ++y)
    for (int x = 0; x < K.width_px; ++x) {
      int n = 0;
      for (int j = 0; j < s; ++j)
        for (int i = 0; i < s; ++i) n += hits.at<uint8_t>(y * s + j, x * s + i);
      cov.at<float>(y, x) = static_cast<float>(n) / (s * s);
    }
  return cov;
}

// The ground-truth mask equals the silhouette of the ground-truth mesh projected with Project().
TEST(Render, MaskEqualsTheProjectedMeshSilhouette) {
  const auto scene = DefaultScene(false);
  const Renderer r(scene);
  const calib::CameraIntrinsics& K = scene->rig().camera;
  for (double angle : {0.0, 72.0, 198.0}) {
    const LinearFrame f = r.RenderLinear(angle);
    const cv::Mat mask = Renderer::Mask(f.coverage);
    const cv::Mat proj_cov = ProjectedCoverage(scene->object(), K, scene->rig().TableFromCamera(angle).inverse(), 8);
    const cv::Mat proj = Renderer::Mask(proj_cov);
    const double inter = cv::countNonZero(mask & proj), uni = cv::countNonZero(mask | proj);
    const double iou = inter / uni;
    const double area_render = cv::sum(f.coverage)[0], area_proj = cv::sum(proj_cov)[0];
    std::cout << "[mask] view at " << angle << " deg: IoU " << iou << " (" << cv::countNonZero(mask)
              << " px); silhouette area rendered " << area_render << " px^2, projected " << area_proj << " px^2\n";
    EXPECT_GE(iou, 0.99);
    EXPECT_NEAR(area_render, area_proj, 0.002 * area_proj);
  }
}

TEST(Render, SameSeedGivesIdenticalBytes) {
  const auto scene = DefaultScene(true);
  const Renderer a(scene), b(scene);
  const cv::Mat x = a.Render(36.0, 7), y = b.Render(36.0, 7), z = a.Render(36.0, 8);
  ASSERT_EQ(x.total() * x.elemSize(), y.total() * y.elemSize());
  EXPECT_EQ(std::memcmp(x.data, y.data, x.total() * x.elemSize()), 0);
  EXPECT_GT(cv::norm(x, z, cv::NORM_L1), 0);
  // a second scene built from the same rig, rendered with 2 threads: still the same bytes
  RigConfig rig = scene->rig();
  rig.quality.threads = 2;
  const Renderer c(std::make_shared<const Scene>(rig));
  const cv::Mat w = c.Render(36.0, 7);
  EXPECT_EQ(std::memcmp(x.data, w.data, x.total() * x.elemSize()), 0);
}

// The sensor: the difference of two seeds' frames has the variance of shot + read noise.
TEST(Render, NoiseFollowsTheSensorModel) {
  RigConfig rig;
  rig.sensor.response = "linear";
  auto scene = std::make_shared<const Scene>(rig);
  const Renderer r(scene);
  const LinearFrame f = r.RenderLinear(0.0);
  const cv::Mat a = r.Expose(f.radiance, 1), b = r.Expose(f.radiance, 2);
  const double fw = rig.sensor.full_well_e, rn = rig.sensor.read_noise_e;
  double sz2 = 0;
  int n = 0;
  for (int y = 0; y < a.rows; ++y)
    for (int x = 0; x < a.cols * 3; ++x) {
      const double L = f.radiance.ptr<float>(y)[x];
      if (L < 0.05 || L > 0.9) continue;  // away from the clipping ends
      const double sigma = 255.0 * std::sqrt(L * fw + rn * rn) / fw;
      const double d = static_cast<double>(a.ptr<uint8_t>(y)[x]) - b.ptr<uint8_t>(y)[x];
      sz2 += d * d / (2 * sigma * sigma + 2.0 / 12);  // + the two quantisation errors
      ++n;
    }
  ASSERT_GT(n, 100000);
  const double var = sz2 / n;
  std::cout << "[noise] normalised variance of seed differences " << var << " over " << n << " samples (1 = model)\n";
  EXPECT_NEAR(var, 1.0, 0.08);
}

TEST(Render, BackgroundFramesHaveNoObject) {
  const auto scene = DefaultScene(false);
  const Renderer r(scene);
  const LinearFrame bg = r.RenderBackground(54.0);
  EXPECT_EQ(cv::countNonZero(bg.coverage), 0);
  const LinearFrame obj = r.RenderLinear(54.0);
  EXPECT_GT(cv::countNonZero(obj.coverage), 10000);
}

TEST(Render, TruthFollowsTheTurntable) {
  const auto scene = DefaultScene(false);
  const Renderer r(scene);
  const RigConfig& rig = scene->rig();
  const Eigen::Vector3d c0 = rig.TableFromCamera(0).translation();
  for (double a : {18.0, 90.0, 342.0}) {
    const ViewTruth vt = r.Truth(a);
    EXPECT_DOUBLE_EQ(vt.turntable_deg, a);
    // the camera centre seen from the table turns by -a about z
    const Eigen::Vector3d expect = Eigen::AngleAxisd(-a * kPi / 180, Eigen::Vector3d::UnitZ()) * c0;
    EXPECT_LT((vt.table_from_camera.translation() - expect).norm(), 1e-12);
    // corners are Project() of the table-frame corners
    const Eigen::Isometry3d cam_from_table = vt.table_from_camera.inverse();
    int visible = 0;
    for (const TagTruth& t : vt.tags) {
      if (!t.fully_visible) continue;
      ++visible;
      for (int k = 0; k < 4; ++k) {
        const auto p = rig.camera.Project(cam_from_table * t.corners_table[k]);
        ASSERT_TRUE(p);
        EXPECT_LT((*p - t.corners_px[k]).norm(), 1e-9);
        EXPECT_TRUE(t.corner_visible[k]);
      }
    }
    EXPECT_GT(visible, 15) << "at " << a << " deg";
  }
}

// ------------------------------------------------------------------------------------------ apriltag

struct Detector {
  apriltag_family_t* family = tag36h11_create();
  apriltag_detector_t* td = apriltag_detector_create();
  Detector() {
    apriltag_detector_add_family(td, family);
    td->quad_decimate = 1.0f;
    td->refine_edges = true;
    td->nthreads = 1;
  }
  ~Detector() {
    apriltag_detector_destroy(td);
    tag36h11_destroy(family);
  }
  std::map<int, std::array<Eigen::Vector2d, 4>> Detect(const cv::Mat& gray) {
    image_u8_t im{gray.cols, gray.rows, static_cast<int32_t>(gray.step), gray.data};
    zarray_t* dets = apriltag_detector_detect(td, &im);
    std::map<int, std::array<Eigen::Vector2d, 4>> out;
    for (int i = 0; i < zarray_size(dets); ++i) {
      apriltag_detection_t* d;
      zarray_get(dets, i, &d);
      for (int k = 0; k < 4; ++k) out[d->id][k] = Eigen::Vector2d(d->p[k][0], d->p[k][1]);
    }
    apriltag_detections_destroy(dets);
    return out;
  }
};

cv::Mat Gray(const cv::Mat& bgr, bool linearise) {
  cv::Mat g;
  cv::cvtColor(bgr, g, cv::COLOR_BGR2GRAY);
  if (linearise) {  // invert the sRGB curve (see docs/sim-rig.md: edge bias)
    cv::Mat lut(1, 256, CV_8U);
    for (int i = 0; i < 256; ++i) {
      const double v = i / 255.0;
      lut.at<uint8_t>(i) = cv::saturate_cast<uint8_t>(255.0 * (v <= 0.04045 ? v / 12.92 : std::pow((v + 0.055) / 1.055, 2.4)) + 0.5);
    }
    cv::LUT(g, lut, g);
  }
  return g;
}

struct CornerStats {
  int n = 0;
  Eigen::Vector2d sum = Eigen::Vector2d::Zero();
  std::vector<Eigen::Vector2d> errs;
  double radial = 0;  // mean error along the outward direction from the tag centre
  void Add(const std::array<Eigen::Vector2d, 4>& det, const TagTruth& t) {
    Eigen::Vector2d c = Eigen::Vector2d::Zero();
    for (const auto& p : t.corners_px) c += p / 4;
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector2d e = det[k] - t.corners_px[k];
      errs.push_back(e);
      sum += e;
      radial += (e - Eigen::Vector2d(0.5, 0.5)).dot((t.corners_px[k] - c).normalized());
      ++n;
    }
  }
  Eigen::Vector2d Mean() const { return sum / n; }
  double RmsAfter(const Eigen::Vector2d& offset) const {
    double s = 0;
    for (const auto& e : errs) s += (e - offset).squaredNorm();
    return std::sqrt(s / n);
  }
};

// apriltag 3.3 (quad_decimate = 1, refine_edges) on noise-free frames: it finds every tag the ground
// truth calls detectable, and after apriltag's +0.5 px convention offset its corners agree with the true
// ones. The accuracy figure is on the linearised frame (the sRGB curve alone biases dark squares'
// edges inwards, measured below) and for tags seen within 70 deg of their normal.
TEST(RenderApriltag, FindsEveryDetectableTagAndCornersAgree) {
  const auto scene = DefaultScene(false);
  const Renderer r(scene);
  Detector det;
  CornerStats good, all, srgb;
  int detectable = 0, found_detectable = 0, found_other = 0, visible = 0;
  for (int k = 0; k < 20; k += 2) {
    const double angle = k * 18.0;
    const cv::Mat img = r.Render(angle, 1);
    const auto found = det.Detect(Gray(img, true));
    const auto found_srgb = det.Detect(Gray(img, false));
    const ViewTruth vt = r.Truth(angle);
    for (const TagTruth& t : vt.tags) {
      const auto it = found.find(t.id);
      visible += t.fully_visible;
      if (t.detectable) {
        ++detectable;
        EXPECT_NE(it, found.end()) << "view " << k << ": tag " << t.id << " (cell " << t.cell_px << " px, "
                                   << t.view_angle_deg << " deg) not found";
        if (it != found.end()) ++found_detectable;
      } else if (it != found.end()) {
        ++found_other;
      }
      if (it == found.end() || !t.fully_visible) continue;
      all.Add(it->second, t);
      if (t.view_angle_deg <= 70) good.Add(it->second, t);
      if (const auto is = found_srgb.find(t.id); is != found_srgb.end() && t.view_angle_deg <= 70) srgb.Add(is->second, t);
    }
  }
  ASSERT_GT(good.n, 400);
  const Eigen::Vector2d off = good.Mean();
  std::cout << "[apriltag] 10 views: " << detectable << " detectable tags, " << found_detectable << " found; "
            << visible << " fully visible; " << found_other << " more found (partly outside/occluded/oblique)\n"
            << "[apriltag] convention offset (apriltag - OpenCV) = (" << off.x() << ", " << off.y() << ") px\n"
            << "[apriltag] corner RMS after the offset: " << good.RmsAfter(off) << " px (" << good.n
            << " corners, view angle <= 70 deg), " << all.RmsAfter(off) << " px (" << all.n << " corners, all)\n"
            << "[apriltag] without linearising (sRGB frame): RMS " << srgb.RmsAfter(off) << " px, mean radial error "
            << srgb.radial / srgb.n << " px (dark squares look smaller)\n";
  EXPECT_EQ(found_detectable, detectable);
  EXPECT_NEAR(off.x(), 0.5, 0.03);
  EXPECT_NEAR(off.y(), 0.5, 0.03);
  EXPECT_LE(good.RmsAfter(off), 0.1);
  EXPECT_LE(all.RmsAfter(off), 0.2);
  EXPECT_LT(srgb.radial / srgb.n, -0.1);  // the documented sRGB edge bias is there
}

// ------------------------------------------------------------------------------------------ rig file

TEST(Rig, JsonRoundTripsAndYamlLoads) {
  const RigConfig a;
  const std::string text = RigToJsonText(a);
  const RigConfig b = RigFromJsonText(text, "rig.json");
  EXPECT_EQ(RigToJsonText(b), text);
  test::TempDir dir;
  std::ofstream(dir / "rig.yaml") << "placement:\n  distance_m: 0.8\n  elevation_deg: 32\nsensor:\n  noise: false\n"
                                     "camera:\n  width_px: 320\n  height_px: 240\nboards: default\nviews: 10\nstep_deg: 36\n";
  const RigConfig y = LoadRig(dir / "rig.yaml");
  EXPECT_DOUBLE_EQ(y.placement.distance_m, 0.8);
  EXPECT_DOUBLE_EQ(y.placement.elevation_deg, 32);
  EXPECT_FALSE(y.sensor.noise);
  EXPECT_EQ(y.camera.width_px, 320);
  EXPECT_NEAR(y.camera.fx_px, RigConfig::DefaultWebcam().fx_px / 2, 1e-9);  // scaled with the image
  EXPECT_EQ(y.views, 10);
  try {
    RigFromJsonText(R"({"placement": {"distanse_m": 1}})", "typo.json");
    FAIL() << "no error";
  } catch (const calib::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("distanse_m"), std::string::npos) << e.what();
  }
  EXPECT_THROW(RigFromJsonText(R"({"quality": {"samples": 0}})"), calib::InputError);
  EXPECT_THROW(RigFromJsonText(R"({"camera": {"k1": -3.0}})"), calib::InputError);  // folds over
  try {
    RigFromJsonText(R"({"views": -3})", "bad.yaml");
    FAIL() << "no error";
  } catch (const calib::InputError& e) {
    // The file, the field and the range, in plain numbers.
    EXPECT_NE(std::string(e.what()).find("bad.yaml"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("views must be in 1..100000, got -3"), std::string::npos) << e.what();
  }
}

TEST(Rig, DefaultFitsTheViewAndTheCameraLooksAtTheAxis) {
  const RigConfig rig;
  const Eigen::Isometry3d wc = rig.WorldFromCamera();
  const Eigen::Vector3d to_cam = wc.translation() - Eigen::Vector3d(0, 0, rig.placement.look_at_height_m);
  EXPECT_NEAR(to_cam.norm(), rig.placement.distance_m, 1e-12);
  EXPECT_NEAR(std::asin(to_cam.z() / to_cam.norm()) * 180 / kPi, rig.placement.elevation_deg, 1e-9);
  const auto c = rig.camera.Project(wc.inverse() * Eigen::Vector3d(0, 0, rig.placement.look_at_height_m));
  ASSERT_TRUE(c);
  EXPECT_NEAR(c->x(), rig.camera.cx_px, 1e-6);  // the look-at point is on the optical axis
  EXPECT_NEAR(c->y(), rig.camera.cy_px, 1e-6);
  // the teapot stands inside the ring of tags, and projects inside the image at every view
  const planner::TriangleMesh m = MakeTeapot();
  double footprint = 0;
  for (const auto& v : m.vertices) footprint = std::max(footprint, std::hypot(v.x(), v.y()));
  for (const auto& b : rig.boards.boards)
    if (b.kind == calib::BoardKind::kRing) {
      EXPECT_LT(footprint + 0.01, b.RingSheetRadii().x());
    }
  for (int k = 0; k < 20; ++k) {
    const Eigen::Isometry3d ct = rig.TableFromCamera(k * 18.0).inverse();
    for (const auto& v : m.vertices) {
      const auto p = rig.camera.Project(ct * v);
      ASSERT_TRUE(p);
      ASSERT_TRUE(rig.camera.InImage(*p)) << "view " << k;
    }
  }
}

// Every tag of the default layout is detectable in some view of the sweep.
TEST(Rig, EveryTagIsSeenDuringTheSweep) {
  const Renderer r(DefaultScene(false));
  std::map<int, int> seen;
  for (int k = 0; k < 20; ++k)
    for (const TagTruth& t : r.Truth(k * 18.0).tags) seen[t.id] += t.detectable;
  int per_view_min = 1000;
  for (int k = 0; k < 20; ++k) {
    int n = 0;
    for (const TagTruth& t : r.Truth(k * 18.0).tags) n += t.detectable;
    per_view_min = std::min(per_view_min, n);
  }
  for (const auto& [id, n] : seen) EXPECT_GT(n, 0) << "tag " << id << " is never detectable";
  std::cout << "[rig] every view has at least " << per_view_min << " detectable tags\n";
  EXPECT_GE(per_view_min, 20);
}

// ------------------------------------------------------------------------------------------ SimCamera

TEST(SimCamera, RendersWhereTheTableReallyIs) {
  const auto scene = DefaultScene(false);
  double now = 10.0;
  SimCameraOptions o;
  o.seed = 5;
  SimCamera cam(scene, SimCamera::Constant([&] { return now; }), o);
  const cv::Mat a = cam.Capture();
  EXPECT_DOUBLE_EQ(cam.last().mean_angle_deg, 10.0);
  EXPECT_FALSE(cam.last().blurred);
  const Renderer r(scene);
  EXPECT_EQ(cv::norm(a, r.Render(10.0, 5), cv::NORM_INF), 0);  // capture 0 uses seed 5
  // the drive has not settled at 18 deg yet: the frame shows 16.5 deg, not the commanded angle
  now = 16.5;
  const cv::Mat b = cam.Capture();
  EXPECT_EQ(cv::norm(b, r.Render(16.5, 6), cv::NORM_INF), 0);
  EXPECT_GT(cv::norm(b, r.Render(18.0, 6), cv::NORM_L1), 0);
  EXPECT_DOUBLE_EQ(cam.LastTruth().turntable_deg, 16.5);
}

TEST(SimCamera, MotionDuringTheExposureBlurs) {
  const auto scene = DefaultScene(false);
  SimCameraOptions o;
  o.exposure_ms = 40;
  o.motion_subframes = 8;
  // turning at 50 deg/s: 2 deg during the exposure
  SimCamera cam(scene, [](std::chrono::duration<double> t) { return 30.0 + 50.0 * t.count(); }, o);
  const cv::Mat img = cam.Capture();
  EXPECT_TRUE(cam.last().blurred);
  EXPECT_EQ(cam.last().angles_deg.size(), 8u);
  EXPECT_NEAR(cam.last().mean_angle_deg, 31.0, 1e-9);
  // the frame is the mean of the sub-frames (the spout and handle smear; the round body does not)
  const Renderer r(scene);
  cv::Mat mean_cov = cv::Mat::zeros(img.rows, img.cols, CV_32FC1);
  for (double a : cam.last().angles_deg) mean_cov += r.RenderLinear(a).coverage / 8.0;
  EXPECT_LT(cv::norm(mean_cov, cam.last().coverage, cv::NORM_INF), 1e-5);
  const LinearFrame still = r.RenderLinear(31.0);
  const double smear = cv::norm(cam.last().coverage, still.coverage, cv::NORM_L1);
  std::cout << "[sim camera] 2 deg of motion blur moves " << smear << " px of coverage\n";
  EXPECT_GT(smear, 100);
  EXPECT_EQ(img.type(), CV_8UC3);
  EXPECT_THROW(SimCamera(scene, SimCamera::AngleAt{}, o), std::invalid_argument);
}

// ------------------------------------------------------------------------------------------ session

// The default rig at 160 x 120 (a quarter of the size, the same field of view): sessions in a blink.
RigConfig QuarterSizeRig() {
  RigConfig rig;
  rig.camera.width_px = 160;
  rig.camera.height_px = 120;
  rig.camera.fx_px /= 4;
  rig.camera.fy_px /= 4;
  rig.camera.cx_px = (rig.camera.cx_px + 0.5) / 4 - 0.5;
  rig.camera.cy_px = (rig.camera.cy_px + 0.5) / 4 - 0.5;
  return rig;
}

TEST(SimSession, WritesALoadableSessionWithGroundTruth) {
  const RigConfig rig = QuarterSizeRig();
  const Renderer r(std::make_shared<const Scene>(rig));
  test::TempDir dir;
  SimSessionOptions o;
  o.views = 3;
  o.step_deg = 120;
  o.background = true;
  const SimSessionResult res = WriteSimSession(r, dir.path(), o);
  EXPECT_EQ(res.views, 3);
  acq::SessionLoadOptions lo;
  lo.decode_images = true;
  const acq::Session s = acq::LoadSession(dir.path(), lo);
  EXPECT_EQ(s.status, acq::SessionStatus::kComplete);
  ASSERT_EQ(s.views.size(), 3u);
  ASSERT_EQ(s.background.size(), 3u);
  EXPECT_EQ(s.rig.kind, "sim");
  EXPECT_DOUBLE_EQ(*s.views[2].commanded_deg, 240.0);
  EXPECT_EQ(s.views[1].file, "frames/view_001.png");
  EXPECT_TRUE(s.extensions.count("x_sim"));
  std::ifstream in(dir / "ground_truth.json");
  const auto gt = nlohmann::json::parse(in);
  EXPECT_EQ(gt["format"], "ngarig-sim-truth");
  ASSERT_EQ(gt["views"].size(), 3u);
  EXPECT_DOUBLE_EQ(gt["views"][1]["turntable_deg"].get<double>(), 120.0);
  EXPECT_EQ(gt["views"][0]["tags"].size(), rig.boards.AllTags().size());
  const cv::Mat mask = cv::imread((dir / gt["views"][0]["mask"].get<std::string>()).string(), cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(mask.empty());
  EXPECT_GT(cv::countNonZero(mask), 100);
  EXPECT_TRUE(std::filesystem::exists(dir / "ground_truth" / "object.ply"));
}

// JPEG frames without ground truth: what the committed recorded session is made of.
TEST(SimSession, WritesJpegFramesAndCanLeaveTheTruthOut) {
  const RigConfig rig = QuarterSizeRig();
  const Renderer r(std::make_shared<const Scene>(rig));
  test::TempDir dir;
  SimSessionOptions o;
  o.views = 2;
  o.step_deg = 90;
  o.background = true;
  o.image_format = "jpg";
  o.jpeg_quality = 90;
  o.ground_truth = false;
  const SimSessionResult res = WriteSimSession(r, dir.path(), o);
  EXPECT_TRUE(res.ground_truth_json.empty());
  EXPECT_FALSE(std::filesystem::exists(dir / "ground_truth.json"));
  EXPECT_FALSE(std::filesystem::exists(dir / "ground_truth"));
  acq::SessionLoadOptions lo;
  lo.decode_images = true;
  const acq::Session s = acq::LoadSession(dir.path(), lo);
  ASSERT_EQ(s.views.size(), 2u);
  EXPECT_EQ(s.views[1].file, "frames/view_001.jpg");
  EXPECT_EQ(s.background[0].file, "background/view_000.jpg");
  EXPECT_EQ(nlohmann::json::parse(s.extensions.at("x_sim")).count("ground_truth"), 0u);
  // The JPEG is the PNG's image within compression error.
  const cv::Mat jpg = cv::imread((dir / s.views[0].file).string(), cv::IMREAD_COLOR);
  const cv::Mat png = r.Expose(r.RenderLinear(0.0).radiance, o.seed);
  ASSERT_EQ(jpg.size(), png.size());
  EXPECT_LT(cv::norm(jpg, png, cv::NORM_L1) / static_cast<double>(png.total() * 3), 4.0);
  SimSessionOptions bad;
  bad.image_format = "gif";
  EXPECT_THROW(bad.Check(), std::invalid_argument);
  bad.image_format = "jpg";
  bad.jpeg_quality = 0;
  EXPECT_THROW(bad.Check(), std::invalid_argument);
}

}  // namespace
}  // namespace ngarig::sim
