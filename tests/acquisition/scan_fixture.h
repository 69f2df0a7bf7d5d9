#pragma once
// A scan rig for tests: ManualClock, FakeStage and TestCamera (frames drawn at the stage's actual angle).
#include <chrono>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <string>
#include <vector>

#include "ngarig/acquisition/fake_stage.h"
#include "ngarig/acquisition/scan_controller.h"
#include "ngarig/acquisition/test_camera.h"
#include "ngarig/firmware_iface/clock.h"

namespace ngarig::acq::testing {

inline std::string ReadBytes(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

struct FakeRig {
  fw::ManualClock clock{std::chrono::seconds(1000)};
  Sleeper sleep = [this](std::chrono::nanoseconds d) { clock.Advance(d); };
  std::unique_ptr<FakeStage> stage;
  std::unique_ptr<TestCamera> camera;

  explicit FakeRig(FakeStageOptions so = {}, TestCameraOptions co = {}) { Rebuild(so, co); }
  // A fresh stage and camera, as after a process restart (the clock keeps going).
  void Rebuild(FakeStageOptions so, TestCameraOptions co = {}) {
    stage = std::make_unique<FakeStage>(so, clock, sleep);
    FakeStage* s = stage.get();
    camera = std::make_unique<TestCamera>(co, [s] { return s->PositionDeg(); }, clock);
  }
  ScanEnvironment Env(FileSystem* fs = nullptr) {
    ScanEnvironment e;
    e.clock = &clock;
    e.sleep = sleep;
    e.fs = fs;
    e.producer = "ngarig test";
    return e;
  }
  static ScanHooks Hooks() {
    ScanHooks h;
    h.utc_now = [] { return std::string("2026-01-01T00:00:00Z"); };
    return h;
  }
  ScanController Controller(const ScanOptions& o, ScanHooks hooks = Hooks(), FileSystem* fs = nullptr) {
    return ScanController(o, RigDescription{"sim", "", "fake"}, *stage, *camera, Env(fs), std::move(hooks));
  }
};

inline ScanOptions Options(const std::filesystem::path& out) {
  ScanOptions o;
  o.out_dir = out;
  return o;
}

}  // namespace ngarig::acq::testing
