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

TEST(Cli, CommandsNotBuiltYetSaySoAndFail) {
  EXPECT_EQ(Ngarig({"calibrate", "somewhere"}), kExitJobFailed);
  EXPECT_EQ(Ngarig({"serve", "--config", "rig.yaml"}), kExitJobFailed);
}

TEST(Cli, RunReportsEachStageHonestly) {
  test::TempDir dir;
  const auto out = dir.path() / "demo";
  EXPECT_EQ(Ngarig({"run", "--sim", "--out", out.string()}), kExitJobFailed);  // incomplete pipeline is a failure
  EXPECT_EQ(Ngarig({"run", "--sim", "--partial", "--out", out.string()}), kExitOk);
  std::ifstream in(out / "run.json");
  ASSERT_TRUE(in);
  const auto j = nlohmann::json::parse(in);
  ASSERT_EQ(j["stages"].size(), 5u);
  bool complete = j["complete"];
  int not_built = 0;
  for (const auto& s : j["stages"]) not_built += s["status"] == "not_built";
  EXPECT_EQ(complete, not_built == 0);
  EXPECT_FALSE(std::filesystem::exists(out / "axes.json") && not_built > 0);
}

}  // namespace
}  // namespace ngarig::app
