#include "ngarig/acquisition/frame_checks.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "ngarig/acquisition/errors.h"
#include "ngarig/acquisition/test_camera.h"
#include "ngarig/firmware_iface/clock.h"

namespace ngarig::acq {
namespace {

cv::Mat Scene(double angle = 0) {
  fw::ManualClock clock;
  TestCamera cam({}, nullptr, clock);
  return cam.Render(angle);
}

std::optional<FrameProblem> Check(const FrameChecker& c, const cv::Mat& m) { return c.Check(m, MeasureFrame(m)); }

TEST(FrameChecks, AGoodFramePasses) {
  FrameChecker c({}, {320, 240});
  EXPECT_FALSE(Check(c, Scene()).has_value());
}

TEST(FrameChecks, BlackAndSaturatedFramesAreNamed) {
  FrameChecker c({}, {320, 240});
  auto black = Check(c, cv::Mat(240, 320, CV_8UC3, cv::Scalar(3, 3, 3)));
  ASSERT_TRUE(black);
  EXPECT_EQ(black->check, "black");
  auto white = Check(c, cv::Mat(240, 320, CV_8UC3, cv::Scalar(255, 255, 255)));
  ASSERT_TRUE(white);
  EXPECT_EQ(white->check, "saturated");
  // A dark frame with a few bright pixels (a lamp in a dark room) is not black.
  cv::Mat dark(240, 320, CV_8UC3, cv::Scalar(2, 2, 2));
  dark(cv::Rect(0, 0, 320, 12)).setTo(cv::Scalar(200, 200, 200));
  EXPECT_FALSE(Check(c, dark).has_value());
}

TEST(FrameChecks, MeasuresPercentilesAndSaturation) {
  cv::Mat m(100, 100, CV_8UC3, cv::Scalar(10, 10, 10));
  m(cv::Rect(0, 0, 100, 30)).setTo(cv::Scalar(255, 255, 255));
  const FrameStats s = MeasureFrame(m);
  EXPECT_NEAR(s.mean_gray, 0.7 * 10 + 0.3 * 255, 0.5);
  EXPECT_EQ(s.p99_gray, 255);
  EXPECT_NEAR(s.saturated_fraction, 0.30, 1e-9);
  EXPECT_NEAR(MeasureFrame(m, 5).saturated_fraction, 1.0, 1e-9);
}

TEST(FrameChecks, FrozenIsBitIdenticalToThePreviousAcceptedFrame) {
  FrameChecker c({}, {320, 240});
  const cv::Mat a = Scene(0), b = Scene(18);
  c.Accept(a, MeasureFrame(a).sharpness);
  auto p = Check(c, a.clone());
  ASSERT_TRUE(p);
  EXPECT_EQ(p->check, "frozen");
  EXPECT_FALSE(Check(c, b).has_value());
  cv::Mat a1 = a.clone();
  a1.at<cv::Vec3b>(10, 10)[0] ^= 1;  // one bit of sensor noise: not frozen
  EXPECT_FALSE(Check(c, a1).has_value());
  FrameCheckOptions off;
  off.frozen = false;
  FrameChecker c2(off, {320, 240});
  c2.Accept(a, 1);
  EXPECT_FALSE(Check(c2, a).has_value());
}

TEST(FrameChecks, BlurIsJudgedAgainstTheRunningMedian) {
  FrameChecker c({}, {320, 240});
  cv::Mat blurred;
  cv::GaussianBlur(Scene(3), blurred, cv::Size(0, 0), 6.0);
  EXPECT_FALSE(Check(c, blurred).has_value()) << "no history yet: no blur verdict";
  for (int k = 0; k < 3; ++k) {
    const cv::Mat f = Scene(18.0 * k);
    c.Accept(f, MeasureFrame(f).sharpness);
  }
  ASSERT_TRUE(c.MedianSharpness());
  auto p = Check(c, blurred);
  ASSERT_TRUE(p);
  EXPECT_EQ(p->check, "blurred");
  EXPECT_NE(p->detail.find("median"), std::string::npos);
  EXPECT_FALSE(Check(c, Scene(90)).has_value());
  c.NewPass();
  EXPECT_FALSE(c.MedianSharpness());
}

TEST(FrameChecks, MedianOfEvenAndOddHistories) {
  FrameCheckOptions o;
  o.blur_min_history = 1;
  FrameChecker c(o, {});
  cv::Mat m = Scene();
  for (double s : {5.0, 1.0, 3.0}) c.Accept(m, s);
  EXPECT_DOUBLE_EQ(*c.MedianSharpness(), 3.0);
  c.Accept(m, 10.0);
  EXPECT_DOUBLE_EQ(*c.MedianSharpness(), 4.0);
}

TEST(FrameChecks, WrongSizeAndTypeFailTheSizeCheck) {
  FrameChecker c({}, {320, 240});
  cv::Mat small;
  cv::resize(Scene(), small, {160, 120});
  auto p = Check(c, small);
  ASSERT_TRUE(p);
  EXPECT_EQ(p->check, "size");
  EXPECT_NE(p->detail.find("160x120"), std::string::npos);
  cv::Mat gray(240, 320, CV_8UC1, cv::Scalar(100));
  EXPECT_EQ(Check(c, gray)->check, "size");
  EXPECT_EQ(Check(c, cv::Mat())->check, "size");
  FrameChecker first({}, {0, 0});  // takes the first accepted frame's size
  first.Accept(Scene(), 1);
  EXPECT_EQ(first.expected(), cv::Size(320, 240));
}

TEST(FrameChecks, OptionsAreChecked) {
  const std::pair<const char*, void (*)(FrameCheckOptions&)> cases[] = {
      {"black_mean_max", [](FrameCheckOptions& o) { o.black_mean_max = 300; }},
      {"black_p99_max", [](FrameCheckOptions& o) { o.black_p99_max = -1; }},
      {"saturated_level", [](FrameCheckOptions& o) { o.saturated_level = 0; }},
      {"saturated_fraction_max", [](FrameCheckOptions& o) { o.saturated_fraction_max = 0; }},
      {"blur_ratio_min", [](FrameCheckOptions& o) { o.blur_ratio_min = 1.5; }},
      {"blur_min_history", [](FrameCheckOptions& o) { o.blur_min_history = 0; }},
  };
  for (const auto& [field, mutate] : cases) {
    FrameCheckOptions o;
    mutate(o);
    try {
      o.Check();
      ADD_FAILURE() << "accepted a bad " << field;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace ngarig::acq
