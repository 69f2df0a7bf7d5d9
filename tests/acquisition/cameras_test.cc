// The camera backends that can be tested without a webcam: V4L2 option checking and the error for a
// missing device; the test camera (determinism, faults); the recorded camera (bit-exact replay).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "ngarig/acquisition/errors.h"
#include "ngarig/acquisition/recorded_camera.h"
#include "ngarig/acquisition/test_camera.h"
#include "ngarig/acquisition/v4l2_camera.h"
#include "ngarig/test/support.h"

namespace ngarig::acq {
namespace {

namespace fs = std::filesystem;

TEST(V4l2Camera, OptionsAreCheckedByName) {
  const std::pair<const char*, void (*)(V4l2CameraOptions&)> cases[] = {
      {"device", [](V4l2CameraOptions& o) { o.device.clear(); }},
      {"width_px", [](V4l2CameraOptions& o) { o.width_px = 4; }},
      {"height_px", [](V4l2CameraOptions& o) { o.height_px = 100000; }},
      {"fourcc", [](V4l2CameraOptions& o) { o.fourcc = "H264"; }},
      {"exposure", [](V4l2CameraOptions& o) { o.exposure = -3; }},
      {"gain", [](V4l2CameraOptions& o) { o.gain = -1; }},
      {"white_balance_k", [](V4l2CameraOptions& o) { o.white_balance_k = 100; }},
      {"buffer_size", [](V4l2CameraOptions& o) { o.buffer_size = 0; }},
  };
  for (const auto& [field, mutate] : cases) {
    V4l2CameraOptions o;
    mutate(o);
    try {
      o.Check();
      ADD_FAILURE() << "accepted a bad " << field;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  }
  V4l2CameraOptions o;
  EXPECT_NO_THROW(o.Check());
  o.device = "3";
  EXPECT_EQ(o.Index(), 3);
  o.device = "/dev/video3";
  EXPECT_FALSE(o.Index());
}

TEST(V4l2Camera, AMissingDeviceIsNamedWithAHint) {
  if (fs::exists("/dev/video9")) GTEST_SKIP() << "/dev/video9 exists on this machine";
  fw::SteadyClock clock;
  V4l2CameraOptions o;
  o.device = "/dev/video9";
  V4l2Camera cam(o, clock);
  try {
    cam.Open();
    ADD_FAILURE() << "opened a missing camera";
  } catch (const CameraError& e) {
    EXPECT_NE(std::string(e.what()).find("/dev/video9"), std::string::npos) << e.what();
    EXPECT_NE(e.hint().find("v4l2-ctl --list-devices"), std::string::npos) << e.hint();
    EXPECT_EQ(e.err_no(), ENOENT);
  }
  EXPECT_FALSE(cam.IsOpen());
  V4l2CameraOptions idx;
  idx.device = "9";
  V4l2Camera by_index(idx, clock);
  try {
    by_index.Open();
    ADD_FAILURE();
  } catch (const CameraError& e) {
    EXPECT_NE(std::string(e.what()).find("/dev/video9"), std::string::npos) << e.what();
  }
}

TEST(V4l2Camera, ANonDeviceIsRefused) {
  test::TempDir dir;
  fw::SteadyClock clock;
  V4l2CameraOptions o;
  o.device = (dir / "video0").string();
  std::ofstream(o.device) << "x";
  V4l2Camera cam(o, clock);
  try {
    cam.Open();
    ADD_FAILURE();
  } catch (const CameraError& e) {
    EXPECT_NE(std::string(e.what()).find("not a video device"), std::string::npos) << e.what();
  }
}

TEST(TestCamera, FramesDependOnlyOnTheAngle) {
  fw::ManualClock clock;
  double angle = 0;
  TestCamera a({}, [&] { return angle; }, clock), b({}, [&] { return angle; }, clock);
  a.Open();
  b.Open();
  const cv::Mat a0 = a.Capture().image;
  const cv::Mat b0 = b.Capture().image;
  EXPECT_EQ(cv::norm(a0, b0, cv::NORM_INF), 0);
  angle = 18;
  const cv::Mat a18 = a.Capture().image;
  EXPECT_GT(cv::norm(a0, a18, cv::NORM_L1), 1000);
  EXPECT_EQ(cv::norm(a.Render(18.0000001), a18, cv::NORM_INF), 0);  // quantised to 0.001 deg
  EXPECT_GT(cv::norm(a.Render(18.05), a18, cv::NORM_L1), 0);          // but sub-0.1-degree moves show
  EXPECT_EQ(a0.type(), CV_8UC3);
  EXPECT_EQ(a0.size(), cv::Size(320, 240));
  a.SetObjectPresent(false);
  EXPECT_GT(cv::norm(a.Render(18), a18, cv::NORM_L1), 1000);
}

TEST(TestCamera, FaultsFollowTheConfiguration) {
  fw::ManualClock clock;
  double angle = 0;
  TestCameraOptions o;
  o.faults = {CameraFault::Parse("black@1x2"), CameraFault::Parse("frozen@2"), CameraFault::Parse("wrong_size@3"),
              CameraFault::Parse("unplugged@5")};
  TestCamera cam(o, [&] { return angle; }, clock);
  cam.Open();
  auto view = [&](int k) {
    angle = 18.0 * k;
    cam.BeginView({Pass::kObject, k, angle});
  };
  view(0);
  const cv::Mat v0 = cam.Capture().image;
  view(1);
  EXPECT_EQ(cv::countNonZero(cam.Capture().image.reshape(1)), 0);
  EXPECT_EQ(cv::countNonZero(cam.Capture().image.reshape(1)), 0);
  const cv::Mat v1 = cam.Capture().image;  // the third capture is good
  EXPECT_GT(cv::countNonZero(v1.reshape(1)), 0);
  view(2);
  EXPECT_EQ(cv::norm(cam.Capture().image, v1, cv::NORM_INF), 0) << "frozen: the previous frame again";
  EXPECT_GT(cv::norm(cam.Capture().image, v1, cv::NORM_L1), 0);
  view(3);
  EXPECT_EQ(cam.Capture().image.size(), cv::Size(160, 120));
  view(5);
  EXPECT_THROW(cam.Capture(), CameraError);
  EXPECT_THROW(cam.Open(), CameraError) << "an unplugged camera stays gone";
  cam.Replug();
  EXPECT_NO_THROW(cam.Open());
  EXPECT_NO_THROW(cam.Capture());
}

TEST(TestCamera, FaultTextIsParsedStrictly) {
  const CameraFault f = CameraFault::Parse("blurred@4x-1");
  EXPECT_EQ(f.kind, CameraFault::Kind::kBlurred);
  EXPECT_EQ(f.at_view, 4);
  EXPECT_EQ(f.count, -1);
  EXPECT_EQ(CameraFault::Parse("saturated@0").count, 1);
  for (const char* bad : {"black", "pink@3", "black@x", "black@3y2", "black@-1", "black@3x0", "black@3x2z"})
    EXPECT_THROW(CameraFault::Parse(bad), InputError) << bad;
}

TEST(RecordedCamera, ReplaysTheFramesOfASessionBitForBit) {
  test::TempDir dir;
  fw::ManualClock clock;
  TestCamera src({}, nullptr, clock);
  Session s;
  s.rig.steps = 3;
  s.camera = src.Settings();
  s.status = SessionStatus::kComplete;
  fs::create_directories(dir / "frames");
  std::vector<cv::Mat> originals;
  for (int k = 0; k < 3; ++k) {
    ViewRecord v;
    v.index = k;
    v.file = ViewFileName(Pass::kObject, k);
    v.commanded_deg = 18.0 * k;
    v.width_px = 320;
    v.height_px = 240;
    originals.push_back(src.Render(18.0 * k));
    ASSERT_TRUE(cv::imwrite((dir / v.file).string(), originals.back()));
    s.views.push_back(v);
  }
  SaveSession(s, dir.path());
  RecordedCamera cam(dir.path(), clock);
  cam.Open();
  EXPECT_EQ(cam.Settings().backend, "recorded");
  EXPECT_EQ(cam.Settings().width_px, 320);
  for (int k : {2, 0, 1}) {
    cam.BeginView({Pass::kObject, k, 18.0 * k});
    const Frame f = cam.Capture();
    EXPECT_EQ(f.image.type(), CV_8UC3);
    EXPECT_EQ(cv::norm(f.image, originals[k], cv::NORM_INF), 0) << "view " << k;
  }
  cam.BeginView({Pass::kObject, 7, 0});
  EXPECT_THROW(cam.Capture(), CameraError);
  cam.BeginView({Pass::kBackground, 0, 0});
  EXPECT_THROW(cam.Capture(), CameraError);
}

}  // namespace
}  // namespace ngarig::acq
