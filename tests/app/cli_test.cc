#include "ngarig/app/cli.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "ngarig/test/support.h"

namespace ngarig::app {
namespace {

int Ngarig(std::vector<std::string> args) {
  args.insert(args.begin(), "ngarig");
  return RunCli(args);
}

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

}  // namespace
}  // namespace ngarig::app
