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

TEST(ScanConfig, LoadsAFile) {
  test::TempDir dir;
  std::ofstream(dir / "rig.yaml") << "scan:\n  steps: 4\n  step_deg: 90\n";
  EXPECT_EQ(LoadScanConfig(dir / "rig.yaml").scan.steps, 4);
}

}  // namespace
}  // namespace ngarig::acq
