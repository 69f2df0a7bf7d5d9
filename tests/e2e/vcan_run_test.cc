// End to end over a real SocketCAN interface (labels vcan and e2e; run by tests/vcan/run-vcan-suite,
// natively or in its VM): `ngarig sim drive --can IFACE` and `ngarig sim gripper --can IFACE` run as
// separate processes, and `ngarig run --can IFACE --camera sim` scans with the rendered camera,
// calibrates, reconstructs, plans and exports over CAN. The gripper simulator must end up holding
// the panel of axes.json, and the session must hold the run's candump log.
#include <gtest/gtest.h>
#include <net/if.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <thread>

#include "ngarig/acquisition/session.h"
#include "ngarig/app/cli.h"
#include "ngarig/firmware_iface/socketcan_bus.h"
#include "ngarig/test/child_process.h"
#include "ngarig/test/support.h"

namespace ngarig::test {
namespace {

using namespace std::chrono_literals;
namespace fs = std::filesystem;
using nlohmann::json;

std::vector<json> JsonLines(const fs::path& p) {
  std::vector<json> out;
  std::ifstream in(p);
  for (std::string line; std::getline(in, line);)
    if (!line.empty()) out.push_back(json::parse(line));
  return out;
}

TEST(E2eVcan, RunOverCanWithTheDriveAndTheGripperAsProcesses) {
  const std::string iface = VcanIface();
  if (if_nametoindex(iface.c_str()) == 0)
    GTEST_SKIP() << "VCAN TEST SKIPPED: no interface " << iface << " (run tests/vcan/run-vcan-suite)";
  TempDir dir("ngarig-e2e-vcan");
  const fs::path store = dir / "gripper_store.jsonl";
  ChildProcess drive({NGARIG_BIN, "--log-level", "warn", "sim", "drive", "--can", iface, "--node", "1"});
  ChildProcess gripper({NGARIG_BIN, "--log-level", "warn", "sim", "gripper", "--can", iface, "--store", store.string()});
  {  // both up: the drive's first heartbeat (the gripper starts faster than the drive)
    fw::SocketCanOptions o;
    o.interface = iface;
    fw::SocketCanBus bus(o);
    const auto deadline = std::chrono::steady_clock::now() + 60s;
    while (true) {
      if (auto f = bus.Receive(100ms); f && f->id == 0x701) break;
      ASSERT_TRUE(drive.Running()) << "ngarig sim drive exited";
      ASSERT_LT(std::chrono::steady_clock::now(), deadline) << "no heartbeat from ngarig sim drive";
    }
    std::this_thread::sleep_for(500ms);
    ASSERT_TRUE(gripper.Running()) << "ngarig sim gripper exited";
  }
  // Timing for software emulation: looser heartbeat and SDO timeouts than a real rig's.
  std::ofstream(dir / "rig.yaml") << "drive: {sdo_timeout_ms: 1000, heartbeat_consumer_factor: 3, master_heartbeat_period_ms: 100, drive_consumer_factor: 3}\n"
                                  << "scan: {extra_settle_ms: 50}\n"
                                  << "export: {target: can, interface: " << iface << "}\n";
  const fs::path out = dir / "run";
  ASSERT_EQ(app::RunCli({"ngarig", "run", "--can", iface, "--camera", "sim", "--config", (dir / "rig.yaml").string(),
                         "--out", out.string()}),
            app::kExitOk);
  const acq::Session s = acq::LoadSession(out);
  EXPECT_EQ(s.GoodViews(acq::Pass::kObject), 20);
  std::stringstream log;
  log << std::ifstream(out / "can.log").rdbuf();
  EXPECT_NE(log.str().find(") " + iface + " 601#"), std::string::npos) << "the session's can.log holds the SDO traffic";

  // The gripper stored what axes.json says (within the CAN signals' resolution).
  for (int i = 0; i < 50 && !fs::exists(store); ++i) std::this_thread::sleep_for(100ms);
  ASSERT_TRUE(fs::exists(store));
  std::ifstream in(out / "axes.json");
  const json axes = json::parse(in);
  const auto stored = JsonLines(store);
  ASSERT_FALSE(stored.empty());
  std::vector<json> axis_lines;
  for (const auto& l : stored)
    if (l.contains("rank")) axis_lines.push_back(l);
  ASSERT_EQ(axis_lines.size(), axes["axes"].size());
  for (std::size_t i = 0; i < axis_lines.size(); ++i) {
    const auto& a = axes["axes"][i];
    EXPECT_EQ(axis_lines[i]["rank"], a["rank"]);
    const std::string d = axis_lines[i].dump();
    ASSERT_TRUE(axis_lines[i].contains("axis")) << d;
    double dot = 0;
    for (int k = 0; k < 3; ++k) dot += axis_lines[i]["axis"][k].get<double>() * a["direction"][k].get<double>();
    EXPECT_GT(std::abs(dot), 0.9999) << d;
  }
}

}  // namespace
}  // namespace ngarig::test
