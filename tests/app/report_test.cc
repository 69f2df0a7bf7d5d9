// report.html (app/include/ngarig/app/report.h) on a real session: `ngarig sim render` (4 views, true cameras),
// `ngarig plan` on the rendered teapot's true mesh, the axes drawn onto the frames, then the page
// loaded in headless Chromium (Debian's `chromium`; scripts/setup --with-browser installs it): the
// DOM after load must hold every section and every picture decoded, and the screenshot must be a
// real, non-blank PNG. A missing browser is a failure with the fix, not a skip.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <regex>
#include <sstream>

#include "ngarig/app/cli.h"
#include "ngarig/app/report.h"
#include "ngarig/test/ngarig_cli.h"
#include "ngarig/test/support.h"

namespace ngarig::app {
namespace {

namespace fs = std::filesystem;

using test::Ngarig;

std::string Chromium() {
  for (const char* c : {"/usr/bin/chromium", "/usr/bin/chromium-browser"})
    if (fs::exists(c)) return c;
  return {};
}

std::string Shell(const std::string& cmd) {
  std::string out;
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return out;
  char buf[4096];
  for (size_t n; (n = fread(buf, 1, sizeof buf, p)) > 0;) out.append(buf, n);
  pclose(p);
  return out;
}

TEST(Report, RendersEverySectionAndPictureInHeadlessChromium) {
  test::TempDir dir("ngarig-report");
  const fs::path s = dir / "session";
  ASSERT_EQ(Ngarig({"sim", "render", "--views", "4", "--step-deg", "90", "--truth-cameras", "--out", s.string()}), kExitOk);
  ASSERT_EQ(Ngarig({"plan", "--mesh", (s / "ground_truth" / "object.ply").string(), "--out", (s / "axes.json").string(),
                    "--render", (s / "plan" / "axes.png").string()}),
            kExitOk);
  const auto overlays = DrawAxesOnFrames(s, 3);
  ASSERT_EQ(overlays.size(), 3u);
  RunRecord run;
  run.title = "report test";
  run.version = VersionString();
  run.stages = {{"scan", "ok", 0, 1.5, "ngarig sim render ...", "", ""}, {"plan", "ok", 0, 0.2, "ngarig plan ...", "", ""}};
  run.warnings = {"a warning <with> markup & such"};
  const fs::path html = WriteReport(s, run);
  ASSERT_TRUE(fs::exists(html));
  std::stringstream page;
  page << std::ifstream(html).rdbuf();
  EXPECT_NE(page.str().find("a warning &lt;with&gt; markup &amp; such"), std::string::npos);  // escaped
  EXPECT_EQ(page.str().find("src=\"/"), std::string::npos);  // self-contained: no file references

  const std::string chromium = Chromium();
  ASSERT_FALSE(chromium.empty()) << "no chromium here: run scripts/setup --with-browser (Debian's chromium package)";
  const std::string flags = "--headless --no-sandbox --disable-gpu --hide-scrollbars --virtual-time-budget=10000 ";
  const std::string dom = Shell(chromium + " " + flags + "--dump-dom 'file://" + html.string() + "' 2>/dev/null");
  for (const char* id : {"stages", "warnings", "scan", "calibration", "reconstruction", "axes"})
    EXPECT_NE(dom.find(std::string("<section id=\"") + id + "\""), std::string::npos) << id;
  std::smatch m;
  ASSERT_TRUE(std::regex_search(dom, m, std::regex("data-images=\"(\\d+)\" data-images-decoded=\"(\\d+)\"")))
      << dom.substr(0, 400);
  const int images = std::stoi(m[1]), decoded = std::stoi(m[2]);
  EXPECT_GE(images, 1 + 3 + 1);  // frames, the axes over 3 frames, the plan picture
  EXPECT_EQ(decoded, images);
  const fs::path png = dir / "report.png";
  Shell(chromium + " " + flags + "--window-size=1280,2400 --screenshot='" + png.string() + "' 'file://" + html.string() +
      "' 2>/dev/null");
  const cv::Mat shot = cv::imread(png.string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(shot.empty()) << "no screenshot";
  EXPECT_EQ(shot.cols, 1280);
  cv::Scalar mean, sd;
  cv::meanStdDev(shot, mean, sd);
  EXPECT_GT(sd[0] + sd[1] + sd[2], 30.0) << "the screenshot is blank";
  if (const char* keep = std::getenv("NGARIG_KEEP_REPORT")) fs::copy_file(png, keep, fs::copy_options::overwrite_existing);
}

}  // namespace
}  // namespace ngarig::app
