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
#include "ngarig/test/ngarig_cli.h"
#include "ngarig/test/support.h"

namespace ngarig::app {
namespace {

namespace fs = std::filesystem;

using test::Ngarig;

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

// `run --set plan.KEY=V --set export.KEY=V` (issue #17: the plan and export sections through their
// tables) reach the stages: run.json records the effective options, and the JSON lines hold what the
// export options asked for.
TEST_F(Degraded, RunSetReachesThePlanAndExportStages) {
  const fs::path cfg = dir_->path() / "rig4.yaml";
  std::ofstream(cfg) << "reconstruction:\n  voxel_mm: 4\n";
  const fs::path out = dir_->path() / "run-set";
  ASSERT_EQ(Ngarig({"run", "--from", Session().string(), "--out", out.string(), "--stages", "reconstruct,plan,export",
                    "--config", cfg.string(), "--set", "plan.friction=0.8", "--set", "plan.max_opening_mm=200",
                    "--set", "export.max_axes=2", "--set", "export.frame=table", "--set", "export.window=4"}),
            kExitOk);
  const auto run = Read(out / "run.json");
  ASSERT_EQ(run["stages"].size(), 3u);
  const auto& plan = run["stages"][1]["options"]["nga"];
  EXPECT_DOUBLE_EQ(plan.value("friction", 0.0), 0.8);
  EXPECT_DOUBLE_EQ(plan.value("max_opening_m", 0.0), 0.2);
  const auto& exporting = run["stages"][2]["options"];
  EXPECT_EQ(exporting.value("max_axes", 0), 2);
  EXPECT_EQ(exporting.value("frame", ""), "table");
  EXPECT_EQ(exporting.value("window", 0), 4);
  std::ifstream lines(out / "axes.jsonl");
  std::string head;
  ASSERT_TRUE(std::getline(lines, head));
  const auto h = nlohmann::json::parse(head);
  EXPECT_EQ(h.value("frame", ""), "table");
  EXPECT_LE(h.value("axes", 99), 2);
  const auto axes = Read(out / "axes.json");
  EXPECT_DOUBLE_EQ(axes["options"].value("friction", 0.0), 0.8);
}

}  // namespace
}  // namespace ngarig::app
