// `ngarig calibrate SESSION` on a rendered session with a background pass (the default rig, 8 views
// 45 deg apart): both passes' frames are calibrated together by default — every object and background
// view gets its camera in session.json and its record in calibration.json ("pass") — and
// --object-views-only uses the object pass alone. The background views' cameras agree with the object
// views' at the same commanded angle (the same camera, the same turntable positions).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "ngarig/app/cli.h"
#include "ngarig/test/support.h"

namespace ngarig::app {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

int Ngarig(std::vector<std::string> args) {
  args.insert(args.begin(), "ngarig");
  return RunCli(args);
}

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

}  // namespace
}  // namespace ngarig::app
