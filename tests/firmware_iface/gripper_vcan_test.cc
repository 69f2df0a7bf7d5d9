// The panel export over a real SocketCAN interface between two processes: `ngarig sim gripper
// --can IFACE --store FILE` receives, `ngarig export axes.json --can IFACE` sends, and the stored
// panel must equal axes.json (to the resolution of the CAN signals) and the export's own
// --jsonl output (byte for byte). axes.json comes from the planner (a mug). A second controller
// on node 2 loses 10 % of what it receives and of the acks it sends (--drop-rate), to exercise
// retransmission on the real interface, and shows that nodes do not interfere. Label vcan: run by
// tests/vcan/run-vcan-suite; the interface is NGARIG_VCAN_IFACE (default vcan0), skipped without it.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <net/if.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>
#include <thread>

#include "ngarig/planner/nga.h"
#include "ngarig/planner/nga_json.h"
#include "ngarig/planner/nga_shapes.h"
#include "ngarig/test/child_process.h"
#include "ngarig/test/support.h"

extern char** environ;

namespace ngarig::test {
namespace {

using namespace std::chrono_literals;

std::string Slurp(const std::filesystem::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::ostringstream s;
  s << f.rdbuf();
  return s.str();
}

// Starts args with stdout (and stderr) into `out`.
pid_t Spawn(std::vector<std::string> args, const std::filesystem::path& out) {
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&fa, 1, 2);
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, argv[0], &fa, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  if (rc != 0) throw std::runtime_error("cannot start " + args[0]);
  return pid;
}

int Wait(pid_t pid) {
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

class Process {
 public:
  Process(std::vector<std::string> args, std::filesystem::path log) : log_(std::move(log)) {
    pid_ = Spawn(std::move(args), log_);
  }
  ~Process() {
    if (pid_ <= 0) return;
    kill(pid_, SIGTERM);
    for (int i = 0; i < 300; ++i) {
      if (waitpid(pid_, nullptr, WNOHANG) == pid_) return;
      std::this_thread::sleep_for(10ms);
    }
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
  }
  bool running() {
    int status = 0;
    if (waitpid(pid_, &status, WNOHANG) == pid_) {
      pid_ = -1;
      return false;
    }
    return true;
  }
  const std::filesystem::path& log() const { return log_; }

 private:
  pid_t pid_ = -1;
  std::filesystem::path log_;
};

struct ExportRun {
  int rc = -1;
  std::string output;
  int frames = -1, retransmitted = -1;
  double ms = -1;
};

ExportRun Export(const std::filesystem::path& axes, int node, const std::filesystem::path& log,
                 std::vector<std::string> extra = {}) {
  std::vector<std::string> args = {NGARIG_BIN, "--log-level", "warn", "export", axes.string(), "--can", VcanIface(),
                                   "--node", std::to_string(node), "--timeout-s", "120", "--max-tries", "1000"};
  args.insert(args.end(), extra.begin(), extra.end());
  ExportRun r;
  r.rc = Wait(Spawn(args, log));
  r.output = Slurp(log);
  std::smatch m;
  const std::regex re(R"((\d+) frames \((\d+) retransmitted\).* ([0-9.]+) ms)");
  if (std::regex_search(r.output, m, re)) {
    r.frames = std::stoi(m[1]);
    r.retransmitted = std::stoi(m[2]);
    r.ms = std::stod(m[3]);
  }
  return r;
}

// Writes axes.json of a mug (6 axes asked for).
void PlanMug(const std::filesystem::path& out) {
  planner::NgaOptions o;
  o.axes = 6;
  const planner::NgaResult r = planner::NgaPlanner(o).Plan(planner::shapes::Mug());
  planner::AxesJsonContext ctx;
  ctx.generator = "gripper_vcan_test";
  planner::WriteAxesJson(out, r, o, ctx);
}

// The stored JSON lines against axes.json, field by field, to the signals' resolution.
void ExpectStoredEqualsAxesJson(const std::string& stored, const std::filesystem::path& axes_path) {
  const auto axes = nlohmann::json::parse(Slurp(axes_path))["axes"];
  std::istringstream in(stored);
  std::string line;
  ASSERT_TRUE(std::getline(in, line));
  const auto head = nlohmann::json::parse(line);
  EXPECT_EQ(head["format"], "ngarig-gripper-panel");
  EXPECT_EQ(head["frame"], "robot");
  ASSERT_EQ(head["axes"].get<size_t>(), axes.size());
  for (size_t i = 0; i < axes.size(); ++i) {
    SCOPED_TRACE("axis " + std::to_string(i));
    ASSERT_TRUE(std::getline(in, line));
    const auto s = nlohmann::json::parse(line);
    const auto& a = axes[i];
    const auto& g = a["grasp"]["robot"];
    EXPECT_EQ(s["rank"], a["rank"]);
    for (size_t c = 0; c < 3; ++c) {
      EXPECT_NEAR(s["position_m"][c].get<double>(), g["position"][c].get<double>(), 0.5e-4 + 1e-9);
      EXPECT_NEAR(s["axis"][c].get<double>(), g["axis"][c].get<double>(), 0.5 / 32767 + 1e-9);
      EXPECT_NEAR(s["approach"][c].get<double>(), g["approach"][c].get<double>(), 0.5 / 32767 + 1e-9);
    }
    EXPECT_NEAR(s["width_m"].get<double>(), a["width_m"].get<double>(), 0.5e-4 + 1e-9);
    EXPECT_NEAR(s["score_m2"].get<double>(), a["score_m2"].get<double>(), 0.5e-6 + 1e-9);
    EXPECT_NEAR(s["eigen_gap"].get<double>(), a["eigen_gap"].get<double>(), 0.5e-4 + 1e-9);
    EXPECT_NEAR(s["segment_length_m"].get<double>(), a["segment"]["length_m"].get<double>(), 0.5e-4 + 1e-9);
    EXPECT_NEAR(s["worst_contact_angle_deg"].get<double>(), a["checks"]["worst_contact_angle_deg"].get<double>(),
                0.025 + 1e-9);
    EXPECT_NEAR(s["epsilon"].get<double>(), a["checks"]["epsilon"].get<double>(), 0.5 / 65535 + 1e-9);
    EXPECT_NEAR(s["rank_weight"].get<double>(), a["rank_weight"].get<double>(), 0.5e-4 + 1e-9);
    EXPECT_EQ(s["ill_defined"], a["ill_defined"]);
    for (const char* k : {"passed", "contacts_found", "force_closure", "width_ok", "plate_clear"})
      EXPECT_EQ(s[k], a["checks"][k]) << k;
  }
  EXPECT_FALSE(std::getline(in, line));
}

bool WaitForFile(const std::filesystem::path& p, std::chrono::seconds limit) {
  const auto end = std::chrono::steady_clock::now() + limit;
  while (std::chrono::steady_clock::now() < end) {
    if (std::filesystem::exists(p)) return true;
    std::this_thread::sleep_for(20ms);
  }
  return false;
}

TEST(GripperVcan, ExportedPanelIsStoredByTheSimulatedControllerProcess) {
  if (if_nametoindex(VcanIface().c_str()) == 0)
    GTEST_SKIP() << "SKIPPED: no interface " << VcanIface() << " (run tests/vcan/run-vcan-suite, which makes one)";
  if (access(NGARIG_BIN, X_OK) != 0) GTEST_SKIP() << "SKIPPED: no ngarig binary at " << NGARIG_BIN;
  TempDir dir("ngarig-vcan-gripper");
  const auto axes = dir / "axes.json";
  PlanMug(axes);
  const auto stored1 = dir / "stored1.jsonl", stored2 = dir / "stored2.jsonl";
  Process g1({NGARIG_BIN, "sim", "gripper", "--can", VcanIface(), "--node", "1", "--store", stored1.string()},
             dir / "gripper1.log");
  Process g2({NGARIG_BIN, "sim", "gripper", "--can", VcanIface(), "--node", "2", "--store", stored2.string(),
              "--drop-rate", "0.1", "--seed", std::to_string(Seed())},
             dir / "gripper2.log");

  // First export: also covers the controller processes' start-up (the sender retransmits until
  // they answer).
  const ExportRun first = Export(axes, 1, dir / "export1.log", {"--jsonl", (dir / "sent.jsonl").string()});
  ASSERT_EQ(first.rc, 0) << first.output << "\ngripper: " << Slurp(g1.log());
  ASSERT_TRUE(WaitForFile(stored1, 10s));
  const std::string sent = Slurp(dir / "sent.jsonl");
  EXPECT_EQ(Slurp(stored1), sent);
  ExpectStoredEqualsAxesJson(Slurp(stored1), axes);

  // Second export to the running controller: the figure for a warm transfer.
  std::filesystem::remove(stored1);
  // (a long retransmission timeout: a slow, emulated VM must not cause spurious retransmissions)
  ExportRun warm = Export(axes, 1, dir / "export2.log", {"--retransmit-ms", "500"});
  ASSERT_EQ(warm.rc, 0) << warm.output;
  if (!WaitForFile(stored1, 10s)) {
    // The transfer id is 8 bits of the clock and the panel's CRC: 1 time in 256 the same panel gets
    // the last transfer's id, its Begin equals the last one, and the controller, which holds that
    // very panel, takes it for a retransmission and acknowledges "stored" without writing again
    // (correct: the panel is stored). The warm figure is then taken on one more export.
    warm = Export(axes, 1, dir / "export3.log", {"--retransmit-ms", "500"});
    ASSERT_EQ(warm.rc, 0) << warm.output;
    ASSERT_TRUE(WaitForFile(stored1, 10s)) << "gripper: " << Slurp(g1.log());
  }
  EXPECT_EQ(Slurp(stored1), sent);
  // Protocol version 2 (docs/gripper-export.md): PANEL_BEGIN, six parts per axis, PANEL_END.
  EXPECT_EQ(warm.frames, 2 + 6 * static_cast<int>(nlohmann::json::parse(Slurp(axes))["axes"].size()))
      << warm.output;  // nothing lost on a vcan
  EXPECT_EQ(warm.retransmitted, 0) << warm.output;
  EXPECT_FALSE(std::filesystem::exists(stored2));  // node 2 took nothing of node 1's panel

  // Node 2 loses 10 % of the frames it receives and of the acks it sends.
  const ExportRun lossy = Export(axes, 2, dir / "export3.log", {"--retransmit-ms", "20"});
  ASSERT_EQ(lossy.rc, 0) << lossy.output << "\ngripper 2: " << Slurp(g2.log());
  ASSERT_TRUE(WaitForFile(stored2, 10s));
  EXPECT_EQ(Slurp(stored2), sent);
  EXPECT_TRUE(g1.running());
  EXPECT_TRUE(g2.running());
  std::cout << "[figures] vcan " << VcanIface() << ": first export (with controller start-up) " << first.frames
            << " frames, " << first.ms << " ms; warm export " << warm.frames << " frames (" << warm.retransmitted
            << " retransmitted), " << warm.ms << " ms; 10 % drop at the controller: " << lossy.frames << " frames ("
            << lossy.retransmitted << " retransmitted), " << lossy.ms << " ms\n";
}

}  // namespace
}  // namespace ngarig::test
