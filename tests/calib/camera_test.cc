#include "ngarig/calib/camera.h"

#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>
#include <random>

#include "ngarig/test/support.h"

namespace ngarig::calib {
namespace {

CameraIntrinsics Webcam() {
  CameraIntrinsics c;
  c.fx_px = 612.3;
  c.fy_px = 609.8;
  c.cx_px = 322.1;
  c.cy_px = 236.4;
  c.k1 = -0.21;
  c.k2 = 0.08;
  c.p1 = 0.0012;
  c.p2 = -0.0007;
  c.k3 = -0.01;
  return c;
}

// The pixel convention: a point on the optical axis lands exactly on (cx, cy); with cx = 0 a
// point straight ahead lands on the centre of the top-left pixel, index (0, 0).
TEST(Camera, PixelCentreConventionIsOpenCvs) {
  CameraIntrinsics c;
  c.cx_px = 0;
  c.cy_px = 0;
  auto p = c.Project({0, 0, 1});
  ASSERT_TRUE(p);
  EXPECT_DOUBLE_EQ(p->x(), 0.0);
  EXPECT_DOUBLE_EQ(p->y(), 0.0);
  EXPECT_TRUE(c.InImage({-0.49, -0.49}));
  EXPECT_FALSE(c.InImage({-0.51, 0}));
  EXPECT_FALSE(c.InImage({c.width_px - 0.5, 0}));
}

TEST(Camera, ProjectionAgreesWithOpenCv) {
  const CameraIntrinsics c = Webcam();
  auto rng = test::Rng(1);
  std::uniform_real_distribution<double> u(-0.4, 0.4), z(0.3, 2.0);
  std::vector<cv::Point3d> pts;
  for (int i = 0; i < 200; ++i) {
    const double zz = z(rng);
    pts.emplace_back(u(rng) * zz, u(rng) * zz * 0.75, zz);
  }
  cv::Mat K = (cv::Mat_<double>(3, 3) << c.fx_px, 0, c.cx_px, 0, c.fy_px, c.cy_px, 0, 0, 1);
  cv::Mat D = (cv::Mat_<double>(1, 5) << c.k1, c.k2, c.p1, c.p2, c.k3);
  std::vector<cv::Point2d> ref;
  cv::projectPoints(pts, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, D, ref);
  for (size_t i = 0; i < pts.size(); ++i) {
    auto p = c.Project({pts[i].x, pts[i].y, pts[i].z});
    ASSERT_TRUE(p);
    EXPECT_NEAR(p->x(), ref[i].x, 1e-9);
    EXPECT_NEAR(p->y(), ref[i].y, 1e-9);
  }
}

TEST(Camera, UnprojectInvertsProjectOverTheImage) {
  const CameraIntrinsics c = Webcam();
  for (double y = -0.5; y < c.height_px; y += 24)
    for (double x = -0.5; x < c.width_px; x += 32) {
      const Eigen::Vector3d ray = c.Unproject({x, y});
      EXPECT_NEAR(ray.norm(), 1.0, 1e-12);
      auto back = c.Project(ray * 0.7);
      ASSERT_TRUE(back);
      EXPECT_NEAR(back->x(), x, 1e-6) << x << "," << y;
      EXPECT_NEAR(back->y(), y, 1e-6) << x << "," << y;
    }
}

TEST(Camera, PointsBehindTheCameraDoNotProject) {
  const CameraIntrinsics c = Webcam();
  EXPECT_FALSE(c.Project({0.1, 0.1, -1.0}));
  EXPECT_FALSE(c.Project({0.1, 0.1, 0.0}));
}

TEST(Camera, CheckNamesTheBadField) {
  CameraIntrinsics c;
  c.fx_px = -1;
  try {
    c.Check();
    FAIL() << "Check accepted fx_px = -1";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("fx_px"), std::string::npos);
  }
  CameraIntrinsics ok;
  EXPECT_NO_THROW(ok.Check());
}

}  // namespace
}  // namespace ngarig::calib
