#include "ngarig/app/cli.h"
#include "ngarig/app/rig_config.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "ngarig/test/ngarig_cli.h"
#include "ngarig/test/support.h"

namespace ngarig::app {
namespace {

using test::Ngarig;

TEST(Cli, HelpAndVersionExitZero) {
  EXPECT_EQ(Ngarig({"--help"}), kExitOk);
  EXPECT_EQ(Ngarig({"--version"}), kExitOk);
  EXPECT_EQ(Ngarig({"run", "--help"}), kExitOk);
}

TEST(Cli, BadUsageExitsTwo) {
  EXPECT_EQ(Ngarig({}), kExitBadInput);                      // no subcommand
  EXPECT_EQ(Ngarig({"frobnicate"}), kExitBadInput);          // unknown subcommand
  EXPECT_EQ(Ngarig({"--log-level", "loud", "run"}), kExitBadInput);
  EXPECT_EQ(Ngarig({"run", "--sim"}), kExitBadInput);        // --out is required
  test::TempDir dir;
  EXPECT_EQ(Ngarig({"run", "--out", dir.path().string()}), kExitBadInput);  // neither --sim nor --can
}

// Result files are written whole or not at all (issue #17): a plan leaves axes.json and nothing else
// in its folder; when axes.json cannot be written (a folder of that name in the way) the job fails
// with the storage status, 5 (not 2, "bad input"), and what was there is left alone.
TEST(Cli, APlanIsWrittenWholeAndAFailedWriteIsTheStorageStatus) {
  test::TempDir dir;
  std::ofstream(dir.path() / "cube.obj") << "v 0 0 0\nv 0.05 0 0\nv 0.05 0.05 0\nv 0 0.05 0\n"
                                            "v 0 0 0.05\nv 0.05 0 0.05\nv 0.05 0.05 0.05\nv 0 0.05 0.05\n"
                                            "f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\n"
                                            "f 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n";
  const auto out = dir.path() / "plan";
  ASSERT_EQ(Ngarig({"plan", "--mesh", (dir.path() / "cube.obj").string(), "--out", (out / "axes.json").string()}),
            kExitOk);
  std::vector<std::string> names;
  for (const auto& e : std::filesystem::directory_iterator(out)) names.push_back(e.path().filename().string());
  EXPECT_EQ(names, std::vector<std::string>{"axes.json"});
  const auto blocked = dir.path() / "blocked";
  std::filesystem::create_directories(blocked / "axes.json" / "keep");
  EXPECT_EQ(Ngarig({"plan", "--mesh", (dir.path() / "cube.obj").string(), "--out", (blocked / "axes.json").string()}),
            kExitStorage);
  EXPECT_TRUE(std::filesystem::is_directory(blocked / "axes.json" / "keep"));
  // A file in the way of the output folder: the same status, the message names the path.
  std::ofstream(dir.path() / "a_file") << "x";
  testing::internal::CaptureStderr();
  EXPECT_EQ(Ngarig({"plan", "--mesh", (dir.path() / "cube.obj").string(), "--out",
                    (dir.path() / "a_file" / "plan" / "axes.json").string()}),
            kExitStorage);
  EXPECT_NE(testing::internal::GetCapturedStderr().find("a_file"), std::string::npos);
  testing::internal::CaptureStderr();
  EXPECT_EQ(Ngarig({"board", "--board", "ring", "--out", (dir.path() / "a_file" / "b.svg").string()}), kExitStorage);
  EXPECT_NE(testing::internal::GetCapturedStderr().find("a_file"), std::string::npos);
}

// The reconstruction suite on a rig it is given (--rig, a sim rig file): the cases are rendered
// with that rig's views; a bad rig file is bad input naming the file and field, before any case.
TEST(Cli, BenchReconstructionRendersOnTheRigItIsGiven) {
  test::TempDir dir;
  std::ofstream(dir.path() / "eight.yaml") << "views: 8\nstep_deg: 45\n";
  std::ofstream(dir.path() / "bad.yaml") << "views: -3\n";
  const auto json_path = dir.path() / "suite.json";
  testing::internal::CaptureStdout();
  EXPECT_EQ(Ngarig({"--log-level", "warn", "bench", "reconstruction", "--objects", "box", "--materials", "glaze",
                    "--paths", "background", "--rig", (dir.path() / "eight.yaml").string(), "--json",
                    json_path.string()}),
            kExitOk);
  const std::string out = testing::internal::GetCapturedStdout();
  EXPECT_NE(out.find("(8 views of 640 x 480)"), std::string::npos) << out;
  std::ifstream in(json_path);
  const auto j = nlohmann::json::parse(in);
  ASSERT_EQ(j["cases"].size(), 1u);
  EXPECT_EQ(j["cases"][0]["object"], "box");
  EXPECT_EQ(j["cases"][0]["status"], "ok") << j["cases"][0].dump();
  testing::internal::CaptureStderr();
  EXPECT_EQ(Ngarig({"bench", "reconstruction", "--objects", "box", "--rig", (dir.path() / "bad.yaml").string()}),
            kExitBadInput);
  const std::string err = testing::internal::GetCapturedStderr();
  EXPECT_NE(err.find("bad.yaml"), std::string::npos) << err;
  EXPECT_NE(err.find("views"), std::string::npos) << err;
}

TEST(Cli, RunChecksEverythingBeforeAnyStage) {
  test::TempDir dir;
  const auto out = dir.path() / "s";
  std::ofstream(dir.path() / "bad_key.yaml") << "reconstruction: {voxel_mn: 2}\n";
  std::ofstream(dir.path() / "bad_value.yaml") << "plan: {friction: 7}\n";
  std::ofstream(dir.path() / "bad_section.yaml") << "gripper: {}\n";
  std::ofstream(dir.path() / "bad_scan.yaml") << "scan: {steps: -3}\n";
  for (const char* f : {"bad_key.yaml", "bad_value.yaml", "bad_section.yaml", "bad_scan.yaml"}) {
    testing::internal::CaptureStderr();
    EXPECT_EQ(Ngarig({"run", "--sim", "--config", (dir.path() / f).string(), "--out", out.string()}), kExitBadInput) << f;
    const std::string err = testing::internal::GetCapturedStderr();
    EXPECT_NE(err.find(f), std::string::npos) << "the message names the file: " << err;
    EXPECT_FALSE(std::filesystem::exists(out)) << f;  // nothing started
  }
  EXPECT_EQ(Ngarig({"run", "--sim", "--stages", "scan,paint", "--out", out.string()}), kExitBadInput);
  EXPECT_EQ(Ngarig({"run", "--from", (dir.path() / "none").string()}), kExitBadInput);
  EXPECT_EQ(Ngarig({"run", "--sim", "--can", "can0", "--out", out.string()}), kExitBadInput);
  EXPECT_FALSE(std::filesystem::exists(out));
}

// --set SECTION.KEY=VALUE on run and scan: a bad word exits 2 naming it, before anything starts.
TEST(Cli, RunAndScanSetWordsAreCheckedBeforeAnyStage) {
  test::TempDir dir;
  const auto out = dir.path() / "s";
  for (const std::vector<std::string>& words : std::vector<std::vector<std::string>>{
           {"run", "drive.nope=1"},
           {"run", "drive.node_id=300"},           // out of range: Check()
           {"run", "reconstruction.voxel_mm=x"},
           {"run", "calibration.no_such_key=1"},
           {"run", "plan.friction=9"},             // out of range: NgaOptions::Check()
           {"run", "plan.no_such_option=1"},
           {"run", "plan.max_opening_mm=5000"},    // rig.yaml's mm key, out of range
           {"run", "export.window=17"},            // out of range: ExportStageOptions::Check()
           {"run", "export.frame=sideways"},
           {"run", "voxel_mm=2"},                  // no section
           {"scan", "reconstruction.voxel_mm=2"},  // scan takes the scan's sections only
           {"scan", "camera.exposure=bright"}}) {
    testing::internal::CaptureStderr();
    EXPECT_EQ(Ngarig({words[0], "--sim", "--out", out.string(), "--set", words[1]}), kExitBadInput) << words[1];
    const std::string err = testing::internal::GetCapturedStderr();
    EXPECT_NE(err.find("--set"), std::string::npos) << err;
    EXPECT_FALSE(std::filesystem::exists(out)) << words[1];
  }
}

TEST(Cli, ReconstructRejectsABadRegionWithAMessage) {
  test::TempDir dir;
  for (const char* region : {"1,2,3", "0,0,0,1,1,x", "0,0,0,-1,1,1", "0,0,0,1,1,1,5"}) {
    testing::internal::CaptureStderr();
    EXPECT_EQ(Ngarig({"reconstruct", dir.path().string(), "--region", region}), kExitBadInput) << region;
    const std::string err = testing::internal::GetCapturedStderr();
    EXPECT_NE(err.find("--region"), std::string::npos) << region << ": " << err;
  }
  // Bad options are named before the session is read (this folder is not one).
  testing::internal::CaptureStderr();
  EXPECT_EQ(Ngarig({"reconstruct", dir.path().string(), "--close-mm", "-1"}), kExitBadInput);
  std::string err = testing::internal::GetCapturedStderr();
  EXPECT_NE(err.find("close_radius_mm"), std::string::npos) << err;
  testing::internal::CaptureStderr();
  EXPECT_EQ(Ngarig({"reconstruct", dir.path().string(), "--max-hole-px", "-5"}), kExitBadInput);
  err = testing::internal::GetCapturedStderr();
  EXPECT_NE(err.find("max_hole_px"), std::string::npos) << err;
  EXPECT_EQ(Ngarig({"reconstruct", dir.path().string(), "--max-hole-px", "lots"}), kExitBadInput);
}

TEST(Cli, ConfigInitWritesADefaultThatChecksClean) {
  test::TempDir dir;
  testing::internal::CaptureStdout();
  ASSERT_EQ(Ngarig({"config", "init"}), kExitOk);
  const std::string yaml = testing::internal::GetCapturedStdout();
  for (const char* key : {"can_interface", "node_id", "motor_counts_per_rev", "profile_velocity_deg_s", "extra_settle_ms",
                          "camera", "exposure", "layout", "voxel_mm", "threshold", "max_opening_mm", "profile", "finger_width_m",
                          "friction", "robot_from_table", "export"})
    EXPECT_NE(yaml.find(key), std::string::npos) << key;
  const auto path = dir.path() / "rig.yaml";
  std::ofstream(path) << yaml;
  EXPECT_EQ(Ngarig({"config", "check", path.string()}), kExitOk);
  std::ofstream(dir.path() / "typo.yaml") << "drive: {node_idd: 3}\n";
  EXPECT_EQ(Ngarig({"config", "check", (dir.path() / "typo.yaml").string()}), kExitBadInput);
  // The planner profile (docs/nga.md): cad or scan, anything else named in the message.
  std::ofstream(dir.path() / "cad.yaml") << "plan: {profile: cad}\n";
  EXPECT_EQ(Ngarig({"config", "check", (dir.path() / "cad.yaml").string()}), kExitOk);
  std::ofstream(dir.path() / "lab.yaml") << "plan: {profile: lab}\n";
  testing::internal::CaptureStderr();
  EXPECT_EQ(Ngarig({"config", "check", (dir.path() / "lab.yaml").string()}), kExitBadInput);
  const std::string err = testing::internal::GetCapturedStderr();
  EXPECT_NE(err.find("plan.profile"), std::string::npos) << err;
}

// The rig.yaml `config init` writes is what `scan --config` takes too (its scan, checks, camera and drive
// sections): it was refused ("rig: unknown section"), so one file could not serve both commands.
TEST(Cli, ScanTakesTheRigConfiguration) {
  test::TempDir dir;
  std::string yaml = DefaultRigConfigYaml();
  for (const auto& [from, to] : {std::pair<std::string, std::string>{"  steps: 20 ", "  steps: 2  "},
                                 {"  step_deg: 18", "  step_deg: 90"}}) {
    const auto at = yaml.find(from);
    ASSERT_NE(at, std::string::npos) << from;
    yaml.replace(at, from.size(), to);
  }
  const auto path = dir.path() / "rig.yaml";
  std::ofstream(path) << yaml;
  const auto session = dir.path() / "s";
  ASSERT_EQ(Ngarig({"--log-level", "warn", "scan", "--sim", "--camera", "test", "--config", path.string(), "--out",
                    session.string()}),
            kExitOk);
  std::ifstream in(session / "session.json");
  const auto j = nlohmann::json::parse(in);
  EXPECT_EQ(j["views"].size(), 2u);
  EXPECT_EQ(j["rig"]["steps"], 2);
  // A bad value in a section scan does not use is still named (the whole file is checked).
  std::ofstream(dir.path() / "bad.yaml") << "plan: {profile: lab}\n";
  EXPECT_EQ(Ngarig({"scan", "--sim", "--camera", "test", "--config", (dir.path() / "bad.yaml").string(), "--out",
                    (dir.path() / "s2").string()}),
            kExitBadInput);
}

}  // namespace
}  // namespace ngarig::app
