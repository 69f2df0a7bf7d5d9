// `ngarig scan --can IFACE --camera test` over a real SocketCAN interface against `ngarig sim drive`
// running as a separate process (label vcan: tests/vcan/run-vcan-suite runs it natively or in its
// VM; without the interface every test is skipped loudly). The scan runs in this process through
// RunCli, exactly as the command line does.
#include <gtest/gtest.h>
#include <net/if.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include "ngarig/acquisition/session.h"
#include "ngarig/app/cli.h"
#include "ngarig/firmware_iface/socketcan_bus.h"
#include "ngarig/sim/sim_drive.h"
#include "ngarig/test/child_process.h"
#include "ngarig/test/ngarig_cli.h"
#include "ngarig/test/support.h"

namespace ngarig::test {
namespace {

using namespace std::chrono_literals;
namespace fs = std::filesystem;

std::string Iface() { return VcanIface(); }

// `ngarig sim drive --can IFACE --node 1 [--faults FILE]` as a child process, up once its
// first heartbeat is on the bus; SIGTERM on destruction.
class DriveProcess {
 public:
  DriveProcess(const fs::path& dir, const sim::SimDriveFaults& faults) : child_(Args(dir, faults)) {
    fw::SocketCanOptions o;
    o.interface = Iface();
    fw::SocketCanBus bus(o);
    const auto deadline = std::chrono::steady_clock::now() + 60s;  // a large binary, maybe emulated
    for (;;) {
      if (auto f = bus.Receive(100ms); f && f->id == 0x701) break;
      if (!child_.Running()) throw std::runtime_error("ngarig sim drive exited early");
      if (std::chrono::steady_clock::now() > deadline) throw std::runtime_error("ngarig sim drive sent no heartbeat");
    }
  }

 private:
  static std::vector<std::string> Args(const fs::path& dir, const sim::SimDriveFaults& faults) {
    std::vector<std::string> args = {NGARIG_BIN, "--log-level", "warn", "sim", "drive", "--can", Iface(), "--node", "1"};
    if (faults.Any()) {
      const auto path = dir / "faults.json";
      std::ofstream(path) << faults.ToJson();
      args.insert(args.end(), {"--faults", path.string()});
    }
    return args;
  }
  ChildProcess child_;
};

class ScanVcan : public ::testing::Test {
 protected:
  void SetUp() override {
    if (if_nametoindex(Iface().c_str()) == 0)
      GTEST_SKIP() << "VCAN TEST SKIPPED: no interface " << Iface() << " (run tests/vcan/run-vcan-suite)";
    // Timing under software emulation: a looser heartbeat and SDO timeout than on a real rig.
    std::ofstream(dir_ / "rig.yaml") << "scan: {steps: " << steps_ << ", step_deg: 18, extra_settle_ms: 50}\n"
                                     << "drive: {sdo_timeout_ms: 1000, heartbeat_consumer_factor: 3, master_heartbeat_period_ms: 100, drive_consumer_factor: 3}\n";
  }
  std::vector<std::string> ScanArgs() const {
    return {"scan", "--can", Iface(), "--camera", "test", "--config", (dir_ / "rig.yaml").string()};
  }
  static std::string ReadFile(const fs::path& p) {
    std::ifstream in(p);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  }
  TempDir dir_{"ngarig-vcan-scan"};
  int steps_ = 6;
};

TEST_F(ScanVcan, ScansOverTheDriveProcessAndLogsTheCanTraffic) {
  DriveProcess drive(dir_.path(), {});
  const fs::path out = dir_ / "s";
  auto args = ScanArgs();
  args.insert(args.end(), {"--out", out.string()});
  ASSERT_EQ(Ngarig(args), app::kExitOk);
  const acq::Session s = acq::LoadSession(out);
  EXPECT_EQ(s.status, acq::SessionStatus::kComplete);
  EXPECT_EQ(s.rig.kind, "can");
  ASSERT_EQ(s.GoodViews(acq::Pass::kObject), steps_);
  for (const auto& v : s.views) {
    ASSERT_TRUE(v.commanded_deg && v.reported_deg) << "view " << v.index;
    EXPECT_NEAR(*v.reported_deg, *v.commanded_deg, 0.01) << "view " << v.index;
    EXPECT_TRUE(fs::exists(out / v.file)) << v.file;
  }
  // The CAN log is candump -l format on the real interface: SDO requests and answers, the
  // drive's heartbeat, and the RPDO set-points.
  const std::string log = ReadFile(out / "can.log");
  EXPECT_NE(log.find(") " + Iface() + " 601#"), std::string::npos);
  EXPECT_NE(log.find(") " + Iface() + " 581#"), std::string::npos);
  EXPECT_NE(log.find(") " + Iface() + " 701#05"), std::string::npos);
  EXPECT_NE(log.find(") " + Iface() + " 201#"), std::string::npos);
}

TEST_F(ScanVcan, ADriveFaultMidScanExitsThreeAndResumeOnARebootedDriveCompletes) {
  const fs::path out = dir_ / "s";
  {
    sim::SimDriveFaults faults;
    faults.fault_at_position_counts = 35840;  // 63 deg: during the move to view 4 (72 deg); views 0-3 are kept
    faults.fault_error_code = 0x2310;         // continuous over-current
    DriveProcess drive(dir_.path(), faults);
    auto args = ScanArgs();
    args.insert(args.end(), {"--out", out.string()});
    EXPECT_EQ(Ngarig(args), app::kExitHardware);
  }
  const acq::Session broken = acq::LoadSession(out);
  EXPECT_EQ(broken.status, acq::SessionStatus::kIncomplete);
  EXPECT_NE(broken.incomplete_reason.find("0x2310"), std::string::npos) << broken.incomplete_reason;
  EXPECT_EQ(broken.GoodViews(acq::Pass::kObject), 4);  // views 0, 18, 36 and 54 deg
  // A fresh drive process has lost its position: the resume re-homes and finishes the scan.
  DriveProcess drive(dir_.path(), {});
  auto args = ScanArgs();
  args.insert(args.end(), {"--resume", out.string()});
  ASSERT_EQ(Ngarig(args), app::kExitOk);
  const acq::Session s = acq::LoadSession(out);
  EXPECT_EQ(s.status, acq::SessionStatus::kComplete);
  EXPECT_EQ(s.GoodViews(acq::Pass::kObject), steps_);
}

}  // namespace
}  // namespace ngarig::test
