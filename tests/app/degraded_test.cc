// A reconstruction that voxel colouring made worse than its visual hull (issue #16's self-check): a
// consistency threshold no image meets. `ngarig reconstruct` falls back to the hull, writes
// quality.json "status": "degraded" with the reason and exits 4; `ngarig run --from` goes on with the
// plan, shows the stage as degraded, writes run.json "degraded": true and exits 4; report.html says why.
// With --no-self-check the coloured result is kept (exit 0) and quality.json still says it would have
// fallen back.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "ngarig/app/cli.h"
#include "ngarig/test/support.h"

namespace ngarig::app {
namespace {

namespace fs = std::filesystem;

int Ngarig(std::vector<std::string> args) {
  args.insert(args.begin(), "ngarig");
  return RunCli(args);
}

nlohmann::json Read(const fs::path& p) {
  std::ifstream in(p);
  EXPECT_TRUE(in.good()) << p;
  return nlohmann::json::parse(in);
}

class Degraded : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new test::TempDir("ngarig-degraded");
    ASSERT_EQ(Ngarig({"sim", "render", "--views", "12", "--step-deg", "30", "--background", "--truth-cameras", "--out",
                      (dir_->path() / "session").string()}),
              kExitOk);
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  static fs::path Session() { return dir_->path() / "session"; }
  static test::TempDir* dir_;
};
test::TempDir* Degraded::dir_ = nullptr;

TEST_F(Degraded, ReconstructFallsBackToTheHullAndExitsFour) {
  const fs::path out = dir_->path() / "low-threshold";
  EXPECT_EQ(Ngarig({"reconstruct", Session().string(), "--voxel-mm", "4", "--threshold", "0.5", "--out", out.string()}),
            kExitDegraded);
  const auto q = Read(out / "quality.json");
  EXPECT_EQ(q.value("status", ""), "degraded");
  ASSERT_TRUE(q.contains("self_check"));
  EXPECT_TRUE(q["self_check"].value("fell_back_to_hull", false));
  EXPECT_FALSE(q["self_check"].value("reason", std::string()).empty());
  EXPECT_EQ(q["mesh"].value("components", 0), 1);
  EXPECT_TRUE(fs::exists(out / "mesh.ply"));

  const fs::path kept = dir_->path() / "no-self-check";
  EXPECT_EQ(Ngarig({"reconstruct", Session().string(), "--voxel-mm", "4", "--threshold", "0.5", "--no-self-check",
                    "--out", kept.string()}),
            kExitOk);
  const auto k = Read(kept / "quality.json");
  EXPECT_EQ(k.value("status", ""), "ok");
  EXPECT_FALSE(k["self_check"].value("fell_back_to_hull", true));
  EXPECT_NE(k["self_check"].value("reason", std::string()).find("would have fallen back"), std::string::npos);
}

TEST_F(Degraded, RunGoesOnShowsTheStageDegradedAndExitsFour) {
  const fs::path cfg = dir_->path() / "rig.yaml";
  std::ofstream(cfg) << "reconstruction:\n  voxel_mm: 4\n  threshold: 0.5\n";
  const fs::path out = dir_->path() / "run";
  EXPECT_EQ(Ngarig({"run", "--from", Session().string(), "--out", out.string(), "--stages", "reconstruct,plan",
                    "--config", cfg.string()}),
            kExitDegraded);
  const auto run = Read(out / "run.json");
  EXPECT_TRUE(run.value("degraded", false));
  EXPECT_TRUE(run.value("complete", false));
  ASSERT_EQ(run["stages"].size(), 2u);
  EXPECT_EQ(run["stages"][0].value("name", ""), "reconstruct");
  EXPECT_EQ(run["stages"][0].value("status", ""), "degraded");
  EXPECT_EQ(run["stages"][0].value("exit", 0), kExitDegraded);
  EXPECT_EQ(run["stages"][1].value("status", ""), "ok");  // the plan ran on the hull
  EXPECT_TRUE(fs::exists(out / "axes.json"));
  std::stringstream page;
  page << std::ifstream(out / "report.html").rdbuf();
  EXPECT_NE(page.str().find("Degraded:"), std::string::npos);
}

}  // namespace
}  // namespace ngarig::app
