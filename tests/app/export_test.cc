// axes.json -> gripper records (app/src/axes_records.h) and `ngarig export` without a CAN bus
// (--jsonl), its exit codes for bad input and a missing interface.
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "axes_records.h"
#include "ngarig/app/cli.h"
#include "ngarig/app/stages.h"
#include "ngarig/planner/nga.h"
#include "ngarig/planner/nga_json.h"
#include "ngarig/planner/nga_shapes.h"
#include "ngarig/test/support.h"

namespace ngarig::app {
namespace {

std::string Slurp(const std::filesystem::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::ostringstream s;
  s << f.rdbuf();
  return s.str();
}

struct Planned {
  planner::NgaResult result;
  std::string json;
};

const Planned& Box() {
  static const Planned p = [] {
    planner::NgaOptions o;
    o.axes = 6;
    Planned x;
    x.result = planner::NgaPlanner(o).Plan(planner::shapes::Box(0.12, 0.06, 0.04));
    x.json = planner::AxesToJson(x.result, o, {});
    return x;
  }();
  return p;
}

TEST(AxesRecords, ReadsEveryAxisOfAPlannedPanelInRankOrder) {
  const Planned& p = Box();
  ASSERT_FALSE(p.result.axes.empty());
  const fw::GripperPanel panel = AxesJsonToPanel(p.json, "box");
  ASSERT_EQ(panel.axes.size(), p.result.axes.size());
  EXPECT_EQ(panel.frame, fw::PanelFrame::kRobot);
  EXPECT_NO_THROW(fw::CheckPanel(panel));
  for (size_t i = 0; i < panel.axes.size(); ++i) {
    const auto& r = panel.axes[i];
    const auto& a = p.result.axes[i];
    EXPECT_EQ(r.rank, a.rank);
    for (int c = 0; c < 3; ++c) {
      EXPECT_NEAR(r.position_m[static_cast<size_t>(c)], a.robot.position[c], 1e-9);
      EXPECT_NEAR(r.axis[static_cast<size_t>(c)], a.robot.axis[c], 1e-9);
      EXPECT_NEAR(r.approach[static_cast<size_t>(c)], a.robot.approach[c], 1e-9);
    }
    EXPECT_NEAR(r.width_m, a.checks.width_m, 1e-9);
    EXPECT_NEAR(r.score_m2, a.score_m2, 1e-9);
    EXPECT_NEAR(r.eigen_gap, a.eigen_gap, 1e-9);
    EXPECT_NEAR(r.segment_length_m, a.segment.length(), 1e-9);
    EXPECT_EQ(r.ill_defined, a.ill_defined);
    EXPECT_EQ(r.passed, a.checks.passed);
    EXPECT_EQ(r.plate_clear, a.checks.plate_clear);
  }
  AxesRecordOptions two;
  two.max_axes = 2;
  two.frame = fw::PanelFrame::kTable;
  const fw::GripperPanel t = AxesJsonToPanel(p.json, "box", two);
  ASSERT_EQ(t.axes.size(), std::min<size_t>(2, p.result.axes.size()));
  EXPECT_EQ(t.frame, fw::PanelFrame::kTable);
  EXPECT_NEAR(t.axes[0].position_m[2], p.result.axes[0].table.position.z(), 1e-9);
}

TEST(AxesRecords, BadFilesNameWhatIsWrong) {
  auto expect_bad = [](const std::string& text, const std::string& needle) {
    try {
      AxesJsonToPanel(text, "x.json");
      ADD_FAILURE() << "accepted; expected " << needle;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  expect_bad("{", "not JSON");
  expect_bad(R"({"format":"other","version":1,"axes":[]})", "\"format\"");
  expect_bad(R"({"format":"ngarig-axes","version":2,"axes":[]})", "\"version\"");
  expect_bad(R"({"format":"ngarig-axes","version":1,"axes":[]})", "no axes");
  nlohmann::json j = nlohmann::json::parse(Box().json);
  j["axes"][0]["grasp"]["robot"].erase("position");
  expect_bad(j.dump(), "axes[0].grasp.robot has no \"position\"");
  j = nlohmann::json::parse(Box().json);
  j["axes"][0]["checks"]["passed"] = 1;
  expect_bad(j.dump(), "axes[0].checks.passed is not true or false");
  // Issue #22: duplicate ranks were accepted (the controller takes the rank as the axis' identity).
  j = nlohmann::json::parse(Box().json);
  ASSERT_GE(j["axes"].size(), 2u);
  j["axes"][1]["rank"] = j["axes"][0]["rank"];
  expect_bad(j.dump(), "appears twice");
  j = nlohmann::json::parse(Box().json);
  j["axes"][0]["rank"] = 0;
  expect_bad(j.dump(), "ranks must be 1..");
}

TEST(ExportCli, WritesJsonLinesWithoutABus) {
  test::TempDir dir("ngarig-export");
  const auto axes = dir / "axes.json";
  std::ofstream(axes) << Box().json;
  const auto out = dir / "panel.jsonl";
  ASSERT_EQ(RunCli({"ngarig", "export", axes.string(), "--jsonl", out.string()}), kExitOk);
  EXPECT_EQ(Slurp(out), fw::PanelToJsonLines(ReadAxesJson(axes)));
  std::istringstream in(Slurp(out));
  std::string head;
  std::getline(in, head);
  EXPECT_EQ(nlohmann::json::parse(head)["axes"].get<size_t>(), Box().result.axes.size());
}

TEST(ExportCli, ExitCodesForBadInputAndAMissingInterface) {
  test::TempDir dir("ngarig-export");
  const auto axes = dir / "axes.json";
  std::ofstream(axes) << Box().json;
  EXPECT_EQ(RunCli({"ngarig", "export", axes.string()}), kExitBadInput);  // neither --can nor --jsonl
  EXPECT_EQ(RunCli({"ngarig", "export", axes.string(), "--node", "9", "--jsonl", "-"}), kExitBadInput);
  nlohmann::json j = nlohmann::json::parse(Box().json);
  j["axes"][0]["grasp"]["robot"]["position"][0] = 5.0;  // beyond the +-3.2767 m of the signal
  const auto far = dir / "far.json";
  std::ofstream(far) << j.dump();
  EXPECT_EQ(RunCli({"ngarig", "export", far.string(), "--jsonl", (dir / "x.jsonl").string()}), kExitBadInput);
  EXPECT_FALSE(std::filesystem::exists(dir / "x.jsonl"));  // nothing written for a bad panel
  // No such interface (and no AF_CAN on most CI kernels): a hardware fault, exit 3.
  EXPECT_EQ(RunCli({"ngarig", "export", axes.string(), "--can", "nosuchcan9"}), kExitHardware);
}

// The export options' table (issue #17) makes the flags: each takes its key with dashes, reaches the
// stage, and a bad value exits 2 before anything is written; the recorded command line reads back.
TEST(ExportCli, TheOptionTableMakesTheFlags) {
  test::TempDir dir("ngarig-export");
  const auto axes = dir / "axes.json";
  std::ofstream(axes) << Box().json;
  ASSERT_GT(Box().result.axes.size(), 2u);
  const auto out = dir / "two.jsonl";
  ASSERT_EQ(RunCli({"ngarig", "export", axes.string(), "--jsonl", out.string(), "--max-axes", "2", "--frame", "table"}),
            kExitOk);
  std::istringstream in(Slurp(out));
  std::string head;
  std::getline(in, head);
  EXPECT_EQ(nlohmann::json::parse(head)["axes"].get<int>(), 2);
  EXPECT_EQ(nlohmann::json::parse(head)["frame"].get<std::string>(), "table");
  for (const std::vector<std::string>& bad : std::vector<std::vector<std::string>>{
           {"--window", "17"}, {"--window", "0"}, {"--max-attempts", "11"}, {"--max-tries", "many"},
           {"--timeout-s", "0"}, {"--retransmit-ms", "0"}, {"--frame", "sideways"}, {"--max-axes", "101"}}) {
    const auto x = dir / "x.jsonl";
    std::vector<std::string> argv = {"ngarig", "export", axes.string(), "--jsonl", x.string()};
    argv.insert(argv.end(), bad.begin(), bad.end());
    EXPECT_EQ(RunCli(argv), kExitBadInput) << bad[0] << " " << bad[1];
    EXPECT_FALSE(std::filesystem::exists(x)) << bad[0];
  }
  ExportStageOptions o;
  o.axes = axes;
  o.jsonl = (dir / "again.jsonl").string();
  o.window = 4;
  o.max_attempts = 3;
  o.timeout_s = 2.5;
  o.max_axes = 1;
  const std::vector<std::string> cmd = ExportStageCommand(o);
  const std::string line = ShellJoined(cmd);
  for (const char* word : {"--window 4", "--max-attempts 3", "--timeout-s 2.5", "--max-axes 1"})
    EXPECT_NE(line.find(word), std::string::npos) << line;
  EXPECT_EQ(line.find("--max-tries"), std::string::npos) << line;  // at its default
  EXPECT_EQ(RunCli(cmd), kExitOk) << line;
  const nlohmann::json j = ToJson(o);
  for (const auto& f : ExportOptionFields()) EXPECT_TRUE(j.contains(f.key)) << f.key;
  EXPECT_EQ(j["window"].get<int>(), 4);
}

}  // namespace
}  // namespace ngarig::app
