// `ngarig calibrate SESSION` on a rendered session with a background pass (the default rig, 8 views
// 45 deg apart): both passes' frames are calibrated together by default — every object and background
// view gets its camera in session.json and its record in calibration.json ("pass") — and
// --object-views-only uses the object pass alone. The background views' cameras agree with the object
// views' at the same commanded angle (the same camera, the same turntable positions).
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <functional>
#include <sstream>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "ngarig/app/cli.h"
#include "ngarig/app/report.h"
#include "ngarig/test/ngarig_cli.h"
#include "ngarig/test/support.h"

#ifndef NGARIG_SOURCE_DIR_FOR_TESTS
#define NGARIG_SOURCE_DIR_FOR_TESTS "."
#endif

namespace ngarig::app {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

using test::Ngarig;

json Read(const fs::path& p) {
  std::ifstream in(p);
  EXPECT_TRUE(in) << p;
  return json::parse(in);
}

class CalibrateStage : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new test::TempDir("calibrate_stage");
    ASSERT_EQ(Ngarig({"sim", "render", "--views", "8", "--step-deg", "45", "--background", "--threads", "0", "--out",
                      (dir_->path() / "session").string()}),
              0);
  }
  static void TearDownTestSuite() { delete dir_; }
  static fs::path Copy(const std::string& name) {
    const fs::path to = dir_->path() / name;
    fs::copy(dir_->path() / "session", to, fs::copy_options::recursive);
    return to;
  }
  static test::TempDir* dir_;
};
test::TempDir* CalibrateStage::dir_ = nullptr;

TEST_F(CalibrateStage, UsesTheBackgroundPassToo) {
  const fs::path s = Copy("both");
  ASSERT_EQ(Ngarig({"calibrate", s.string(), "--no-pictures"}), 0);
  const json c = Read(s / "calibration" / "calibration.json");
  EXPECT_EQ(c["views_used"], 16);
  int background = 0;
  for (const auto& v : c["views"]) background += v["pass"] == "background";
  EXPECT_EQ(background, 8);
  const json session = Read(s / "session.json");
  ASSERT_EQ(session["background"].size(), 8u);
  for (std::size_t k = 0; k < 8; ++k) {
    const json& o = session["views"][k]["camera"]["table_from_camera"]["t"];
    const json& b = session["background"][k]["camera"]["table_from_camera"]["t"];
    ASSERT_TRUE(o.is_array() && b.is_array()) << "view " << k << " has no camera";
    double d2 = 0;
    for (int i = 0; i < 3; ++i) d2 += (o[i].get<double>() - b[i].get<double>()) * (o[i].get<double>() - b[i].get<double>());
    EXPECT_LT(std::sqrt(d2), 0.5e-3) << "view " << k;  // same place within half a millimetre
  }
}

TEST_F(CalibrateStage, ObjectViewsOnlyLeavesTheBackgroundPassOut) {
  const fs::path s = Copy("object");
  ASSERT_EQ(Ngarig({"calibrate", s.string(), "--no-pictures", "--object-views-only"}), 0);
  const json c = Read(s / "calibration" / "calibration.json");
  EXPECT_EQ(c["views_used"], 8);
  for (const auto& v : c["views"]) EXPECT_EQ(v["pass"], "object");
  const json session = Read(s / "session.json");
  EXPECT_FALSE(session["background"][0].contains("camera"));
  EXPECT_TRUE(session["views"][0].contains("camera"));
}


// python3-jsonschema (Debian) judges a file against a schema in docs/.
void ExpectValid(const std::string& schema, const fs::path& file) {
  const fs::path src = NGARIG_SOURCE_DIR_FOR_TESTS;
  const std::string cmd = "/usr/bin/python3 " + (src / "tests" / "app" / "validate_json.py").string() + " " +
                          (src / "docs" / schema).string() + " " + file.string();
  const int rc = std::system(cmd.c_str());
  EXPECT_EQ(rc, 0) << cmd << " (exit 3: python3-jsonschema is missing: scripts/setup installs it)";
}

// Every view's tags, with the verdicts the calibration reached (docs/calibration.md, detections.schema.json).
TEST_F(CalibrateStage, WritesDetectionsJsonThatTheSchemaAccepts) {
  const fs::path s = Copy("detections");
  ASSERT_EQ(Ngarig({"calibrate", s.string(), "--no-pictures"}), 0);
  ExpectValid("detections.schema.json", s / "calibration" / "detections.json");
  const json d = Read(s / "calibration" / "detections.json");
  const json c = Read(s / "calibration" / "calibration.json");
  ASSERT_EQ(d["views"].size(), 16u);
  int used = 0;
  for (const auto& v : d["views"]) {
    EXPECT_EQ(v["status"], "used") << v["name"];
    EXPECT_FALSE(v["jpeg"].get<bool>()) << v["name"];  // PNG frames
    EXPECT_GT(v["tags_used"].get<int>(), 2) << v["name"];
    int n = 0;
    for (const auto& t : v["tags"]) {
      if (t["status"] != "used") {
        EXPECT_TRUE(t["reason"].is_string());
        continue;
      }
      ++n;
      EXPECT_TRUE(t["board"].is_string());
      // a used tag's corners are pixels of this frame, 3 px inside its border
      for (const auto& p : t["corners_px"]) {
        EXPECT_GE(p[0].get<double>(), 2.5);
        EXPECT_LE(p[0].get<double>(), v["width_px"].get<double>() - 3.5);
        EXPECT_GE(p[1].get<double>(), 2.5);
        EXPECT_LE(p[1].get<double>(), v["height_px"].get<double>() - 3.5);
      }
    }
    EXPECT_EQ(n, v["tags_used"].get<int>());
    used += n;
  }
  EXPECT_EQ(used * 4, c["corners"].get<int>());  // the calibration used exactly the tags marked used
  // report.html's per-view table: one row per view, with its counts
  RunRecord run;
  run.title = "calibrate stage test";
  const fs::path html = WriteReport(s, run);
  std::stringstream page;
  page << std::ifstream(html).rdbuf();
  const std::string h = page.str();
  const auto table = h.find("<table id=\"detections\">");
  ASSERT_NE(table, std::string::npos);
  const std::string t = h.substr(table, h.find("</table>", table) - table);
  int rows = 0;
  for (std::size_t p = t.find("<tr><td"); p != std::string::npos; p = t.find("<tr><td", p + 1)) ++rows;
  EXPECT_EQ(rows, 16);
  EXPECT_NE(t.find(">background view 7<"), std::string::npos);
  if (const char* keep = std::getenv("NGARIG_KEEP_REPORT")) fs::copy_file(html, keep, fs::copy_options::overwrite_existing);
}

// `ngarig calibrate detect` on apriltag's golden photos: every id repeats there (id 0 on every cube), and
// all copies are listed.
TEST(CalibrateDetect, PrintsAndWritesEveryTagOfArbitraryPhotos) {
  test::TempDir dir("calibrate_detect");
  const fs::path g = test::DataDir() / "calib" / "apriltag";
  std::vector<std::string> args = {"calibrate", "detect"};
  for (const char* n : {"33369213973_9d9bb4cc96_c.jpg", "34085369442_304b6bafd9_c.jpg", "34139872896_defdb2f8d9_c.jpg"})
    args.push_back((g / n).string());
  args.insert(args.end(), {"--out", (dir.path() / "d.json").string(), "--pictures", (dir.path() / "pics").string()});
  ASSERT_EQ(Ngarig(args), 0);
  ExpectValid("detections.schema.json", dir.path() / "d.json");
  const json d = Read(dir.path() / "d.json");
  ASSERT_EQ(d["views"].size(), 3u);
  EXPECT_TRUE(d["layout"].is_null());
  int tags = 0, zeros = 0;
  for (const auto& v : d["views"])
    for (const auto& t : v["tags"]) {
      ++tags;
      zeros += t["id"] == 0;
      EXPECT_EQ(t["status"], "found");
    }
  EXPECT_GE(tags, 45);     // the 47 expected (tests/calib GoldenRealPhotosWithTheDefaults scores them)
  EXPECT_GE(zeros, 20);    // repeated ids stay
  EXPECT_TRUE(fs::exists(dir.path() / "pics" / "detections_34139872896_defdb2f8d9_c.png"));
  // bad input: a file that is not an image
  EXPECT_NE(Ngarig({"calibrate", "detect", (dir.path() / "d.json").string(), "--out", (dir.path() / "x.json").string()}), 0);
}

// The camera bumped between the passes (every background frame shifted by 4 px, as a turn of the camera
// by about 0.4 deg): the passes' cameras disagree, a warning says so, and the object pass is calibrated alone.
TEST_F(CalibrateStage, CameraMovedBetweenPassesLeavesTheBackgroundOut) {
  const fs::path s = Copy("moved");
  const json session = Read(s / "session.json");
  for (const auto& b : session["background"]) {
    const fs::path f = s / b["file"].get<std::string>();
    cv::Mat im = cv::imread(f.string(), cv::IMREAD_UNCHANGED), out;
    ASSERT_FALSE(im.empty()) << f;
    const cv::Mat M = (cv::Mat_<double>(2, 3) << 1, 0, 4, 0, 1, 0);
    cv::warpAffine(im, out, M, im.size(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
    ASSERT_TRUE(cv::imwrite(f.string(), out));
  }
  ASSERT_EQ(Ngarig({"calibrate", s.string(), "--no-pictures"}), 0);
  const json c = Read(s / "calibration" / "calibration.json");
  EXPECT_EQ(c["views_used"], 8);
  EXPECT_TRUE(c["passes"]["camera_moved"].get<bool>());
  std::cout << "[moved camera] passes differ by " << c["passes"]["shift_mm"] << " mm, " << c["passes"]["rotation_deg"] << " deg\n";
  bool warned = false;
  for (const auto& w : c["warnings"]) warned |= w.get<std::string>().find("camera moved between the passes") != std::string::npos;
  EXPECT_TRUE(warned);
  for (const auto& v : c["views"])
    if (v["pass"] == "background") {
      EXPECT_FALSE(v["used"].get<bool>());
      EXPECT_NE(v["excluded"].get<std::string>().find("camera moved"), std::string::npos);
    }
  // the unmoved session's passes agree (the same test rig): no warning there
  const fs::path u = Copy("unmoved");
  ASSERT_EQ(Ngarig({"calibrate", u.string(), "--no-pictures"}), 0);
  const json cu = Read(u / "calibration" / "calibration.json");
  EXPECT_FALSE(cu["passes"]["camera_moved"].get<bool>());
  std::cout << "[moved camera] unmoved: passes differ by " << cu["passes"]["shift_mm"] << " mm, " << cu["passes"]["rotation_deg"] << " deg\n";
}

// Damaged frames, one of each kind, in one session: no board in view (view 1), blurred (view 2), over-
// exposed (view 3), a board half covered (view 5), in the object pass (the background pass intact). Each
// gets a warning naming its view, and the calibration goes on with the rest.
TEST_F(CalibrateStage, DamagedFramesGetWarningsNamingTheViewAndTheRestIsCalibrated) {
  const fs::path s = Copy("damaged");
  const json session = Read(s / "session.json");
  auto frame = [&](int k) { return s / session["views"][static_cast<std::size_t>(k)]["file"].get<std::string>(); };
  auto edit = [&](int k, const std::function<void(cv::Mat&)>& f) {
    cv::Mat im = cv::imread(frame(k).string(), cv::IMREAD_UNCHANGED);
    ASSERT_FALSE(im.empty());
    f(im);
    ASSERT_TRUE(cv::imwrite(frame(k).string(), im));
  };
  // in linear light, as a lens and a sensor do it: sRGB -> linear, blur or gain and clip, -> sRGB
  auto linear = [](cv::Mat& im, const std::function<void(cv::Mat&)>& f) {
    cv::Mat l;
    im.convertTo(l, CV_32F, 1 / 255.0);
    cv::Mat lo = l <= 0.04045;
    cv::Mat a = l / 12.92, b;
    cv::pow((l + 0.055) / 1.055, 2.4, b);
    a.copyTo(b, lo);
    f(b);
    cv::min(cv::max(b, 0), 1, b);
    cv::Mat e;
    cv::pow(b, 1 / 2.4, e);
    e = 1.055 * e - 0.055;
    cv::Mat small = b * 12.92;
    small.copyTo(e, b <= 0.0031308);
    e.convertTo(im, CV_8U, 255.0);
  };
  edit(1, [](cv::Mat& im) { im.setTo(cv::Scalar(96, 96, 96)); });  // a cloth over the camera
  edit(2, [&](cv::Mat& im) { linear(im, [](cv::Mat& l) { cv::GaussianBlur(l, l, cv::Size(0, 0), 2.5); }); });
  edit(3, [&](cv::Mat& im) { linear(im, [](cv::Mat& l) { l *= 4.0; }); });  // two stops over, clipped
  edit(5, [](cv::Mat& im) { cv::rectangle(im, cv::Rect(im.cols / 2, 0, im.cols / 2, im.rows), cv::Scalar(60, 60, 60), cv::FILLED); });
  ASSERT_EQ(Ngarig({"calibrate", s.string(), "--no-pictures"}), 0);
  const json c = Read(s / "calibration" / "calibration.json");
  std::string all;
  for (const auto& w : c["warnings"]) all += w.get<std::string>() + "\n";
  std::cout << "[damaged] warnings:\n" << all;
  EXPECT_NE(all.find("view 1 excluded: no board tag found"), std::string::npos);
  EXPECT_NE(all.find("view 2: looks blurred"), std::string::npos);
  EXPECT_NE(all.find("view 3: "), std::string::npos);
  EXPECT_NE(all.find("saturated"), std::string::npos);
  EXPECT_NE(all.find("view 3 excluded: no usable board tag"), std::string::npos);  // found, then rejected
  EXPECT_NE(all.find("over-exposed)"), std::string::npos);
  EXPECT_NE(all.find("view 5: "), std::string::npos);
  EXPECT_NE(all.find("covered by the object"), std::string::npos);
  // of 16: at least the 8 background views and the undamaged object views
  EXPECT_GE(c["views_used"].get<int>(), 12);
  EXPECT_LT(c["rms_px"].get<double>(), 0.3);
  std::cout << "[damaged] " << c["views_used"] << " of 16 views used, RMS " << c["rms_px"] << " px, fx " << c["camera"]["fx_px"] << "\n";
}

}  // namespace
}  // namespace ngarig::app
