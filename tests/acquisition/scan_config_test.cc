#include "ngarig/acquisition/scan_config.h"

#include <gtest/gtest.h>

#include <fstream>

#include "ngarig/acquisition/errors.h"
#include "ngarig/test/support.h"

namespace ngarig::acq {
namespace {

std::string Error(const std::string& text) {
  try {
    ParseScanConfig(text, "rig.yaml");
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(ScanConfig, EmptyFileGivesTheDefaults) {
  const ScanConfig c = ParseScanConfig("", "rig.yaml");
  EXPECT_EQ(c.scan.steps, 20);
  EXPECT_EQ(c.camera.device, "/dev/video0");
  EXPECT_EQ(c.drive.node_id, 1);
}

TEST(ScanConfig, ReadsEverySection) {
  const ScanConfig c = ParseScanConfig(R"(
scan: {steps: 10, step_deg: 36, extra_settle_ms: 300, background_pass: true, homing: current}
checks: {blur_ratio_min: 0.2, frozen: false}
camera: {device: /dev/video2, width_px: 640, height_px: 480, fourcc: YUYV, exposure: 120, white_balance_k: 4600}
drive: {node_id: 5, gear_ratio: 25, settle_timeout_ms: 5000, use_pdo: false}
)");
  EXPECT_EQ(c.scan.steps, 10);
  EXPECT_DOUBLE_EQ(c.scan.step_deg, 36);
  EXPECT_TRUE(c.scan.background_pass);
  EXPECT_EQ(c.scan.homing, Homing::kCurrentIsZero);
  EXPECT_DOUBLE_EQ(c.scan.checks.blur_ratio_min, 0.2);
  EXPECT_FALSE(c.scan.checks.frozen);
  EXPECT_EQ(c.camera.device, "/dev/video2");
  EXPECT_EQ(c.camera.fourcc, "YUYV");
  EXPECT_DOUBLE_EQ(*c.camera.exposure, 120);
  EXPECT_FALSE(c.camera.gain.has_value());
  EXPECT_EQ(c.drive.node_id, 5);
  EXPECT_EQ(c.drive.settle_timeout, std::chrono::milliseconds(5000));
  EXPECT_FALSE(c.drive.use_pdo);
}

// Issue #20: the drive's timing, the halt and ngarig's supervision by the drive are rig.yaml keys.
TEST(ScanConfig, ReadsTheDriveTimingHaltAndSupervisionKeys) {
  const ScanConfig c = ParseScanConfig(R"(
drive: {state_timeout_ms: 1500, stop_timeout_ms: 4000, sdo_timeout_ms: 500, sdo_retries: 2,
        heartbeat_period_ms: 50, heartbeat_consumer_factor: 4, heartbeat_consumer_margin_ms: 20,
        master_node_id: 100, master_heartbeat_period_ms: 80, drive_consumer_factor: 2,
        drive_supervision: false, abort_connection_option: 2, use_drive_pdo_mapping: true,
        sdo_poll_period_ms: 2, reset_communication_on_connect: false}
)");
  const fw::TurntableOptions& d = c.drive;
  EXPECT_EQ(d.state_timeout, std::chrono::milliseconds(1500));
  EXPECT_EQ(d.stop_timeout, std::chrono::milliseconds(4000));
  EXPECT_EQ(d.sdo_timeout, std::chrono::milliseconds(500));
  EXPECT_EQ(d.sdo_retries, 2);
  EXPECT_EQ(d.heartbeat_period, std::chrono::milliseconds(50));
  EXPECT_DOUBLE_EQ(d.heartbeat_consumer_factor, 4);
  EXPECT_EQ(d.heartbeat_consumer_margin, std::chrono::milliseconds(20));
  EXPECT_EQ(fw::HeartbeatConsumerTime(d), std::chrono::milliseconds(220));
  EXPECT_EQ(d.master_node_id, 100);
  EXPECT_EQ(d.master_heartbeat_period, std::chrono::milliseconds(80));
  EXPECT_DOUBLE_EQ(d.drive_consumer_factor, 2);
  EXPECT_FALSE(d.drive_supervision);
  EXPECT_EQ(d.abort_connection_option, 2);
  EXPECT_TRUE(d.use_drive_pdo_mapping);
  EXPECT_EQ(d.sdo_poll_period, std::chrono::milliseconds(2));
  EXPECT_FALSE(d.reset_communication_on_connect);
  // The defaults: 3 periods + 50 ms for ngarig's consumer; ngarig beats every 50 ms and the drive's
  // consumer is 3 of those (150 ms).
  const fw::TurntableOptions def = ParseScanConfig("", "rig.yaml").drive;
  EXPECT_EQ(fw::HeartbeatConsumerTime(def), std::chrono::milliseconds(350));
  EXPECT_EQ(def.master_heartbeat_period, std::chrono::milliseconds(50));
  EXPECT_DOUBLE_EQ(def.drive_consumer_factor, 3.0);
  EXPECT_EQ(def.abort_connection_option, 3);
  // Out of range: named before any device is touched.
  EXPECT_NE(Error("drive: {drive_consumer_factor: 1.0}").find("drive_consumer_factor"), std::string::npos);
  EXPECT_NE(Error("drive: {sdo_retries: 11}").find("sdo_retries"), std::string::npos);
  EXPECT_NE(Error("drive: {master_node_id: 1}").find("master_node_id"), std::string::npos);  // = node_id
}

TEST(ScanConfig, NamesTheBadKey) {
  EXPECT_NE(Error("scan: {stpes: 3}").find("rig.yaml: scan.stpes: unknown key"), std::string::npos);
  EXPECT_NE(Error("scna: {}").find("scna: unknown section"), std::string::npos);
  EXPECT_NE(Error("scan: {steps: many}").find("scan.steps: expected an integer, got 'many'"), std::string::npos);
  EXPECT_NE(Error("scan: {homing: sometimes}").find("scan.homing"), std::string::npos);
  EXPECT_NE(Error("scan: {steps: 0}").find("steps must be in 1..3600"), std::string::npos);
  EXPECT_NE(Error("camera: {fourcc: H264}").find("fourcc"), std::string::npos);
  EXPECT_NE(Error("drive: {node_id: 200}").find("node_id"), std::string::npos);
  EXPECT_NE(Error("scan: [1, 2]").find("expected a mapping"), std::string::npos);
  EXPECT_NE(Error("scan: {steps: [1]}").find("scan.steps"), std::string::npos);
  EXPECT_NE(Error("{{{").find("not valid YAML"), std::string::npos);
  EXPECT_THROW(LoadScanConfig("/nonexistent/rig.yaml"), InputError);
}

// Issue #22: ~440 bytes of nested aliases expanded to a gigabyte and hung the loader; a repeated
// key silently kept the last value. Both are refused with the file and the line named, fast.
TEST(ScanConfig, RefusesAliasesRepeatedKeysAndComplexKeys) {
  std::string bomb = "a: &a [x, x, x, x, x, x, x, x, x]\n";
  for (char c = 'b'; c <= 'i'; ++c)
    bomb += std::string(1, c) + ": &" + c + " [*" + static_cast<char>(c - 1) + ", *" + static_cast<char>(c - 1) +
            ", *" + static_cast<char>(c - 1) + ", *" + static_cast<char>(c - 1) + ", *" + static_cast<char>(c - 1) +
            ", *" + static_cast<char>(c - 1) + ", *" + static_cast<char>(c - 1) + ", *" + static_cast<char>(c - 1) +
            ", *" + static_cast<char>(c - 1) + "]\n";
  bomb += "scan: {steps: 4}\n";
  const std::string e = Error(bomb);
  EXPECT_NE(e.find("rig.yaml: line 2: an alias"), std::string::npos) << e;
  EXPECT_NE(Error("scan: {steps: 4, steps: 5}").find("the key 'steps' appears twice"), std::string::npos);
  EXPECT_NE(Error("scan:\n  steps: 4\nscan:\n  steps: 5\n").find("line 3: the key 'scan' appears twice"),
            std::string::npos);
  EXPECT_NE(Error("scan: {[1, 2]: 3}").find("not a plain value"), std::string::npos);
  std::string deep;
  for (int i = 0; i < 100; ++i) deep += "[";
  for (int i = 0; i < 100; ++i) deep += "]";
  EXPECT_NE(Error("scan: " + deep).find("nested deeper than"), std::string::npos);
  // The same key in different mappings is fine.
  EXPECT_EQ(ParseScanConfig("scan: {steps: 4}\ndrive: {node_id: 3}\nchecks: {}\n", "rig.yaml").scan.steps, 4);
}

TEST(ScanConfig, LoadsAFile) {
  test::TempDir dir;
  // A folder opens and reads as empty with std::ifstream: the scan ran with the defaults (issue #22).
  try {
    LoadScanConfig(dir.path());
    ADD_FAILURE() << "a folder was read as a configuration";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("is a folder"), std::string::npos) << e.what();
  }
  std::ofstream(dir / "rig.yaml") << "scan:\n  steps: 4\n  step_deg: 90\n";
  EXPECT_EQ(LoadScanConfig(dir / "rig.yaml").scan.steps, 4);
}

}  // namespace
}  // namespace ngarig::acq
