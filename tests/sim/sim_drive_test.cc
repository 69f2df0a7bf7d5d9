// The simulated CiA 402 drive, checked against CiA 301 / CiA 402 with raw CAN frames: a tiny
// scripted master on a second VirtualBus endpoint (not the firmware_iface master), a
// ManualClock advanced 1 ms at a time. Every test is deterministic and instant.
#include "ngarig/sim/sim_drive.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <map>
#include <random>
#include <sstream>

#include "ngarig/firmware_iface/error.h"
#include "ngarig/firmware_iface/virtual_bus.h"
#include "ngarig/test/support.h"
#include "ngarig/test/virtual_bus_checks.h"

namespace ngarig::sim {
namespace {

using fw::VirtualBus;

using namespace std::chrono_literals;
using fw::CanFrame;
using Bytes = std::vector<uint8_t>;

const test::PostTestCheck kNoLeakedBuses("virtual CAN buses", test::VirtualBusesStillOpen);

std::string UniqueChannel() {
  static int n = 0;
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  return std::string("sdt-") + (info ? info->name() : "x") + "-" + std::to_string(++n);
}

Bytes Data(const CanFrame& f) { return Bytes(f.data.begin(), f.data.begin() + f.dlc); }
uint16_t Le16(const CanFrame& f, int at) { return static_cast<uint16_t>(f.data[at] | (f.data[at + 1] << 8)); }
uint32_t Le32(const CanFrame& f, int at) {
  return f.data[at] | (f.data[at + 1] << 8) | (f.data[at + 2] << 16) | (static_cast<uint32_t>(f.data[at + 3]) << 24);
}

// Expected duration of a trapezoid / triangle from rest to rest.
double ProfileSeconds(double d, double v, double a, double dec) {
  const double da = v * v / (2 * a), dd = v * v / (2 * dec);
  if (da + dd >= d) {
    const double vp = std::sqrt(d / (1 / (2 * a) + 1 / (2 * dec)));
    return vp / a + vp / dec;
  }
  return v / a + v / dec + (d - da - dd) / v;
}

struct Rx {
  CanFrame f;
  int64_t t_us;  // sim time the master saw it
};

// The drive and a raw-frame master on one virtual channel.
class Rig {
 public:
  explicit Rig(SimDriveOptions o = {}) : name_(UniqueChannel()), drive_bus_(name_), master_(name_) {
    node = o.node_id;
    drive = std::make_unique<SimDrive>(drive_bus_, clock, o);
    drive->PowerOn();
    Drain();
  }

  int64_t NowUs() const { return clock.Now().count() / 1000; }
  int64_t NowMs() const { return clock.Now().count() / 1'000'000; }
  void Step(std::chrono::microseconds d = 1ms) {
    clock.Advance(d);
    drive->Poll();
    Drain();
  }
  void Run(std::chrono::milliseconds total) {
    for (int64_t i = 0; i < total.count(); ++i) Step();
  }
  // Steps until pred() or the limit; returns whether pred() became true.
  template <class P>
  bool RunUntil(P pred, std::chrono::milliseconds limit = 5000ms) {
    for (int64_t i = 0; i < limit.count(); ++i) {
      if (pred()) return true;
      Step();
    }
    return pred();
  }
  void Drain() {
    while (auto f = master_.Receive(0ns)) log.push_back({*f, NowUs()});
  }
  void Send(uint32_t id, const Bytes& data) {
    master_.Send(CanFrame::Make(id, data));
    drive->Poll();  // the drive sees it at once (same clock time)
    Drain();
  }
  std::vector<Rx> Frames(uint32_t id, size_t from = 0) const {
    std::vector<Rx> out;
    for (size_t i = from; i < log.size(); ++i)
      if (log[i].f.id == id) out.push_back(log[i]);
    return out;
  }
  size_t Mark() const { return log.size(); }

  // ---- SDO (scripted client)
  CanFrame SdoRaw(const Bytes& req, std::chrono::milliseconds limit = 200ms) {
    const size_t mark = Mark();
    Send(0x600u + node, req);
    for (int64_t i = 0;; ++i) {
      auto r = Frames(0x580u + node, mark);
      if (!r.empty()) return r.front().f;
      if (i >= limit.count()) break;
      Step();
    }
    ADD_FAILURE() << "no SDO response";
    return CanFrame{};
  }
  // Expedited download; returns the abort code or 0.
  uint32_t Write(uint16_t index, uint8_t sub, uint32_t value, int size) {
    const uint8_t cmd = static_cast<uint8_t>(0x23 | ((4 - size) << 2));
    const CanFrame r = SdoRaw({cmd, static_cast<uint8_t>(index), static_cast<uint8_t>(index >> 8), sub,
                               static_cast<uint8_t>(value), static_cast<uint8_t>(value >> 8),
                               static_cast<uint8_t>(value >> 16), static_cast<uint8_t>(value >> 24)});
    if (r.data[0] == 0x80) return Le32(r, 4);
    EXPECT_EQ(r.data[0], 0x60);
    EXPECT_EQ(Le16(r, 1), index);
    EXPECT_EQ(r.data[3], sub);
    return 0;
  }
  struct Upload {
    uint32_t abort = 0;
    uint32_t value = 0;
    int size = 0;
  };
  Upload Read(uint16_t index, uint8_t sub) {
    const CanFrame r = SdoRaw({0x40, static_cast<uint8_t>(index), static_cast<uint8_t>(index >> 8), sub, 0, 0, 0, 0});
    Upload u;
    if (r.data[0] == 0x80) {
      u.abort = Le32(r, 4);
      return u;
    }
    EXPECT_EQ(r.data[0] & 0xE3, 0x43) << "expected an expedited upload response with size";
    u.size = 4 - ((r.data[0] >> 2) & 3);
    u.value = Le32(r, 4);
    if (u.size < 4) u.value &= (1u << (8 * u.size)) - 1;
    return u;
  }
  uint32_t ReadValue(uint16_t index, uint8_t sub = 0) {
    Upload u = Read(index, sub);
    EXPECT_EQ(u.abort, 0u) << std::hex << index << ":" << int(sub);
    return u.value;
  }

  // ---- NMT, PDOs
  void Nmt(uint8_t cs, uint8_t target) { Send(0x000, {cs, target}); }
  void Nmt(uint8_t cs) { Nmt(cs, node); }
  void Rpdo(uint16_t cw, int32_t target) {
    const uint32_t t = static_cast<uint32_t>(target);
    Send(0x200u + node, {static_cast<uint8_t>(cw), static_cast<uint8_t>(cw >> 8), static_cast<uint8_t>(t),
                         static_cast<uint8_t>(t >> 8), static_cast<uint8_t>(t >> 16), static_cast<uint8_t>(t >> 24)});
  }
  std::optional<uint16_t> LastTpdoStatus() const {
    auto t = Frames(0x180u + node);
    if (t.empty()) return std::nullopt;
    return Le16(t.back().f, 0);
  }
  // NMT start, profile position mode, Shutdown / Switch on / Enable operation.
  void EnablePp() {
    Nmt(0x01);
    ASSERT_EQ(Write(0x6060, 0, 1, 1), 0u);
    Rpdo(0x06, 0);
    Rpdo(0x07, 0);
    Rpdo(0x0F, 0);
    ASSERT_EQ(drive->Statusword(), 0x0737);
  }
  // The set-point handshake: target with bit 4 low, raise bit 4, wait for bit 12, lower bit 4.
  void MoveTo(int32_t target, uint16_t extra = 0) {
    Rpdo(static_cast<uint16_t>(0x0F | extra), target);
    Rpdo(static_cast<uint16_t>(0x1F | extra), target);
    ASSERT_TRUE(RunUntil([&] { return (drive->Statusword() & 0x1000) != 0; }, 10ms)) << "no set-point acknowledge";
    Rpdo(static_cast<uint16_t>(0x0F | extra), target);
  }
  bool TargetReached() const { return (drive->Statusword() & 0x0400) != 0; }

  fw::ManualClock clock;
  uint8_t node = 1;
  std::unique_ptr<SimDrive> drive;
  std::vector<Rx> log;

 private:
  std::string name_;
  VirtualBus drive_bus_, master_;
};

// =============================================================================== boot, NMT

TEST(SimDriveNmt, BootUpThenHeartbeatEveryPeriod) {
  Rig rig;
  auto hb = rig.Frames(0x701);
  ASSERT_EQ(hb.size(), 1u);
  EXPECT_EQ(Data(hb[0].f), Bytes{0x00}) << "boot-up message";
  EXPECT_EQ(hb[0].t_us, 0);
  rig.Run(350ms);
  hb = rig.Frames(0x701);
  ASSERT_EQ(hb.size(), 4u);
  for (int i = 1; i <= 3; ++i) {
    EXPECT_EQ(hb[i].t_us, i * 100'000) << "heartbeat " << i;
    EXPECT_EQ(Data(hb[i].f), Bytes{0x7F}) << "pre-operational";
  }
  EXPECT_EQ(rig.drive->Nmt(), SimNmtState::kPreOperational);
}

TEST(SimDriveNmt, HeartbeatPeriodIsObject1017AndZeroTurnsItOff) {
  Rig rig;
  EXPECT_EQ(rig.ReadValue(0x1017), 100u);
  const int64_t t0 = rig.NowUs();  // the write takes effect when the request is seen
  ASSERT_EQ(rig.Write(0x1017, 0, 30, 2), 0u);
  const size_t mark = rig.Mark();
  rig.Run(95ms);
  auto hb = rig.Frames(0x701, mark);
  ASSERT_EQ(hb.size(), 3u);
  for (size_t i = 0; i < hb.size(); ++i) EXPECT_EQ(hb[i].t_us - t0, 30'000 * static_cast<int64_t>(i + 1));
  ASSERT_EQ(rig.Write(0x1017, 0, 0, 2), 0u);
  const size_t mark2 = rig.Mark();
  rig.Run(500ms);
  EXPECT_TRUE(rig.Frames(0x701, mark2).empty());
}

TEST(SimDriveNmt, BootTimeDelaysTheBootUpMessage) {
  SimDriveOptions o;
  o.boot_time = 250ms;
  Rig rig(o);
  EXPECT_TRUE(rig.Frames(0x701).empty());
  EXPECT_EQ(rig.drive->Nmt(), SimNmtState::kBooting);
  rig.Send(0x601, {0x40, 0x00, 0x10, 0, 0, 0, 0, 0});  // ignored while booting
  rig.Run(249ms);
  EXPECT_TRUE(rig.Frames(0x701).empty());
  EXPECT_TRUE(rig.Frames(0x581).empty());
  rig.Run(1ms);
  auto hb = rig.Frames(0x701);
  ASSERT_EQ(hb.size(), 1u);
  EXPECT_EQ(hb[0].t_us, 250'000);
  EXPECT_EQ(Data(hb[0].f), Bytes{0x00});
}

TEST(SimDriveNmt, StartStopPreOperationalStatesInTheHeartbeat) {
  Rig rig;
  rig.Nmt(0x01);
  EXPECT_EQ(rig.drive->Nmt(), SimNmtState::kOperational);
  rig.Run(100ms);
  EXPECT_EQ(Data(rig.Frames(0x701).back().f), Bytes{0x05});
  rig.Nmt(0x02);
  EXPECT_EQ(rig.drive->Nmt(), SimNmtState::kStopped);
  rig.Run(100ms);
  EXPECT_EQ(Data(rig.Frames(0x701).back().f), Bytes{0x04});
  // Stopped: no SDO answers, no PDOs.
  const size_t mark = rig.Mark();
  rig.Send(0x601, {0x40, 0x00, 0x10, 0, 0, 0, 0, 0});
  rig.Run(50ms);
  EXPECT_TRUE(rig.Frames(0x581, mark).empty());
  EXPECT_TRUE(rig.Frames(0x181, mark).empty());
  rig.Nmt(0x80);
  EXPECT_EQ(rig.drive->Nmt(), SimNmtState::kPreOperational);
  rig.Run(100ms);
  EXPECT_EQ(Data(rig.Frames(0x701).back().f), Bytes{0x7F});
  EXPECT_EQ(rig.ReadValue(0x1000), 0x00020192u);
}

TEST(SimDriveNmt, BroadcastAddressesEveryNodeOtherNodesAndBadFramesAreIgnored) {
  Rig rig;
  rig.Nmt(0x01, 2);  // another node
  EXPECT_EQ(rig.drive->Nmt(), SimNmtState::kPreOperational);
  rig.Send(0x000, {0x01});  // DLC 1: not an NMT command
  EXPECT_EQ(rig.drive->Nmt(), SimNmtState::kPreOperational);
  rig.Nmt(0x01, 0);  // all nodes
  EXPECT_EQ(rig.drive->Nmt(), SimNmtState::kOperational);
}

TEST(SimDriveNmt, ResetCommunicationRestoresCommunicationObjectsOnly) {
  Rig rig;
  ASSERT_EQ(rig.Write(0x1017, 0, 250, 2), 0u);
  ASSERT_EQ(rig.Write(0x607A, 0, 1234, 4), 0u);
  rig.Send(0x201, {0x06, 0x00, 0, 0, 0, 0});  // pre-operational: RPDO ignored
  EXPECT_EQ(rig.drive->Statusword(), 0x0740);
  ASSERT_EQ(rig.Write(0x6040, 0, 0x06, 2), 0u);  // by SDO it works
  EXPECT_EQ(rig.drive->Statusword(), 0x0721);
  const size_t mark = rig.Mark();
  rig.Nmt(0x82);
  auto boot = rig.Frames(0x701, mark);
  ASSERT_EQ(boot.size(), 1u);
  EXPECT_EQ(Data(boot[0].f), Bytes{0x00});
  EXPECT_EQ(rig.ReadValue(0x1017), 100u);
  EXPECT_EQ(rig.ReadValue(0x607A), 1234u) << "application objects survive a communication reset";
  EXPECT_EQ(rig.drive->Statusword(), 0x0721) << "the CiA 402 state survives a communication reset";
}

TEST(SimDriveNmt, ResetNodeRebootsTheApplication) {
  Rig rig;
  ASSERT_EQ(rig.Write(0x607A, 0, 1234, 4), 0u);
  ASSERT_EQ(rig.Write(0x6040, 0, 0x06, 2), 0u);
  const size_t mark = rig.Mark();
  rig.Nmt(0x81);
  ASSERT_EQ(rig.Frames(0x701, mark).size(), 1u);
  EXPECT_EQ(rig.ReadValue(0x607A), 0u);
  EXPECT_EQ(rig.drive->Statusword(), 0x0740);
  EXPECT_EQ(rig.drive->Snapshot().boot_count, 2u);
}

// =============================================================================== SDO

TEST(SimDriveSdo, ExpeditedUploadOfDeviceTypeAndStatusword) {
  Rig rig;
  CanFrame r = rig.SdoRaw({0x40, 0x00, 0x10, 0x00, 0, 0, 0, 0});
  EXPECT_EQ(Data(r), (Bytes{0x43, 0x00, 0x10, 0x00, 0x92, 0x01, 0x02, 0x00}));
  EXPECT_EQ(rig.ReadValue(0x1000) & 0xFFFF, 402u);
  r = rig.SdoRaw({0x40, 0x41, 0x60, 0x00, 0, 0, 0, 0});
  EXPECT_EQ(Data(r), (Bytes{0x4B, 0x41, 0x60, 0x00, 0x40, 0x07, 0x00, 0x00}));
  auto id = rig.Read(0x1018, 0);
  EXPECT_EQ(id.size, 1);
  EXPECT_EQ(id.value, 4u);
  for (uint8_t s = 1; s <= 4; ++s) EXPECT_EQ(rig.Read(0x1018, s).size, 4);
  EXPECT_EQ(rig.ReadValue(0x1018, 2), 0x402u);
}

TEST(SimDriveSdo, ResponseLatencyIsOneMillisecondByDefault) {
  Rig rig;
  const size_t mark = rig.Mark();
  const int64_t t0 = rig.NowUs();
  rig.Send(0x601, {0x40, 0x00, 0x10, 0x00, 0, 0, 0, 0});
  EXPECT_TRUE(rig.Frames(0x581, mark).empty()) << "not before the latency";
  rig.Step();
  auto r = rig.Frames(0x581, mark);
  ASSERT_EQ(r.size(), 1u);
  EXPECT_EQ(r[0].t_us - t0, 1000);
}

TEST(SimDriveSdo, SegmentedUploadOfTheDeviceName) {
  Rig rig;
  CanFrame r = rig.SdoRaw({0x40, 0x08, 0x10, 0x00, 0, 0, 0, 0});
  ASSERT_EQ(r.data[0], 0x41) << "segmented, size indicated";
  EXPECT_EQ(Le32(r, 4), 16u);
  std::string name;
  bool toggle = false;
  for (int seg = 0; seg < 10; ++seg) {
    r = rig.SdoRaw({static_cast<uint8_t>(0x60 | (toggle ? 0x10 : 0)), 0, 0, 0, 0, 0, 0, 0});
    ASSERT_EQ(r.data[0] >> 5, 0) << "upload segment response";
    EXPECT_EQ((r.data[0] & 0x10) != 0, toggle);
    const int n = 7 - ((r.data[0] >> 1) & 7);
    name.append(reinterpret_cast<const char*>(&r.data[1]), static_cast<size_t>(n));
    if (r.data[0] & 1) break;
    toggle = !toggle;
  }
  EXPECT_EQ(name, "ngarig sim drive");
  EXPECT_EQ(r.data[0], 0x0B) << "third segment: toggle 0, 5 unused bytes, last";
}

TEST(SimDriveSdo, SegmentedUploadToggleErrorAborts) {
  Rig rig;
  ASSERT_EQ(rig.SdoRaw({0x40, 0x08, 0x10, 0x00, 0, 0, 0, 0}).data[0], 0x41);
  const CanFrame r = rig.SdoRaw({0x70, 0, 0, 0, 0, 0, 0, 0});  // toggle 1 first: wrong
  ASSERT_EQ(r.data[0], 0x80);
  EXPECT_EQ(Le16(r, 1), 0x1008);
  EXPECT_EQ(Le32(r, 4), 0x05030000u);
}

TEST(SimDriveSdo, ExpeditedAndSegmentedDownloadAreReadBack) {
  Rig rig;
  ASSERT_EQ(rig.Write(0x607A, 0, static_cast<uint32_t>(-5000), 4), 0u);
  EXPECT_EQ(static_cast<int32_t>(rig.ReadValue(0x607A)), -5000);
  // Segmented download of 0x6081 (4 bytes): initiate with size, one last segment.
  CanFrame r = rig.SdoRaw({0x21, 0x81, 0x60, 0x00, 4, 0, 0, 0});
  ASSERT_EQ(r.data[0], 0x60);
  r = rig.SdoRaw({static_cast<uint8_t>(0x00 | (3 << 1) | 1), 0x10, 0x27, 0x00, 0x00, 0, 0, 0});  // 10000
  EXPECT_EQ(r.data[0], 0x20) << "download segment response, toggle 0";
  EXPECT_EQ(rig.ReadValue(0x6081), 10000u);
  // Two segments (size not indicated): 0x607A = 0x11223344 split 3 + 1 bytes.
  ASSERT_EQ(rig.SdoRaw({0x20, 0x7A, 0x60, 0x00, 0, 0, 0, 0}).data[0], 0x60);
  r = rig.SdoRaw({static_cast<uint8_t>(4 << 1), 0x44, 0x33, 0x22, 0, 0, 0, 0});
  EXPECT_EQ(r.data[0], 0x20);
  r = rig.SdoRaw({static_cast<uint8_t>(0x10 | (6 << 1) | 1), 0x11, 0, 0, 0, 0, 0, 0});
  EXPECT_EQ(r.data[0], 0x30) << "toggle 1";
  EXPECT_EQ(rig.ReadValue(0x607A), 0x11223344u);
}

TEST(SimDriveSdo, SegmentedDownloadToggleErrorAborts) {
  Rig rig;
  ASSERT_EQ(rig.SdoRaw({0x21, 0x7A, 0x60, 0x00, 4, 0, 0, 0}).data[0], 0x60);
  const CanFrame r = rig.SdoRaw({static_cast<uint8_t>(0x10 | (3 << 1) | 1), 1, 2, 3, 4, 0, 0, 0});
  ASSERT_EQ(r.data[0], 0x80);
  EXPECT_EQ(Le32(r, 4), 0x05030000u);
  EXPECT_EQ(rig.ReadValue(0x607A), 0u) << "nothing written";
}

struct AbortCase {
  const char* what;
  Bytes request;
  uint32_t code;
};

TEST(SimDriveSdo, EveryAbortCode) {
  const AbortCase cases[] = {
      {"unknown object", {0x40, 0x34, 0x12, 0x00, 0, 0, 0, 0}, 0x06020000},
      {"unknown subindex", {0x40, 0x18, 0x10, 0x09, 0, 0, 0, 0}, 0x06090011},
      {"TPDO comm sub 4 (reserved)", {0x40, 0x00, 0x18, 0x04, 0, 0, 0, 0}, 0x06090011},
      {"write to read-only 0x6041", {0x2B, 0x41, 0x60, 0x00, 0x06, 0, 0, 0}, 0x06010002},
      {"write to const 0x1000", {0x23, 0x00, 0x10, 0x00, 0, 0, 0, 0}, 0x06010002},
      {"segmented write to the device name", {0x21, 0x08, 0x10, 0x00, 3, 0, 0, 0}, 0x06010002},
      {"read of write-only 0x2000", {0x40, 0x00, 0x20, 0x00, 0, 0, 0, 0}, 0x06010001},
      {"4 bytes to the 2-byte controlword", {0x23, 0x40, 0x60, 0x00, 0x06, 0, 0, 0}, 0x06070012},
      {"1 byte to the 4-byte target", {0x2F, 0x7A, 0x60, 0x00, 0x01, 0, 0, 0}, 0x06070013},
      {"segmented initiate, size 8 for a 4-byte object", {0x21, 0x7A, 0x60, 0x00, 8, 0, 0, 0}, 0x06070012},
      {"segmented initiate, size 2 for a 4-byte object", {0x21, 0x7A, 0x60, 0x00, 2, 0, 0, 0}, 0x06070013},
      {"homing method 1 (unsupported)", {0x2F, 0x98, 0x60, 0x00, 0x01, 0, 0, 0}, 0x06090030},
      {"mode of operation 3 (profile velocity, unsupported)", {0x2F, 0x60, 0x60, 0x00, 0x03, 0, 0, 0}, 0x06090030},
      {"0x1003 sub 0 written with 1", {0x2F, 0x03, 0x10, 0x00, 0x01, 0, 0, 0}, 0x06090030},
      {"max profile velocity above the drive's maximum", {0x23, 0x7F, 0x60, 0x00, 0x00, 0x00, 0x10, 0x00}, 0x06090031},
      {"profile velocity 0", {0x23, 0x81, 0x60, 0x00, 0, 0, 0, 0}, 0x06090032},
      {"0x2000 written with 0", {0x2B, 0x00, 0x20, 0x00, 0, 0, 0, 0}, 0x06090032},
      {"block download (ccs 6)", {0xC6, 0x7A, 0x60, 0x00, 4, 0, 0, 0}, 0x05040001},
      {"block upload (ccs 5)", {0xA0, 0x00, 0x10, 0x00, 0, 0, 0, 0}, 0x05040001},
      {"ccs 7", {0xE0, 0x00, 0x10, 0x00, 0, 0, 0, 0}, 0x05040001},
      {"upload segment without a transfer", {0x60, 0, 0, 0, 0, 0, 0, 0}, 0x05040001},
      {"download segment without a transfer", {0x01, 0, 0, 0, 0, 0, 0, 0}, 0x05040001},
      {"0x1003 sub 1 with an empty history", {0x40, 0x03, 0x10, 0x01, 0, 0, 0, 0}, 0x08000024},
      {"PDO mapping while the PDO exists", {0x2F, 0x00, 0x1A, 0x00, 0x01, 0, 0, 0}, 0x08000022},
      {"TPDO inhibit time while the PDO exists", {0x2B, 0x00, 0x18, 0x03, 0x0A, 0, 0, 0}, 0x08000022},
      {"TPDO COB-ID changed while the PDO exists", {0x23, 0x00, 0x18, 0x01, 0x82, 0x01, 0, 0}, 0x06090030},
      {"TPDO synchronous transmission type", {0x2F, 0x00, 0x18, 0x02, 0x01, 0, 0, 0}, 0x06090030},
  };
  for (const AbortCase& c : cases) {
    Rig rig;
    const CanFrame r = rig.SdoRaw(c.request);
    ASSERT_EQ(r.data[0], 0x80) << c.what;
    EXPECT_EQ(Le32(r, 4), c.code) << c.what << ": got 0x" << std::hex << Le32(r, 4);
    if (c.request[0] >> 5 != 0 && c.request[0] >> 5 != 3) {
      EXPECT_EQ(r.data[1], c.request[1]) << c.what << ": the abort names the object";
      EXPECT_EQ(r.data[2], c.request[2]) << c.what;
      EXPECT_EQ(r.data[3], c.request[3]) << c.what;
    }
  }
}

TEST(SimDriveSdo, SegmentedDownloadLongerThanIndicatedAborts) {
  Rig rig;
  ASSERT_EQ(rig.SdoRaw({0x21, 0x7A, 0x60, 0x00, 4, 0, 0, 0}).data[0], 0x60);
  const CanFrame r = rig.SdoRaw({0x00, 1, 2, 3, 4, 5, 6, 7});  // 7 bytes, not last
  ASSERT_EQ(r.data[0], 0x80);
  EXPECT_EQ(Le32(r, 4), 0x06070010u);
}

TEST(SimDriveSdo, AbandonedSegmentedTransferTimesOut) {
  Rig rig;
  ASSERT_EQ(rig.SdoRaw({0x40, 0x08, 0x10, 0x00, 0, 0, 0, 0}).data[0], 0x41);
  const size_t mark = rig.Mark();
  const int64_t t0 = rig.NowUs();
  rig.Run(1100ms);
  auto r = rig.Frames(0x581, mark);
  ASSERT_EQ(r.size(), 1u);
  EXPECT_EQ(r[0].f.data[0], 0x80);
  EXPECT_EQ(Le32(r[0].f, 4), 0x05040000u);
  EXPECT_NEAR(static_cast<double>(r[0].t_us - t0), 999'000.0, 1000.0);  // 1 s after the last request
}

TEST(SimDriveSdo, ClientAbortEndsTheTransferWithoutAnswer) {
  Rig rig;
  ASSERT_EQ(rig.SdoRaw({0x40, 0x08, 0x10, 0x00, 0, 0, 0, 0}).data[0], 0x41);
  const size_t mark = rig.Mark();
  rig.Send(0x601, {0x80, 0x08, 0x10, 0x00, 0x00, 0x00, 0x04, 0x05});
  rig.Run(20ms);
  EXPECT_TRUE(rig.Frames(0x581, mark).empty());
  const CanFrame r = rig.SdoRaw({0x60, 0, 0, 0, 0, 0, 0, 0});
  EXPECT_EQ(Le32(r, 4), 0x05040001u) << "no transfer any more";
}

TEST(SimDriveSdo, FramesWithoutEightBytesAreIgnored) {
  Rig rig;
  const size_t mark = rig.Mark();
  rig.Send(0x601, {0x40, 0x00, 0x10, 0x00});
  rig.Run(20ms);
  EXPECT_TRUE(rig.Frames(0x581, mark).empty());
}

// =============================================================================== PDOs

TEST(SimDrivePdo, RemapFollowsTheCia301Procedure) {
  Rig rig;
  // Mapping cannot change while the PDO exists, whatever the order.
  EXPECT_EQ(rig.Write(0x1A00, 0, 0, 1), 0x08000022u);
  EXPECT_EQ(rig.Write(0x1A00, 1, 0x60610008, 4), 0x08000022u);
  // 1. destroy the PDO (COB-ID bit 31), keeping the id.
  ASSERT_EQ(rig.Write(0x1800, 1, 0x80000181, 4), 0u);
  // Entries only with sub 0 = 0.
  EXPECT_EQ(rig.Write(0x1A00, 1, 0x60610008, 4), 0x06010000u);
  // 2. disable the mapping.
  ASSERT_EQ(rig.Write(0x1A00, 0, 0, 1), 0u);
  // 3. entries: wrong ones are refused.
  EXPECT_EQ(rig.Write(0x1A00, 1, 0x10000020, 4), 0x06040041u) << "0x1000 is not mappable";
  EXPECT_EQ(rig.Write(0x1A00, 1, 0x60400010, 4), 0x06040041u) << "the controlword is not a TPDO object";
  EXPECT_EQ(rig.Write(0x1A00, 1, 0x60410020, 4), 0x06040041u) << "statusword is 16 bits, not 32";
  EXPECT_EQ(rig.Write(0x1A00, 1, 0x12340010, 4), 0x06020000u) << "no such object";
  EXPECT_EQ(rig.Write(0x1A00, 1, 0x60410110, 4), 0x06090011u) << "no such subindex";
  ASSERT_EQ(rig.Write(0x1A00, 1, 0x60610008, 4), 0u);  // modes display, 8 bits
  ASSERT_EQ(rig.Write(0x1A00, 2, 0x60640020, 4), 0u);  // position, 32
  ASSERT_EQ(rig.Write(0x1A00, 3, 0x60410010, 4), 0u);  // statusword, 16
  ASSERT_EQ(rig.Write(0x1A00, 4, 0x606C0020, 4), 0u);  // velocity, 32: 88 bits with the others
  EXPECT_EQ(rig.Write(0x1A00, 0, 4, 1), 0x06040042u) << "more than 64 bits";
  EXPECT_EQ(rig.Write(0x1A00, 0, 9, 1), 0x06090031u) << "at most 8 entries";
  // 4. enable the mapping, 5. create the PDO.
  ASSERT_EQ(rig.Write(0x1A00, 0, 3, 1), 0u);
  EXPECT_EQ(rig.Write(0x1800, 1, 0x00000601, 4), 0x06090030u) << "restricted id (SDO)";
  EXPECT_EQ(rig.Write(0x1800, 1, 0x20000181, 4), 0x06090030u) << "29-bit ids are not supported";
  ASSERT_EQ(rig.Write(0x1800, 1, 0x00000181, 4), 0u);
  EXPECT_EQ(rig.Write(0x1800, 1, 0x00000281, 4), 0x06090030u) << "id change while the PDO exists";
  ASSERT_EQ(rig.Write(0x6060, 0, 1, 1), 0u);
  const size_t mark = rig.Mark();
  rig.Nmt(0x01);
  auto t = rig.Frames(0x181, mark);
  ASSERT_EQ(t.size(), 1u) << "sent on entering operational";
  EXPECT_EQ(Data(t[0].f), (Bytes{0x01, 0, 0, 0, 0, 0x40, 0x07}));
}

TEST(SimDrivePdo, RpdoRemapAndLengthError) {
  Rig rig;
  ASSERT_EQ(rig.Write(0x1400, 1, 0x80000201, 4), 0u);
  ASSERT_EQ(rig.Write(0x1600, 0, 0, 1), 0u);
  EXPECT_EQ(rig.Write(0x1600, 1, 0x60410010, 4), 0x06040041u) << "statusword is not an RPDO object";
  ASSERT_EQ(rig.Write(0x1600, 1, 0x60400010, 4), 0u);
  ASSERT_EQ(rig.Write(0x1600, 2, 0x60600008, 4), 0u);
  ASSERT_EQ(rig.Write(0x1600, 0, 2, 1), 0u);
  ASSERT_EQ(rig.Write(0x1400, 1, 0x00000201, 4), 0u);
  rig.Nmt(0x01);
  rig.Send(0x201, {0x06, 0x00, 0x01});  // controlword Shutdown + mode 1
  EXPECT_EQ(rig.drive->Statusword(), 0x0721);
  EXPECT_EQ(rig.drive->ModeDisplay(), 1);
  // Too short for the mapping: not processed, EMCY 0x8210, warning bit 7.
  const size_t mark = rig.Mark();
  rig.Send(0x201, {0x07, 0x00});
  EXPECT_EQ(rig.drive->State(), Cia402State::kReadyToSwitchOn);
  auto e = rig.Frames(0x081, mark);
  ASSERT_EQ(e.size(), 1u);
  EXPECT_EQ(Le16(e[0].f, 0), 0x8210);
  EXPECT_EQ(e[0].f.data[2], 0x11) << "error register: generic + communication";
  EXPECT_EQ(rig.drive->Statusword() & 0x0080, 0x0080);
  // The next good RPDO clears the warning (EMCY 0000).
  rig.Send(0x201, {0x07, 0x00, 0x01});
  EXPECT_EQ(rig.drive->Statusword(), 0x0723);
  e = rig.Frames(0x081, mark);
  ASSERT_EQ(e.size(), 2u);
  EXPECT_EQ(Le16(e[1].f, 0), 0x0000);
}

TEST(SimDrivePdo, TpdoOnStatuswordChangeByEventTimerAndOnlyWhenOperational) {
  Rig rig;
  rig.Run(50ms);
  EXPECT_TRUE(rig.Frames(0x181).empty()) << "no PDOs in pre-operational";
  rig.Send(0x201, {0x06, 0, 0, 0, 0, 0});
  EXPECT_EQ(rig.drive->Statusword(), 0x0740) << "no RPDOs in pre-operational";
  const int64_t t0 = rig.NowUs();
  rig.Nmt(0x01);
  rig.Run(35ms);
  auto t = rig.Frames(0x181);
  ASSERT_EQ(t.size(), 4u);  // at 0 (entering operational), 10, 20, 30 ms (event timer)
  for (size_t i = 0; i < t.size(); ++i) {
    EXPECT_EQ(t[i].t_us - t0, 10'000 * static_cast<int64_t>(i));
    EXPECT_EQ(Data(t[i].f), (Bytes{0x40, 0x07, 0, 0, 0, 0}));
  }
  // A change is sent at once and restarts the event timer.
  const size_t mark = rig.Mark();
  rig.Rpdo(0x06, 0);
  t = rig.Frames(0x181, mark);
  ASSERT_EQ(t.size(), 1u);
  EXPECT_EQ(Le16(t[0].f, 0), 0x0721);
  const int64_t tc = t[0].t_us;
  rig.Run(10ms);
  t = rig.Frames(0x181, mark);
  ASSERT_EQ(t.size(), 2u);
  EXPECT_EQ(t[1].t_us - tc, 10'000);
}

TEST(SimDrivePdo, InhibitTimeSpacesEventDrivenTpdos) {
  Rig rig;
  ASSERT_EQ(rig.Write(0x1800, 1, 0x80000181, 4), 0u);
  ASSERT_EQ(rig.Write(0x1800, 3, 50, 2), 0u);  // 5 ms
  ASSERT_EQ(rig.Write(0x1800, 5, 0, 2), 0u);   // no event timer
  ASSERT_EQ(rig.Write(0x1800, 1, 0x00000181, 4), 0u);
  rig.Nmt(0x01);
  const size_t mark = rig.Mark();
  const int64_t t0 = rig.NowUs();
  rig.Step();
  rig.Rpdo(0x06, 0);  // change at 1 ms: inhibited until 5 ms
  rig.Step();
  rig.Rpdo(0x07, 0);  // another change at 2 ms
  rig.Run(10ms);
  auto t = rig.Frames(0x181, mark);
  ASSERT_EQ(t.size(), 1u);
  EXPECT_EQ(t[0].t_us - t0, 5'000);
  EXPECT_EQ(Le16(t[0].f, 0), 0x0723) << "the value when the inhibit time is over";
}

// =============================================================================== CiA 402 state machine

// The maxon EPOS trace (tests/data/canopen_cia402_trace_excerpts): node 2, RPDO1 = controlword,
// TPDO1 = statusword. Replayed frame by frame; the drive must answer with the same bytes.
TEST(SimDriveCia402, ReplaysTheMaxonEposEnableTrace) {
  std::ifstream in(test::DataDir() / "canopen_cia402_trace_excerpts" / "machinekit_issue589_maxon_epos_enable.txt");
  ASSERT_TRUE(in) << "trace file missing";
  SimDriveOptions o;
  o.node_id = 2;
  Rig rig(o);
  // CiA 301 remap to the trace's PDOs: RPDO1 = 0x6040, TPDO1 = 0x6041.
  ASSERT_EQ(rig.Write(0x1400, 1, 0x80000202, 4), 0u);
  ASSERT_EQ(rig.Write(0x1600, 0, 0, 1), 0u);
  ASSERT_EQ(rig.Write(0x1600, 0, 1, 1), 0u);
  ASSERT_EQ(rig.Write(0x1400, 1, 0x202, 4), 0u);
  ASSERT_EQ(rig.Write(0x1800, 1, 0x80000182, 4), 0u);
  ASSERT_EQ(rig.Write(0x1A00, 0, 1, 1), 0u);
  ASSERT_EQ(rig.Write(0x1800, 1, 0x182, 4), 0u);
  const size_t mark = rig.Mark();
  rig.Nmt(0x01);
  int tpdos = 0, rpdos = 0, sdos = 0;
  size_t seen = mark;
  std::string line;
  while (std::getline(in, line)) {
    // Table rows: "0x182 | 40 07 | meaning".
    const size_t bar1 = line.find('|'), bar2 = line.find('|', bar1 + 1);
    if (line.rfind("0x", 0) != 0 || bar1 == std::string::npos || bar2 == std::string::npos) continue;
    const uint32_t id = static_cast<uint32_t>(std::stoul(line.substr(0, bar1), nullptr, 16));
    Bytes bytes;
    std::istringstream hex(line.substr(bar1 + 1, bar2 - bar1 - 1));
    std::string b;
    while (hex >> b) bytes.push_back(static_cast<uint8_t>(std::stoul(b, nullptr, 16)));
    if (id == 0x202 || id == 0x602) {
      rig.Send(id, bytes);
      if (id == 0x602) rig.Step();  // SDO latency
      id == 0x202 ? ++rpdos : ++sdos;
    } else {
      // Something the drive sent: the next frame with that id must carry exactly these bytes.
      rig.Drain();
      auto got = rig.Frames(id, seen);
      ASSERT_FALSE(got.empty()) << "no frame " << std::hex << id << " for trace line: " << line;
      EXPECT_EQ(Data(got.front().f), bytes) << line;
      seen = rig.Mark();
      if (id == 0x182) ++tpdos;
    }
  }
  EXPECT_EQ(tpdos, 4);
  EXPECT_EQ(rpdos, 3);
  EXPECT_EQ(sdos, 1);
  EXPECT_EQ(rig.drive->State(), Cia402State::kOperationEnabled);
}

TEST(SimDriveCia402, EnableSequenceStatuswordsMatchMaxonEpos) {
  Rig rig;
  rig.Nmt(0x01);
  EXPECT_EQ(rig.LastTpdoStatus(), 0x0740);
  rig.Rpdo(0x06, 0);
  EXPECT_EQ(rig.LastTpdoStatus(), 0x0721);
  rig.Rpdo(0x07, 0);
  EXPECT_EQ(rig.LastTpdoStatus(), 0x0723);
  rig.Rpdo(0x0F, 0);
  EXPECT_EQ(rig.LastTpdoStatus(), 0x0737);
  EXPECT_EQ(rig.ReadValue(0x6041), 0x0737u);
  EXPECT_EQ(rig.drive->State(), Cia402State::kOperationEnabled);
}

TEST(SimDriveCia402, EveryTransitionOfTheStateMachine) {
  Rig rig;
  rig.Nmt(0x01);
  auto sw = [&] { return rig.drive->Statusword(); };
  rig.Rpdo(0x07, 0);  // Switch on from Switch on disabled: not a transition
  EXPECT_EQ(sw(), 0x0740);
  rig.Rpdo(0x0F, 0);
  EXPECT_EQ(sw(), 0x0740);
  rig.Rpdo(0x06, 0);  // 2
  EXPECT_EQ(sw(), 0x0721);
  rig.Rpdo(0x02, 0);  // 7 (quick stop)
  EXPECT_EQ(sw(), 0x0740);
  rig.Rpdo(0x06, 0);
  rig.Rpdo(0x00, 0);  // 7 (disable voltage)
  EXPECT_EQ(sw(), 0x0740);
  rig.Rpdo(0x06, 0);
  rig.Rpdo(0x0F, 0);  // 3 + 4: Switch on + Enable operation straight from Ready to switch on
  EXPECT_EQ(sw(), 0x0737);
  rig.Rpdo(0x07, 0);  // 5 (disable operation)
  EXPECT_EQ(sw(), 0x0723);
  rig.Rpdo(0x06, 0);  // 6
  EXPECT_EQ(sw(), 0x0721);
  rig.Rpdo(0x07, 0);
  rig.Rpdo(0x00, 0);  // 10 (disable voltage)
  EXPECT_EQ(sw(), 0x0740);
  rig.Rpdo(0x06, 0);
  rig.Rpdo(0x07, 0);
  rig.Rpdo(0x02, 0);  // 10 (quick stop)
  EXPECT_EQ(sw(), 0x0740);
  rig.Rpdo(0x06, 0);
  rig.Rpdo(0x0F, 0);
  rig.Rpdo(0x06, 0);  // 8
  EXPECT_EQ(sw(), 0x0721);
  rig.Rpdo(0x0F, 0);
  rig.Rpdo(0x00, 0);  // 9
  EXPECT_EQ(sw(), 0x0740);
  rig.Rpdo(0x06, 0);
  rig.Rpdo(0x0F, 0);
  rig.Rpdo(0x0B, 0);  // 11: quick stop active (at rest), then Switch on disabled (option code 2)
  EXPECT_EQ(sw(), 0x0717);
  rig.Step();
  EXPECT_EQ(sw(), 0x0740);
  EXPECT_EQ(rig.drive->State(), Cia402State::kSwitchOnDisabled);
}

TEST(SimDriveCia402, QuickStopDuringAMoveRampsDownThenDisables) {
  Rig rig;
  rig.EnablePp();
  rig.MoveTo(51200);
  rig.Run(600ms);  // cruising at 51200 counts/s
  ASSERT_NEAR(rig.drive->VelocityCountsS(), 51200, 50);
  const double p0 = rig.drive->DemandCounts();
  rig.Rpdo(0x0B, 51200);
  EXPECT_EQ(rig.drive->State(), Cia402State::kQuickStopActive);
  EXPECT_EQ(rig.drive->Statusword(), 0x0317) << "quick stop active, moving (bit 10 clear)";
  ASSERT_TRUE(rig.RunUntil([&] { return rig.drive->State() == Cia402State::kSwitchOnDisabled; }, 200ms));
  // 51200^2 / (2 * 819200) = 1600 counts of braking with the quick stop deceleration 0x6085.
  EXPECT_NEAR(rig.drive->PositionCounts() - p0, 1600, 30);
  EXPECT_EQ(rig.drive->Statusword(), 0x0740);
}

TEST(SimDriveCia402, FaultResetOnlyOnTheRisingEdgeOfBit7) {
  Rig rig;
  rig.Nmt(0x01);
  size_t mark = rig.Mark();
  ASSERT_EQ(rig.Write(0x2000, 0, 0xFF01, 2), 0u);  // raise a manufacturer fault
  EXPECT_EQ(rig.drive->State(), Cia402State::kFault);
  EXPECT_EQ(rig.drive->Statusword(), 0x0708);
  auto e = rig.Frames(0x081, mark);
  ASSERT_EQ(e.size(), 1u);
  EXPECT_EQ(Data(e[0].f), (Bytes{0x01, 0xFF, 0x81, 0, 0, 0, 0, 0}));
  EXPECT_EQ(rig.ReadValue(0x1001), 0x81u);
  rig.Rpdo(0x06, 0);  // no command leaves Fault but the reset
  rig.Rpdo(0x0F, 0);
  EXPECT_EQ(rig.drive->State(), Cia402State::kFault);
  mark = rig.Mark();
  rig.Rpdo(0x80, 0);  // rising edge
  EXPECT_EQ(rig.drive->Statusword(), 0x0740);
  e = rig.Frames(0x081, mark);
  ASSERT_EQ(e.size(), 1u);
  EXPECT_EQ(Data(e[0].f), (Bytes{0, 0, 0, 0, 0, 0, 0, 0})) << "EMCY error reset";
  EXPECT_EQ(rig.ReadValue(0x1001), 0u);
  // Bit 7 held high: a new fault is not reset by a level.
  rig.Rpdo(0x80, 0);
  ASSERT_EQ(rig.Write(0x2000, 0, 0xFF02, 2), 0u);
  EXPECT_EQ(rig.drive->State(), Cia402State::kFault);
  rig.Rpdo(0x80, 0);
  rig.Rpdo(0x86, 0);
  EXPECT_EQ(rig.drive->State(), Cia402State::kFault) << "bit 7 never went low";
  rig.Rpdo(0x00, 0);
  EXPECT_EQ(rig.drive->State(), Cia402State::kFault);
  rig.Rpdo(0x80, 0);
  EXPECT_EQ(rig.drive->State(), Cia402State::kSwitchOnDisabled);
  // The history (0x1003) holds both, newest first; writing 0 clears it.
  EXPECT_EQ(rig.ReadValue(0x1003, 0), 2u);
  EXPECT_EQ(rig.ReadValue(0x1003, 1), 0xFF02u);
  EXPECT_EQ(rig.ReadValue(0x1003, 2), 0xFF01u);
  EXPECT_EQ(rig.Read(0x1003, 3).abort, 0x08000024u);
  ASSERT_EQ(rig.Write(0x1003, 0, 0, 1), 0u);
  EXPECT_EQ(rig.ReadValue(0x1003, 0), 0u);
}

// =============================================================================== profile position

TEST(SimDriveProfilePosition, SetPointHandshakeAndTargetReached) {
  Rig rig;
  rig.EnablePp();
  EXPECT_EQ(rig.ReadValue(0x6061), 1u) << "modes display";
  rig.Rpdo(0x0F, 10240);  // new target, bit 4 low: nothing yet
  rig.Run(20ms);
  EXPECT_EQ(rig.drive->DemandCounts(), 0);
  const size_t mark = rig.Mark();
  rig.Rpdo(0x1F, 10240);  // rising edge of bit 4
  const int64_t t_accept = rig.NowUs();
  EXPECT_EQ(rig.LastTpdoStatus(), 0x1337) << "set-point acknowledged (12), target not reached (10)";
  rig.Run(5ms);
  EXPECT_EQ(rig.drive->Statusword() & 0x1000, 0x1000) << "acknowledge held while bit 4 is high";
  rig.Rpdo(0x0F, 10240);
  EXPECT_EQ(rig.LastTpdoStatus(), 0x0337) << "acknowledge cleared with bit 4; moving";
  ASSERT_TRUE(rig.RunUntil([&] { return rig.TargetReached(); }, 2000ms));
  EXPECT_EQ(rig.LastTpdoStatus(), 0x0737);
  EXPECT_NEAR(rig.drive->PositionCounts(), 10240, 5.5);
  EXPECT_NEAR(rig.drive->PositionDeg(), 18.0, 0.01);
  // 0x6064 is the actual position rounded to counts. The SDO read takes simulated time in which the
  // settling drive still moves by a fraction of a count, so the two may round to neighbours (seen
  // under clang's floating-point contraction in the sanitizer build: 10240 against 10239).
  EXPECT_LE(std::abs(static_cast<double>(static_cast<int32_t>(rig.ReadValue(0x6064))) - rig.drive->PositionCounts()), 1.0);
  // TPDOs during the move carried a growing position.
  auto t = rig.Frames(0x181, mark);
  ASSERT_GT(t.size(), 30u);
  int32_t last = -1;
  for (const Rx& r : t) {
    const int32_t p = static_cast<int32_t>(Le32(r.f, 2));
    EXPECT_GE(p, last - 12) << "monotonic up to the final overshoot";
    last = std::max(last, p);
  }
  // Duration: demand completes after the trapezoid's time.
  const double T = ProfileSeconds(10240, 51200, 102400, 102400);
  EXPECT_GT(static_cast<double>(rig.NowUs() - t_accept) * 1e-6, T);
}

TEST(SimDriveProfilePosition, MoveDurationFollowsTheProfile) {
  struct Case {
    int32_t distance;
    uint32_t v, a, d;
  };
  for (const Case c : {Case{10240, 51200, 102400, 102400}, Case{51200, 51200, 102400, 102400},
                       Case{102400, 100000, 400000, 200000}, Case{-30000, 20000, 50000, 80000}}) {
    Rig rig;
    ASSERT_EQ(rig.Write(0x6081, 0, c.v, 4), 0u);
    ASSERT_EQ(rig.Write(0x6083, 0, c.a, 4), 0u);
    ASSERT_EQ(rig.Write(0x6084, 0, c.d, 4), 0u);
    rig.EnablePp();
    rig.Rpdo(0x0F, c.distance);
    rig.Rpdo(0x1F, c.distance);
    const int64_t t0 = rig.NowUs();
    rig.Rpdo(0x0F, c.distance);
    const double T = ProfileSeconds(std::abs(c.distance), c.v, c.a, c.d);
    ASSERT_TRUE(rig.RunUntil([&] { return rig.drive->DemandCounts() == c.distance; }, 10000ms));
    const double t_demand = static_cast<double>(rig.NowUs() - t0) * 1e-6;
    EXPECT_GE(t_demand, T - 1e-9) << c.distance;
    EXPECT_LE(t_demand, T + 0.001) << c.distance;
    // Half-way in time, a symmetric profile is half-way in distance.
    ASSERT_TRUE(rig.RunUntil([&] { return rig.TargetReached(); }, 500ms));
    const double t_reached = static_cast<double>(rig.NowUs() - t0) * 1e-6;
    EXPECT_GE(t_reached, T + 0.010) << "window time 10 ms after the profile at least";
    EXPECT_LE(t_reached, T + 0.100) << "settles within 100 ms";
    EXPECT_NEAR(rig.drive->PositionCounts(), c.distance, 5.5);
  }
}

TEST(SimDriveProfilePosition, SettlesWithADampedOvershoot) {
  Rig rig;
  rig.EnablePp();
  rig.MoveTo(51200);
  ASSERT_TRUE(rig.RunUntil([&] { return rig.drive->DemandCounts() == 51200; }, 3000ms));
  const int64_t t_end = rig.NowUs();
  double peak = 0;
  int64_t t_in = -1;
  bool reached_early = false;
  for (int i = 0; i < 200; ++i) {
    rig.Step();
    const double e = rig.drive->PositionCounts() - 51200;
    peak = std::max(peak, std::fabs(e));
    if (t_in < 0 && std::fabs(std::round(rig.drive->PositionCounts()) - 51200) <= 5) t_in = rig.NowUs();
    if (rig.TargetReached() && t_in >= 0 && rig.NowUs() - t_in < 10'000) reached_early = true;
  }
  EXPECT_GT(peak, 5.0) << "the shaft overshoots the position window at the end of the profile";
  EXPECT_LT(peak, 30.0);
  EXPECT_FALSE(reached_early) << "target reached needs the window time in the window";
  EXPECT_LT(std::fabs(rig.drive->PositionCounts() - 51200), 0.5) << "decayed after 200 ms";
  EXPECT_GT(t_in, t_end);
  EXPECT_TRUE(rig.TargetReached());
}

TEST(SimDriveProfilePosition, AMasterThatNeverRaisesBit4GetsNoMove) {
  Rig rig;
  rig.EnablePp();
  for (int i = 0; i < 100; ++i) {
    rig.Rpdo(0x0F, 10240);
    rig.Run(10ms);
  }
  ASSERT_EQ(rig.Write(0x607A, 0, 20000, 4), 0u);  // by SDO too
  rig.Run(500ms);
  EXPECT_EQ(rig.drive->PositionCounts(), 0);
  EXPECT_EQ(rig.drive->Snapshot().setpoints_accepted, 0u);
  EXPECT_EQ(rig.drive->Statusword(), 0x0737);
}

TEST(SimDriveProfilePosition, AMasterThatNeverClearsBit4GetsNoSecondMove) {
  Rig rig;
  rig.EnablePp();
  rig.Rpdo(0x1F, 10240);  // edge from 0x0F: first move
  ASSERT_TRUE(rig.RunUntil([&] { return rig.TargetReached(); }, 2000ms));
  EXPECT_EQ(rig.drive->Statusword() & 0x1000, 0x1000) << "acknowledge held: bit 4 is still high";
  for (int i = 0; i < 100; ++i) {  // new targets, bit 4 never cleared
    rig.Rpdo(0x1F, 20480);
    rig.Run(10ms);
  }
  EXPECT_NEAR(rig.drive->PositionCounts(), 10240, 5.5);
  EXPECT_EQ(rig.drive->Snapshot().setpoints_accepted, 1u);
  rig.Rpdo(0x0F, 20480);  // handshake done properly
  rig.Rpdo(0x1F, 20480);
  rig.Rpdo(0x0F, 20480);
  ASSERT_TRUE(rig.RunUntil([&] { return rig.TargetReached(); }, 2000ms));
  EXPECT_NEAR(rig.drive->PositionCounts(), 20480, 5.5);
}

TEST(SimDriveProfilePosition, SetPointWhileMovingIsBufferedAndAFullBufferIgnoresEdges) {
  Rig rig;
  rig.EnablePp();
  rig.MoveTo(10240);
  rig.Run(100ms);
  rig.MoveTo(20480 + 10240);  // buffered (bit 5 = 0): executed after the first
  EXPECT_EQ(rig.drive->Statusword() & 0x1000, 0x1000) << "bit 12 stays set while the buffer is full";
  rig.Rpdo(0x0F, 99999);
  rig.Rpdo(0x1F, 99999);  // not ready for a new set-point: ignored
  rig.Rpdo(0x0F, 99999);
  EXPECT_EQ(rig.drive->Snapshot().setpoints_accepted, 2u) << "the third edge came while not ready";
  ASSERT_TRUE(rig.RunUntil([&] { return rig.TargetReached(); }, 5000ms));
  EXPECT_NEAR(rig.drive->PositionCounts(), 30720, 5.5);
  EXPECT_EQ(rig.drive->Statusword() & 0x1000, 0);
}

TEST(SimDriveProfilePosition, ChangeSetImmediatelyRetargetsMidMove) {
  Rig rig;
  rig.EnablePp();
  rig.MoveTo(51200);
  rig.Run(700ms);
  ASSERT_GT(rig.drive->DemandCounts(), 15000);
  rig.MoveTo(10240, 0x20);  // bit 5: change set immediately, back to 10240
  ASSERT_TRUE(rig.RunUntil([&] { return rig.TargetReached(); }, 3000ms));
  EXPECT_NEAR(rig.drive->PositionCounts(), 10240, 5.5);
  EXPECT_EQ(rig.drive->Snapshot().target_counts, 10240);
}

TEST(SimDriveProfilePosition, RelativeMovesAddToThePreviousTarget) {
  Rig rig;
  rig.EnablePp();
  rig.MoveTo(10240);
  ASSERT_TRUE(rig.RunUntil([&] { return rig.TargetReached(); }, 2000ms));
  rig.MoveTo(5120, 0x40);  // bit 6: relative
  ASSERT_TRUE(rig.RunUntil([&] { return rig.TargetReached(); }, 2000ms));
  EXPECT_NEAR(rig.drive->PositionCounts(), 15360, 5.5);
  rig.MoveTo(-20000, 0x40);
  ASSERT_TRUE(rig.RunUntil([&] { return rig.TargetReached(); }, 2000ms));
  EXPECT_NEAR(rig.drive->PositionCounts(), -4640, 5.5);
}

TEST(SimDriveProfilePosition, HaltStopsAndResumes) {
  Rig rig;
  rig.EnablePp();
  rig.MoveTo(51200);
  rig.Run(400ms);
  rig.Rpdo(0x010F, 51200);  // halt
  ASSERT_TRUE(rig.RunUntil([&] { return rig.TargetReached(); }, 1000ms)) << "bit 10 = velocity 0 while halted";
  EXPECT_EQ(rig.drive->Statusword() & 0x1000, 0) << "the set-point is still pending, not acknowledged again";
  rig.Run(150ms);  // the servo settles on the halted demand
  const double stopped = rig.drive->PositionCounts();
  EXPECT_LT(stopped, 40000);
  rig.Run(200ms);
  EXPECT_NEAR(rig.drive->PositionCounts(), stopped, 1.0);
  rig.Rpdo(0x000F, 51200);  // release: the set-point continues
  ASSERT_TRUE(rig.RunUntil([&] { return !rig.TargetReached(); }, 10ms));
  ASSERT_TRUE(rig.RunUntil([&] { return rig.TargetReached(); }, 3000ms));
  EXPECT_NEAR(rig.drive->PositionCounts(), 51200, 5.5);
}

TEST(SimDriveProfilePosition, DriveMaximaLimitTheProfileAndSetBit11) {
  SimDriveOptions o;
  o.max_velocity_counts_s = 40000;
  o.profile_velocity_counts_s = 40000;
  Rig rig(o);
  ASSERT_EQ(rig.Write(0x607F, 0, 40001, 4), 0x06090031u);
  ASSERT_EQ(rig.Write(0x607F, 0, 30000, 4), 0u);  // a lower max profile velocity
  ASSERT_EQ(rig.Write(0x6081, 0, 40000, 4), 0u);  // asks for more than 0x607F
  rig.EnablePp();
  const int64_t t0 = rig.NowUs();
  rig.MoveTo(102400);
  rig.Run(200ms);
  EXPECT_EQ(rig.drive->Statusword() & 0x0800, 0x0800) << "internal limit active";
  ASSERT_TRUE(rig.RunUntil([&] { return rig.drive->DemandCounts() == 102400; }, 10000ms));
  EXPECT_EQ(rig.drive->Statusword() & 0x0800, 0);
  const double T = ProfileSeconds(102400, 30000, 102400, 102400);  // at 0x607F, not 0x6081
  EXPECT_NEAR(static_cast<double>(rig.NowUs() - t0) * 1e-6, T, 0.002);
}

// =============================================================================== homing

TEST(SimDriveHoming, Methods35And37MakeTheCurrentPositionZero) {
  for (uint8_t method : {35, 37}) {
    Rig rig;
    rig.EnablePp();
    rig.MoveTo(7000);
    ASSERT_TRUE(rig.RunUntil([&] { return rig.TargetReached(); }, 2000ms));
    rig.Run(200ms);  // settled
    const double shaft = rig.drive->ShaftDeg();
    ASSERT_EQ(rig.Write(0x6098, 0, method, 1), 0u);
    ASSERT_EQ(rig.Write(0x6060, 0, 6, 1), 0u);
    EXPECT_EQ(rig.ReadValue(0x6061), 6u);
    rig.Rpdo(0x0F, 0);
    rig.Rpdo(0x1F, 0);  // start homing
    EXPECT_EQ(rig.drive->Statusword(), 0x0337) << "homing in progress: bits 10, 12, 13 clear";
    ASSERT_TRUE(rig.RunUntil([&] { return (rig.drive->Statusword() & 0x1000) != 0; }, 100ms));
    EXPECT_EQ(rig.drive->Statusword(), 0x1737) << "homing attained + target reached";
    EXPECT_EQ(rig.ReadValue(0x6064), 0u);
    EXPECT_NEAR(rig.drive->PositionCounts(), 0, 0.05);
    EXPECT_NEAR(rig.drive->ShaftDeg(), shaft, 1e-4) << "the table did not move";
    // Back in profile position mode, absolute targets count from the new zero.
    rig.Rpdo(0x0F, 0);
    ASSERT_EQ(rig.Write(0x6060, 0, 1, 1), 0u);
    rig.MoveTo(1000);
    ASSERT_TRUE(rig.RunUntil([&] { return rig.TargetReached(); }, 2000ms));
    rig.Run(200ms);
    EXPECT_NEAR(rig.drive->ShaftDeg() - shaft, 1000 * 360.0 / 204800, 0.001);
  }
}

TEST(SimDriveHoming, HomingErrorFaultSetsBit13) {
  SimDriveOptions o;
  o.faults.homing_error = true;
  Rig rig(o);
  rig.EnablePp();
  ASSERT_EQ(rig.Write(0x6060, 0, 6, 1), 0u);
  rig.Rpdo(0x1F, 0);
  rig.Run(50ms);
  EXPECT_EQ(rig.drive->Statusword(), 0x2737) << "homing error (13), velocity 0 (10)";
}

// =============================================================================== faults

TEST(SimDriveFaults, RefuseEnableStaysInSwitchedOn) {
  SimDriveOptions o;
  o.faults.refuse_enable = SimDriveFaults::RefuseEnable::kStaySwitchedOn;
  o.faults.refuse_enable_attempts = 2;
  Rig rig(o);
  rig.Nmt(0x01);
  rig.Rpdo(0x06, 0);
  rig.Rpdo(0x07, 0);
  rig.Rpdo(0x0F, 0);
  rig.Run(100ms);
  EXPECT_EQ(rig.drive->Statusword(), 0x0723);
  rig.Rpdo(0x07, 0);
  rig.Rpdo(0x0F, 0);
  EXPECT_EQ(rig.drive->Statusword(), 0x0723) << "second attempt refused too";
  rig.Rpdo(0x07, 0);
  rig.Rpdo(0x0F, 0);
  EXPECT_EQ(rig.drive->Statusword(), 0x0737) << "third attempt works";
}

TEST(SimDriveFaults, RefuseEnableGoesToFaultWithEmcy) {
  SimDriveOptions o;
  o.faults.refuse_enable = SimDriveFaults::RefuseEnable::kFault;
  Rig rig(o);
  rig.Nmt(0x01);
  rig.Rpdo(0x06, 0);
  rig.Rpdo(0x07, 0);
  const size_t mark = rig.Mark();
  rig.Rpdo(0x0F, 0);
  EXPECT_EQ(rig.drive->State(), Cia402State::kFault);
  EXPECT_EQ(rig.LastTpdoStatus(), 0x0708);
  auto e = rig.Frames(0x081, mark);
  ASSERT_EQ(e.size(), 1u);
  EXPECT_EQ(Le16(e[0].f, 0), 0x3220);
  EXPECT_EQ(e[0].f.data[2], 0x05) << "generic + voltage";
  rig.Rpdo(0x80, 0);
  EXPECT_EQ(rig.drive->Statusword(), 0x0740);
}

TEST(SimDriveFaults, FaultMidMoveAtAPositionStopsTheMotor) {
  SimDriveOptions o;
  o.faults.fault_at_position_counts = 20000;
  o.faults.fault_error_code = 0x2310;
  Rig rig(o);
  rig.EnablePp();
  const size_t mark = rig.Mark();
  rig.MoveTo(51200);
  ASSERT_TRUE(rig.RunUntil([&] { return !rig.Frames(0x081, mark).empty(); }, 3000ms));
  auto e = rig.Frames(0x081, mark);
  EXPECT_EQ(Data(e[0].f), (Bytes{0x10, 0x23, 0x03, 0, 0, 0, 0, 0}));
  EXPECT_NEAR(rig.drive->PositionCounts(), 20000, 60);  // seen at the next 1 ms poll
  EXPECT_EQ(rig.drive->State(), Cia402State::kFaultReactionActive);
  ASSERT_TRUE(rig.RunUntil([&] { return rig.drive->State() == Cia402State::kFault; }, 200ms));
  EXPECT_EQ(rig.drive->Statusword(), 0x0708);
  const double stopped = rig.drive->PositionCounts();
  EXPECT_LT(stopped, 20000 + 51200.0 * 51200 / (2 * 819200) + 50);
  rig.Run(500ms);
  EXPECT_EQ(rig.drive->PositionCounts(), stopped) << "the motor stays stopped";
  EXPECT_EQ(rig.ReadValue(0x1003, 0), 1u);
  EXPECT_EQ(rig.ReadValue(0x1003, 1), 0x2310u);
  EXPECT_EQ(rig.ReadValue(0x1001), 0x03u);
}

TEST(SimDriveFaults, FaultAtATime) {
  SimDriveOptions o;
  o.faults.fault_at = 300ms;
  o.faults.fault_error_code = 0x4310;
  Rig rig(o);
  rig.EnablePp();
  rig.MoveTo(51200);
  rig.Run(290ms);
  EXPECT_EQ(rig.drive->State(), Cia402State::kOperationEnabled);
  const size_t mark = rig.Mark();
  rig.Run(20ms);
  auto e = rig.Frames(0x081, mark);
  ASSERT_EQ(e.size(), 1u);
  EXPECT_EQ(e[0].t_us, 300'000);
  EXPECT_EQ(Le16(e[0].f, 0), 0x4310);
  EXPECT_EQ(e[0].f.data[2], 0x09) << "generic + temperature";
}

TEST(SimDriveFaults, OverloadEndsInAFollowingErrorAfterTheTimeout) {
  SimDriveOptions o;
  o.faults.overload_max_velocity_counts_s = 20000;
  Rig rig(o);
  rig.EnablePp();
  const size_t mark = rig.Mark();
  rig.MoveTo(102400);
  int64_t t_exceed = -1;
  ASSERT_TRUE(rig.RunUntil(
      [&] {
        if (t_exceed < 0 && std::fabs(rig.drive->DemandCounts() - rig.drive->PositionCounts()) > 2048)
          t_exceed = rig.NowUs();
        return !rig.Frames(0x081, mark).empty();
      },
      5000ms));
  auto e = rig.Frames(0x081, mark);
  EXPECT_EQ(Data(e[0].f), (Bytes{0x11, 0x86, 0x21, 0, 0, 0, 0, 0})) << "EMCY 0x8611 following error";
  ASSERT_GE(t_exceed, 0);
  EXPECT_GE(e[0].t_us - t_exceed, 49'000);  // 0x6066 = 50 ms
  EXPECT_LE(e[0].t_us - t_exceed, 51'000);
  EXPECT_EQ(rig.drive->Statusword() & 0x2000, 0x2000) << "bit 13 following error";
  ASSERT_TRUE(rig.RunUntil([&] { return rig.drive->State() == Cia402State::kFault; }, 500ms));
  EXPECT_EQ(rig.drive->Statusword(), 0x2708);
  rig.Rpdo(0x80, 0);
  EXPECT_EQ(rig.drive->Statusword(), 0x0740) << "reset clears bit 13";
}

TEST(SimDriveFaults, StallHoldsThePositionThenFollowingError) {
  SimDriveOptions o;
  o.faults.stall_at_position_counts = 3000;
  Rig rig(o);
  rig.EnablePp();
  const size_t mark = rig.Mark();
  rig.MoveTo(10240);
  ASSERT_TRUE(rig.RunUntil([&] { return rig.drive->PositionCounts() == 3000; }, 2000ms));
  rig.Run(20ms);
  EXPECT_EQ(rig.drive->PositionCounts(), 3000) << "stalled";
  EXPECT_GT(rig.drive->DemandCounts(), 3100) << "the demand goes on";
  ASSERT_TRUE(rig.RunUntil([&] { return !rig.Frames(0x081, mark).empty(); }, 2000ms));
  EXPECT_EQ(Le16(rig.Frames(0x081, mark)[0].f, 0), 0x8611);
  EXPECT_EQ(rig.drive->PositionCounts(), 3000);
  // A fault reset clears the jam; the next move gets there.
  ASSERT_TRUE(rig.RunUntil([&] { return rig.drive->State() == Cia402State::kFault; }, 500ms));
  rig.Rpdo(0x80, 10240);
  rig.Rpdo(0x06, 10240);
  rig.Rpdo(0x0F, 10240);
  rig.MoveTo(10240);
  ASSERT_TRUE(rig.RunUntil([&] { return rig.TargetReached(); }, 3000ms));
  EXPECT_NEAR(rig.drive->PositionCounts(), 10240, 5.5);
}

TEST(SimDriveFaults, StallAtATime) {
  SimDriveOptions o;
  o.faults.stall_at = 200ms;
  Rig rig(o);
  rig.EnablePp();
  rig.MoveTo(51200);
  ASSERT_TRUE(rig.RunUntil([&] { return rig.NowMs() >= 201; }, 1000ms));
  const double at = rig.drive->PositionCounts();
  EXPECT_GT(at, 0);
  rig.Run(30ms);
  EXPECT_EQ(rig.drive->PositionCounts(), at);
}

TEST(SimDriveFaults, RebootAtATimeLosesTheCounterAndTheDictionary) {
  SimDriveOptions o;
  o.faults.reboot_at = 1000ms;
  o.boot_time = 200ms;
  Rig rig(o);
  rig.Run(200ms);  // booted
  ASSERT_EQ(rig.Write(0x1017, 0, 50, 2), 0u);
  rig.EnablePp();
  rig.MoveTo(10240);
  ASSERT_TRUE(rig.RunUntil([&] { return rig.TargetReached(); }, 900ms));
  ASSERT_TRUE(rig.RunUntil([&] { return rig.NowMs() >= 999; }, 1000ms));
  const double shaft = rig.drive->ShaftDeg();
  EXPECT_EQ(rig.drive->Nmt(), SimNmtState::kOperational);
  rig.Step();  // 1000 ms: reboot
  const size_t mark = rig.Mark();
  rig.Send(0x601, {0x40, 0x00, 0x10, 0x00, 0, 0, 0, 0});  // unanswered: booting
  rig.Run(199ms);
  EXPECT_TRUE(rig.log.size() == mark) << "silent while booting";
  rig.Run(1ms);
  auto boot = rig.Frames(0x701, mark);
  ASSERT_EQ(boot.size(), 1u);
  EXPECT_EQ(Data(boot[0].f), Bytes{0x00});
  EXPECT_EQ(boot[0].t_us, 1'200'000);
  EXPECT_EQ(rig.drive->Nmt(), SimNmtState::kPreOperational);
  EXPECT_EQ(rig.drive->Statusword(), 0x0740);
  EXPECT_EQ(rig.ReadValue(0x6064), 0u) << "position counter lost";
  EXPECT_EQ(rig.ReadValue(0x1017), 100u) << "dictionary back to defaults";
  EXPECT_EQ(rig.ReadValue(0x6060), 0u);
  EXPECT_NEAR(rig.drive->ShaftDeg(), shaft, 1e-4) << "the table did not move";
  rig.Run(100ms);
  EXPECT_EQ(Data(rig.Frames(0x701).back().f), Bytes{0x7F});
}

TEST(SimDriveFaults, RebootAtTheNthSetPoint) {
  SimDriveOptions o;
  o.faults.reboot_at_setpoint = 2;
  Rig rig(o);
  rig.EnablePp();
  rig.MoveTo(10240);
  ASSERT_TRUE(rig.RunUntil([&] { return rig.TargetReached(); }, 2000ms));
  rig.Rpdo(0x0F, 20480);
  const size_t mark = rig.Mark();
  rig.Rpdo(0x1F, 20480);
  auto boot = rig.Frames(0x701, mark);
  ASSERT_EQ(boot.size(), 1u) << "rebooted on the second set-point";
  EXPECT_EQ(Data(boot[0].f), Bytes{0x00});
  EXPECT_EQ(rig.drive->Statusword(), 0x0740) << "no acknowledge";
  EXPECT_EQ(rig.drive->PositionCounts(), 0);
  rig.Run(50ms);
  EXPECT_TRUE(rig.Frames(0x181, mark).empty()) << "pre-operational: no more TPDOs";
  EXPECT_EQ(rig.drive->Snapshot().setpoints_accepted, 2u);
}

TEST(SimDriveFaults, HeartbeatStops) {
  SimDriveOptions o;
  o.faults.heartbeat_stops_at = 350ms;
  Rig rig(o);
  rig.Run(1000ms);
  auto hb = rig.Frames(0x701);
  ASSERT_EQ(hb.size(), 4u);  // boot-up, 100, 200, 300
  EXPECT_EQ(hb.back().t_us, 300'000);
  EXPECT_EQ(rig.ReadValue(0x1000), 0x00020192u) << "the rest still answers";
}

TEST(SimDriveFaults, SlowSdoResponses) {
  SimDriveOptions o;
  o.faults.sdo_latency = 80ms;
  Rig rig(o);
  const size_t mark = rig.Mark();
  const int64_t t0 = rig.NowUs();
  rig.Send(0x601, {0x40, 0x00, 0x10, 0x00, 0, 0, 0, 0});
  rig.Run(79ms);
  EXPECT_TRUE(rig.Frames(0x581, mark).empty());
  rig.Run(1ms);
  auto r = rig.Frames(0x581, mark);
  ASSERT_EQ(r.size(), 1u);
  EXPECT_EQ(r[0].t_us - t0, 80'000);
}

// =============================================================================== options, JSON

TEST(SimDriveFaultsJson, ParsesEveryKeyAndRoundTrips) {
  const std::string text = R"({
    "refuse_enable": "fault", "refuse_enable_attempts": 3, "refuse_enable_error_code": "0x3210",
    "fault_at_position_counts": 5000, "fault_at_ms": 1500, "fault_error_code": 8977,
    "overload_max_velocity_counts_s": 1000.5, "stall_at_position_counts": -300, "stall_at_ms": 20,
    "reboot_at_ms": 9000, "reboot_at_setpoint": 4, "heartbeat_stops_at_ms": 700, "sdo_latency_ms": 40,
    "homing_error": true})";
  const SimDriveFaults f = SimDriveFaults::FromJson(text);
  EXPECT_EQ(f.refuse_enable, SimDriveFaults::RefuseEnable::kFault);
  EXPECT_EQ(f.refuse_enable_attempts, 3u);
  EXPECT_EQ(f.refuse_enable_error_code, 0x3210);
  EXPECT_EQ(f.fault_at_position_counts, 5000);
  EXPECT_EQ(f.fault_at, 1500ms);
  EXPECT_EQ(f.fault_error_code, 8977);
  EXPECT_EQ(f.overload_max_velocity_counts_s, 1000.5);
  EXPECT_EQ(f.stall_at_position_counts, -300);
  EXPECT_EQ(f.stall_at, 20ms);
  EXPECT_EQ(f.reboot_at, 9000ms);
  EXPECT_EQ(f.reboot_at_setpoint, 4u);
  EXPECT_EQ(f.heartbeat_stops_at, 700ms);
  EXPECT_EQ(f.sdo_latency, 40ms);
  EXPECT_TRUE(f.homing_error);
  EXPECT_TRUE(f.Any());
  const SimDriveFaults g = SimDriveFaults::FromJson(f.ToJson());
  EXPECT_EQ(g.ToJson(), f.ToJson());
  EXPECT_FALSE(SimDriveFaults::FromJson("{}").Any());
}

TEST(SimDriveFaultsJson, RejectsUnknownKeysByNameAndBadValues) {
  auto message = [](const std::string& text) {
    try {
      SimDriveFaults::FromJson(text);
    } catch (const fw::InputError& e) {
      return std::string(e.what());
    }
    return std::string("(accepted)");
  };
  EXPECT_NE(message(R"({"stall_at_position": 5})").find("'stall_at_position'"), std::string::npos);
  EXPECT_NE(message(R"({"fault_at_ms": -5})").find("fault_at_ms"), std::string::npos);
  EXPECT_NE(message(R"({"refuse_enable": "maybe"})").find("refuse_enable"), std::string::npos);
  EXPECT_NE(message(R"({"fault_error_code": "0xZZ"})").find("fault_error_code"), std::string::npos);
  EXPECT_NE(message(R"({"fault_error_code": 70000})").find("fault_error_code"), std::string::npos);
  EXPECT_NE(message(R"({"reboot_at_setpoint": 0})").find("reboot_at_setpoint"), std::string::npos);
  EXPECT_NE(message(R"({"homing_error": 1})").find("homing_error"), std::string::npos);
  EXPECT_NE(message(R"([1,2])").find("object"), std::string::npos);
  EXPECT_NE(message("{nope").find("JSON"), std::string::npos);
  test::TempDir dir;
  std::ofstream(dir / "f.json") << R"({"sdo_latency_ms": 25})";
  EXPECT_EQ(SimDriveFaults::FromJsonFile(dir / "f.json").sdo_latency, 25ms);
  EXPECT_THROW(SimDriveFaults::FromJsonFile(dir / "missing.json"), fw::InputError);
}

TEST(SimDriveOptions, CheckNamesTheField) {
  auto message = [](auto mutate) {
    SimDriveOptions o;
    mutate(o);
    try {
      o.Check();
    } catch (const fw::InputError& e) {
      return std::string(e.what());
    }
    return std::string("(accepted)");
  };
  EXPECT_EQ(message([](SimDriveOptions&) {}), "(accepted)");
  EXPECT_NE(message([](SimDriveOptions& o) { o.node_id = 0; }).find("node_id"), std::string::npos);
  EXPECT_NE(message([](SimDriveOptions& o) { o.node_id = 128; }).find("node_id"), std::string::npos);
  EXPECT_NE(message([](SimDriveOptions& o) { o.counts_per_rev = 0; }).find("counts_per_rev"), std::string::npos);
  EXPECT_NE(message([](SimDriveOptions& o) { o.max_velocity_counts_s = -1; }).find("max_velocity"), std::string::npos);
  EXPECT_NE(message([](SimDriveOptions& o) { o.profile_velocity_counts_s = 300000; }).find("profile_velocity"),
            std::string::npos);
  EXPECT_NE(message([](SimDriveOptions& o) { o.tpdo_inhibit = 150us; }).find("tpdo_inhibit"), std::string::npos);
  EXPECT_NE(message([](SimDriveOptions& o) { o.servo_damping = 0; }).find("servo_damping"), std::string::npos);
  EXPECT_NE(message([](SimDriveOptions& o) { o.faults.reboot_at_setpoint = 0; }).find("reboot_at_setpoint"),
            std::string::npos);
  fw::ManualClock clock;
  VirtualBus bus(UniqueChannel());
  SimDriveOptions bad;
  bad.node_id = 0;
  EXPECT_THROW(SimDrive(bus, clock, bad), fw::InputError);
}

// =============================================================================== runner

// =============================================================================== timing (issue #20 defect 3)

// The drive's own process stalls for 300 ms (its clock jumps in one Poll): the motion is
// simulated through the gap, but missed heartbeat and event-timer periods are dropped, not
// sent as a burst when it wakes — one heartbeat and one TPDO at most — and the periods restart
// from there, as a drive's timers would.
TEST(SimDriveTiming, AStallDropsMissedPeriodsInsteadOfBursting) {
  SimDriveOptions o;
  o.tpdo_event_timer = 10ms;
  o.tpdo_inhibit = 1000us;
  Rig rig(o);
  rig.EnablePp();
  rig.MoveTo(51200);  // 90 deg: 1.5 s of motion, across the stall
  rig.Run(450ms);
  const size_t before = rig.Mark();
  rig.Step(300ms);  // the stall
  const int64_t woke = rig.NowUs();
  size_t hb_burst = 0, tpdo_burst = 0;
  for (size_t i = before; i < rig.log.size(); ++i) {
    if (rig.log[i].f.id == 0x701) ++hb_burst;
    if (rig.log[i].f.id == 0x181) ++tpdo_burst;
  }
  EXPECT_LE(hb_burst, 1u) << "heartbeats made up after the stall";
  EXPECT_LE(tpdo_burst, 1u) << "event-timer TPDOs made up after the stall";
  rig.Run(1500ms);
  EXPECT_TRUE(rig.TargetReached()) << "the motion went on through the stall";
  EXPECT_NEAR(rig.drive->PositionCounts(), 51200, 5.5);
  // Heartbeats: one period apart before and after the stall; the one after it starts the period anew.
  auto hb = rig.Frames(0x701);
  std::vector<int64_t> after;
  for (const auto& x : hb)
    if (x.t_us > woke) after.push_back(x.t_us);
  ASSERT_GE(after.size(), 10u);
  for (size_t i = 1; i < after.size(); ++i) EXPECT_EQ(after[i] - after[i - 1], 100'000) << "heartbeat " << i;
  // TPDOs never closer than the inhibit time, and no two identical event-timer TPDOs within one period.
  auto t = rig.Frames(0x181);
  for (size_t i = 1; i < t.size(); ++i) {
    EXPECT_GE(t[i].t_us - t[i - 1].t_us, 1000) << "TPDO " << i;
    if (Data(t[i].f) == Data(t[i - 1].f)) {
      EXPECT_GE(t[i].t_us - t[i - 1].t_us, 10'000) << "TPDO " << i;
    }
  }
}

// Polled at irregular sub-millisecond times (a real-time runner wakes on frames), the inhibit time
// holds on the clock at which the TPDOs go out — not only on the 250 us simulation grid.
TEST(SimDriveTiming, InhibitTimeHoldsOnTheClockWhenPolledIrregularly) {
  SimDriveOptions o;
  o.tpdo_event_timer = 0ms;
  o.tpdo_inhibit = 1000us;
  Rig rig(o);
  rig.Nmt(0x01);
  const size_t mark = rig.Mark();
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> step_us(50, 400);
  for (int i = 0; i < 3000; ++i) {  // the statusword changes at every step: a change each time
    rig.Step(std::chrono::microseconds(step_us(rng)));
    rig.Rpdo(i % 2 ? 0x06 : 0x00, 0);
  }
  auto t = rig.Frames(0x181, mark);
  ASSERT_GE(t.size(), 100u);
  int64_t min_gap = 1'000'000;
  for (size_t i = 1; i < t.size(); ++i) min_gap = std::min(min_gap, t[i].t_us - t[i - 1].t_us);
  EXPECT_GE(min_gap, 1000) << "two TPDOs " << min_gap << " us apart (inhibit 1 ms)";
}

// =============================================================================== supervision of the master

struct Supervised : Rig {
  explicit Supervised(SimDriveOptions o = {}) : Rig(o) {}
  // ngarig's side: node 127, heartbeat every 100 ms; the drive consumes it with 150 ms.
  void Configure(int16_t option = 3, uint8_t behaviour = 0) {
    ASSERT_EQ(Write(0x1016, 1, (127u << 16) | 150u, 4), 0u);
    ASSERT_EQ(Write(0x6007, 0, static_cast<uint16_t>(option), 2), 0u);
    ASSERT_EQ(Write(0x1029, 1, behaviour, 1), 0u);
  }
  void MasterHeartbeats(std::chrono::milliseconds total) {
    for (int64_t i = 0; i < total.count(); ++i) {
      if (NowMs() % 100 == 0) {
        Send(0x77F, {0x05});
        last_sent_us = NowUs();
      }
      Step();
    }
  }
  int64_t last_sent_us = -1;
  std::optional<int64_t> FirstEmcy(uint16_t code, size_t from = 0) const {
    for (const auto& x : Frames(0x81, from))
      if (Le16(x.f, 0) == code) return x.t_us;
    return std::nullopt;
  }
};

TEST(SimDriveSupervision, TheLossOfTheMastersHeartbeatQuickStopsTheDrive) {
  Supervised rig;
  rig.Configure();
  rig.EnablePp();
  rig.MoveTo(102400);
  rig.MasterHeartbeats(400ms);
  EXPECT_EQ(rig.drive->State(), Cia402State::kOperationEnabled) << "heartbeats keep it running";
  const size_t mark = rig.Mark();
  rig.Run(400ms);  // the master is gone
  const auto emcy = rig.FirstEmcy(0x8130, mark);
  ASSERT_TRUE(emcy.has_value()) << "no EMCY 0x8130";
  ASSERT_GE(rig.last_sent_us, 0);
  EXPECT_EQ(*emcy - rig.last_sent_us, 150'000) << "the consumer time after the master's last heartbeat";
  EXPECT_EQ(rig.drive->Snapshot().heartbeat_losses, 1u);
  EXPECT_EQ(rig.drive->Snapshot().last_heartbeat_loss.count() / 1000 - *emcy, 0);
  EXPECT_EQ(rig.drive->State(), Cia402State::kSwitchOnDisabled) << "quick stop ramp, then switch on disabled";
  EXPECT_EQ(rig.drive->Nmt(), SimNmtState::kPreOperational) << "0x1029:01 = 0";
  EXPECT_EQ(rig.drive->VelocityCountsS(), 0);
  EXPECT_LT(rig.drive->PositionCounts(), 102400 * 0.7);
  // The quick-stop statusword went out (TPDO) before the NMT reaction ended the PDOs.
  bool qs_seen = false;
  for (const auto& x : rig.Frames(0x181, mark)) qs_seen = qs_seen || (Le16(x.f, 0) & 0x6F) == 0x07;
  EXPECT_TRUE(qs_seen);
}

TEST(SimDriveSupervision, TheConsumerTimesOutAfterItsTimeAndStartsWithTheFirstHeartbeat) {
  Supervised rig;
  rig.Configure();
  rig.EnablePp();
  rig.Run(1000ms);  // no heartbeat of the master yet: CiA 301 monitors only after the first one
  EXPECT_EQ(rig.drive->Snapshot().heartbeat_losses, 0u);
  rig.Send(0x77F, {0x05});
  const int64_t t_hb = rig.NowUs();
  const size_t mark = rig.Mark();
  rig.Run(200ms);
  const auto emcy = rig.FirstEmcy(0x8130, mark);
  ASSERT_TRUE(emcy.has_value());
  EXPECT_EQ(*emcy - t_hb, 150'000) << "the consumer time of 0x1016:01";
  // It comes back: EMCY 0000, and monitoring resumes.
  const size_t mark2 = rig.Mark();
  rig.Send(0x77F, {0x05});
  EXPECT_TRUE(rig.FirstEmcy(0x0000, mark2).has_value()) << "error reset when the heartbeat is back";
}

// The simulated drive shares the host with ngarig: a pause of the process (SIGSTOP, a starved CI machine)
// holds the drive's thread up as well as ngarig's heartbeat thread. A real drive would have kept watching
// and heard the heartbeats; the simulated one does not count the time it was not running.
TEST(SimDriveSupervision, TimeTheDriveWasHeldUpIsNotTheMastersSilence) {
  for (const bool credit : {true, false}) {
    SCOPED_TRACE(credit ? "held_up_after 20 ms" : "held_up_after 0 (off)");
    SimDriveOptions o;
    o.held_up_after = credit ? 20ms : 0ms;
    Supervised rig(o);
    rig.Configure();
    rig.EnablePp();
    rig.MasterHeartbeats(300ms);
    rig.Step(600ms);  // the process was paused: the drive's next Poll() comes 600 ms later
    rig.Send(0x77F, {0x05});  // ngarig's heartbeat thread runs again too
    rig.MasterHeartbeats(300ms);
    EXPECT_EQ(rig.drive->Snapshot().heartbeat_losses, credit ? 0u : 1u);
    EXPECT_EQ(rig.drive->Snapshot().held_up, credit ? 1u : 0u);
    if (!credit) continue;
    EXPECT_EQ(rig.drive->State(), Cia402State::kOperationEnabled);
    // The master's heartbeat stopping while the drive runs still trips within the consumer time.
    const size_t mark = rig.Mark();
    rig.Run(400ms);
    const auto emcy = rig.FirstEmcy(0x8130, mark);
    ASSERT_TRUE(emcy.has_value()) << "no EMCY 0x8130";
    EXPECT_EQ(*emcy - rig.last_sent_us, 150'000);
    EXPECT_EQ(rig.drive->Snapshot().heartbeat_losses, 1u);
  }
}

TEST(SimDriveSupervision, AbortConnectionOptionsAndErrorBehaviour) {
  struct Case {
    int16_t option;
    uint8_t behaviour;
    Cia402State state;
    SimNmtState nmt;
  };
  for (const Case c : {Case{0, 1, Cia402State::kOperationEnabled, SimNmtState::kOperational},
                       Case{1, 1, Cia402State::kFault, SimNmtState::kOperational},
                       Case{2, 1, Cia402State::kSwitchOnDisabled, SimNmtState::kOperational},
                       Case{3, 2, Cia402State::kSwitchOnDisabled, SimNmtState::kStopped}}) {
    Supervised rig;
    rig.Configure(c.option, c.behaviour);
    rig.EnablePp();
    rig.Send(0x77F, {0x05});
    const size_t mark = rig.Mark();
    rig.Run(500ms);
    EXPECT_TRUE(rig.FirstEmcy(0x8130, mark).has_value()) << "option " << c.option;
    EXPECT_EQ(rig.drive->State(), c.state) << "option " << c.option << ": " << ToString(rig.drive->State());
    EXPECT_EQ(rig.drive->Nmt(), c.nmt) << "0x1029:01 = " << int(c.behaviour);
  }
}

TEST(SimDriveSupervision, ConsumerEntriesAreCheckedAndResetCommunicationClearsThem) {
  Supervised rig;
  EXPECT_EQ(rig.ReadValue(0x1016, 0), 4u);
  EXPECT_EQ(rig.ReadValue(0x6007, 0), 1u) << "the sim's default: fault";
  EXPECT_EQ(rig.ReadValue(0x1029, 0), 1u);
  EXPECT_EQ(rig.ReadValue(0x1029, 1), 0u);
  ASSERT_EQ(rig.Write(0x1016, 1, (127u << 16) | 150u, 4), 0u);
  EXPECT_EQ(rig.Write(0x1016, 2, (127u << 16) | 300u, 4), 0x06040043u) << "one entry per node";
  EXPECT_EQ(rig.Write(0x1016, 2, 0x01000000u | 100u, 4), 0x06090030u) << "reserved bits";
  EXPECT_EQ(rig.Write(0x1016, 2, (5u << 16) | 100u, 4), 0u);
  EXPECT_EQ(rig.Write(0x6007, 0, 4, 2), 0x06090030u);
  EXPECT_EQ(rig.Write(0x1029, 1, 3, 1), 0x06090030u);
  ASSERT_EQ(rig.Write(0x6007, 0, 3, 2), 0u);
  rig.Nmt(0x82);  // reset communication: 0x1000..0x1FFF to the defaults; 0x6007 is kept
  rig.Run(5ms);
  EXPECT_EQ(rig.ReadValue(0x1016, 1), 0u);
  EXPECT_EQ(rig.ReadValue(0x6007, 0), 3u);
}

// =============================================================================== profiles

TEST(SimDriveProfiles, EachProfileBehavesLikeItsKindOfDrive) {
  auto make = [](SimDriveProfile p) {
    SimDriveOptions o;
    o.profile = p;
    return o;
  };
  {
    Rig rig(make(SimDriveProfile::kNoOptionalPpObjects));
    EXPECT_EQ(rig.Read(0x6067, 0).abort, 0x06020000u);
    EXPECT_EQ(rig.Read(0x6068, 0).abort, 0x06020000u);
    EXPECT_EQ(rig.Read(0x6084, 0).abort, 0x06020000u);
    rig.EnablePp();
    rig.MoveTo(10240);
    ASSERT_TRUE(rig.RunUntil([&] { return rig.TargetReached(); }, 2000ms)) << "its own window and window time";
    EXPECT_NEAR(rig.drive->PositionCounts(), 10240, 5.5);
  }
  {
    Rig rig(make(SimDriveProfile::kNoHoming));
    EXPECT_EQ(rig.ReadValue(0x6502), 0x01u);
    EXPECT_EQ(rig.Write(0x6060, 0, 6, 1), 0x06090030u);
    EXPECT_EQ(rig.Read(0x6098, 0).abort, 0x06020000u);
  }
  {
    Rig rig(make(SimDriveProfile::kHeartbeatOff));
    EXPECT_EQ(rig.ReadValue(0x1017), 0u);
    rig.Run(1000ms);
    EXPECT_EQ(rig.Frames(0x701).size(), 1u) << "the boot-up message only";
  }
  {
    Rig rig(make(SimDriveProfile::kFixedPdo));
    EXPECT_EQ(rig.Write(0x1400, 1, 0x80000201u, 4), 0x06010002u);
    EXPECT_EQ(rig.Write(0x1A00, 0, 0, 1), 0x06010002u);
    EXPECT_EQ(rig.ReadValue(0x1A00, 0), 3u);
    EXPECT_EQ(rig.ReadValue(0x1A00, 2), 0x60610008u);
    rig.EnablePp();
    const auto t = rig.Frames(0x181);
    ASSERT_FALSE(t.empty());
    EXPECT_EQ(t.back().f.dlc, 7) << "statusword, mode display, position";
    EXPECT_EQ(t.back().f.data[2], 1) << "mode of operation display between statusword and position";
  }
  {
    Rig rig(make(SimDriveProfile::kNoSupervision));
    EXPECT_EQ(rig.Read(0x1016, 0).abort, 0x06020000u);
    EXPECT_EQ(rig.Read(0x6007, 0).abort, 0x06020000u);
    EXPECT_EQ(rig.Read(0x1029, 1).abort, 0x06020000u);
  }
  for (SimDriveProfile p : AllSimDriveProfiles()) EXPECT_EQ(ParseSimDriveProfile(ToString(p)), p);
  try {
    ParseSimDriveProfile("epos4");
    ADD_FAILURE() << "an unknown profile was accepted";
  } catch (const fw::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("fixed_pdo"), std::string::npos) << e.what();
  }
}

// =============================================================================== SDO faults of issue #20

TEST(SimDriveFaults, SdoSilentAfterTheNthSetPoint) {
  SimDriveOptions o;
  o.faults.sdo_silent_after_setpoint = 2;
  Rig rig(o);
  rig.EnablePp();
  rig.MoveTo(1000);
  EXPECT_EQ(rig.ReadValue(0x6041) & 0x6F, 0x27u) << "answers after set-point 1";
  rig.MoveTo(2000);
  const size_t mark = rig.Mark();
  rig.Send(0x601, {0x40, 0x41, 0x60, 0, 0, 0, 0, 0});
  rig.Run(500ms);
  EXPECT_TRUE(rig.Frames(0x581, mark).empty()) << "silent after set-point 2";
  EXPECT_FALSE(rig.Frames(0x181, mark).empty()) << "the PDOs go on";
}

TEST(SimDriveFaults, SdoAbortOfAnObjectAfterTheNthSetPoint) {
  SimDriveOptions o;
  o.faults.sdo_abort_index = 0x6064;
  o.faults.sdo_abort_after_setpoint = 1;
  Rig rig(o);
  rig.EnablePp();
  EXPECT_EQ(rig.Read(0x6064, 0).abort, 0u);
  rig.MoveTo(1000);
  EXPECT_EQ(rig.Read(0x6064, 0).abort, 0x06060000u);
  EXPECT_EQ(rig.Read(0x6041, 0).abort, 0u) << "other objects still answer";
  const SimDriveFaults f = SimDriveFaults::FromJson(
      R"({"sdo_silent_after_setpoint": 3, "sdo_abort_index": "0x6064", "sdo_abort_after_setpoint": 2})");
  EXPECT_EQ(f.sdo_silent_after_setpoint, 3u);
  EXPECT_EQ(f.sdo_abort_index, 0x6064);
  EXPECT_EQ(f.sdo_abort_after_setpoint, 2u);
  EXPECT_TRUE(f.Any());
  EXPECT_EQ(SimDriveFaults::FromJson(f.ToJson()).ToJson(), f.ToJson());
}

TEST(SimDriveRunner, AnswersInRealTimeOnItsOwnThread) {
  const std::string ch = UniqueChannel();
  VirtualBus drive_bus(ch), master(ch);
  SimDriveOptions o;
  o.node_id = 5;
  SimDriveRunner runner(drive_bus, o);
  EXPECT_TRUE(runner.running());
  auto boot = master.Receive(2s);
  ASSERT_TRUE(boot);
  EXPECT_EQ(boot->id, 0x705u);
  EXPECT_EQ(Data(*boot), Bytes{0x00});
  const uint8_t req[] = {0x40, 0x41, 0x60, 0x00, 0, 0, 0, 0};
  master.SetFilters({fw::CanFilter{0x585, 0x7FF}});
  master.Send(CanFrame::Make(0x605, req));
  auto r = master.Receive(2s);
  ASSERT_TRUE(r);
  EXPECT_EQ(Data(*r), (Bytes{0x4B, 0x41, 0x60, 0x00, 0x40, 0x07, 0x00, 0x00}));
  EXPECT_EQ(runner.Snapshot().nmt, SimNmtState::kPreOperational);
  runner.Stop();
  EXPECT_FALSE(runner.running());
  runner.Stop();  // idempotent
}

}  // namespace
}  // namespace ngarig::sim
