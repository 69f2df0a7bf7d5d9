// fw::Cia402Master against a scripted fake drive (not the sim drive): statusword decoding, the
// maxon EPOS enable trace byte for byte, fault reset on a rising edge, the set-point handshake
// ordering, typed motion errors, PDO fallback to SDO-only mode, homing, halt.
#include "ngarig/firmware_iface/cia402.h"

#include <gtest/gtest.h>

#include <deque>
#include <fstream>
#include <map>
#include <regex>

#include "canopen_test_util.h"
#include "ngarig/firmware_iface/canopen_error.h"
#include "ngarig/test/support.h"

namespace ngarig::fw {
namespace {

using namespace std::chrono_literals;
using namespace cia402;
using testutil::Bytes;
using testutil::F;
using testutil::Hex;
using testutil::Wire;

// ---- the scripted fake drive ----

using Key = std::pair<uint16_t, uint8_t>;

// Answers expedited SDO requests from a little object dictionary (or with the aborts it is
// told to give), records everything the master sends, and sends only what the test asks for
// (TPDOs, EMCYs) — except in SDO mode, where `on_controlword` may model the state machine.
struct ScriptedDrive {
  uint8_t node = 2;
  std::map<Key, std::vector<uint8_t>> od;
  std::map<Key, uint32_t> abort_write, abort_read;
  bool silent = false;
  std::function<void(uint16_t cw)> on_controlword;
  std::vector<CanFrame> rpdos;                 // RPDO1 frames received
  std::vector<std::string> sdo_requests;       // request bytes, in order
  std::vector<std::pair<Key, std::vector<uint8_t>>> writes;  // successful downloads
  std::deque<CanFrame> out;                    // frames for the master

  ScriptedDrive() {
    od[{0x6041, 0}] = SdoBytesU16(0x0250);
    od[{0x6064, 0}] = SdoBytesI32(0);
    od[{0x6061, 0}] = SdoBytesI8(0);
  }
  void SetStatus(uint16_t sw) { od[{0x6041, 0}] = SdoBytesU16(sw); }

  void Take(const std::vector<CanFrame>& frames) {
    for (const auto& f : frames) {
      if (f.id == cob::Rpdo1(node)) rpdos.push_back(f);
      if (f.id != cob::SdoRx(node) || silent) continue;
      sdo_requests.push_back(Bytes(f));
      const uint8_t cs = f.data[0];
      const Key k{GetLe16(f.data.data() + 1), f.data[3]};
      uint8_t r[8] = {0, f.data[1], f.data[2], f.data[3], 0, 0, 0, 0};
      if ((cs & 0xE0) == 0x20 && (cs & 0x02)) {  // expedited download
        const size_t n = 4 - ((cs >> 2) & 3);
        if (auto a = abort_write.find(k); a != abort_write.end()) {
          r[0] = 0x80;
          PutLe32(r + 4, a->second);
        } else {
          std::vector<uint8_t> v(f.data.begin() + 4, f.data.begin() + 4 + static_cast<std::ptrdiff_t>(n));
          od[k] = v;
          writes.push_back({k, v});
          if (k == Key{0x6060, 0}) od[{0x6061, 0}] = v;
          if (k == Key{0x6040, 0} && on_controlword) on_controlword(GetLe16(v.data()));
          r[0] = 0x60;
        }
      } else if ((cs & 0xE0) == 0x40) {  // upload
        auto it = od.find(k);
        if (auto a = abort_read.find(k); a != abort_read.end() || it == od.end()) {
          r[0] = 0x80;
          PutLe32(r + 4, a != abort_read.end() ? a->second : sdo_abort::kNoObject);
        } else {
          const auto& v = it->second;
          r[0] = static_cast<uint8_t>(0x43 | ((4 - v.size()) << 2));
          std::copy(v.begin(), v.end(), r + 4);
        }
      } else if ((cs & 0xE0) == 0x80) {
        continue;  // client abort
      } else {
        r[0] = 0x80;
        PutLe32(r + 4, sdo_abort::kCommandSpecifier);
      }
      out.push_back(CanFrame::Make(cob::SdoTx(node), r));
    }
  }
  bool Wrote(uint16_t index, uint8_t sub, const std::vector<uint8_t>& v) const {
    for (const auto& [k, d] : writes)
      if (k == Key{index, sub} && d == v) return true;
    return false;
  }
};

struct Rig {
  explicit Rig(Cia402Options o = {}) : m(2, sdo, send, o, &emcy) {}
  Wire wire;
  int fail_sends = 0;  // the next n frames are refused by the "bus" (bus-off)
  SendFn send = [this](const CanFrame& f) {
    if (fail_sends > 0) {
      --fail_sends;
      throw CanOperationError("test bus: bus-off", "wait for the bus");
    }
    wire.sent.push_back(f);
  };
  SdoClient sdo{2, send};
  EmcyConsumer emcy{2};
  Cia402Master m;
  ScriptedDrive drive;
  std::chrono::nanoseconds t{0};

  void Tick() {
    while (!drive.out.empty()) {
      const CanFrame f = drive.out.front();
      drive.out.pop_front();
      if (!emcy.OnFrame(f) && !sdo.OnFrame(f)) m.OnFrame(f);
    }
    t += 1ms;
    emcy.Step(t);
    m.Step(t);
    sdo.Step(t);
    drive.Take(wire.Take());
  }
  void Ticks(int n) {
    for (int i = 0; i < n; ++i) Tick();
  }
  bool RunWhileBusy(int max = 20000) {
    while (m.busy() && max-- > 0) Tick();
    return !m.busy();
  }
  void Tpdo(uint16_t sw, int32_t pos) {
    uint8_t d[6];
    PutLe16(d, sw);
    PutLe32(d + 2, static_cast<uint32_t>(pos));
    drive.out.push_back(CanFrame::Make(cob::Tpdo1(2), d));
  }
  // RPDO1 frames the master sent since the last call.
  size_t rpdo_read = 0;
  std::vector<CanFrame> NewRpdos() {
    std::vector<CanFrame> v(drive.rpdos.begin() + static_cast<std::ptrdiff_t>(rpdo_read), drive.rpdos.end());
    rpdo_read = drive.rpdos.size();
    return v;
  }
  // Into PDO mode (the fake accepts the whole remap).
  void ConfigurePdo() {
    m.ConfigurePdo();
    ASSERT_TRUE(RunWhileBusy());
    ASSERT_EQ(m.op_state(), Cia402Master::OpState::kDone);
    ASSERT_TRUE(m.pdo_mode());
    drive.sdo_requests.clear();
  }
  // PDO mode, Operation enabled, profile position mode, at `pos`.
  void Enabled(int32_t pos = 0) {
    ConfigurePdo();
    m.ConfigureProfilePosition({1000, 2000, 2000, 5, 10});
    ASSERT_TRUE(RunWhileBusy());
    ASSERT_EQ(m.op_state(), Cia402Master::OpState::kDone);
    Tpdo(0x0237, pos);  // Operation enabled, target reached... no bit 10: 0x0237 = OE + remote
    Tick();
    m.Enable();
    ASSERT_TRUE(RunWhileBusy());
    ASSERT_EQ(m.op_state(), Cia402Master::OpState::kDone);
    NewRpdos();
  }
  template <class E>
  E Error() {
    EXPECT_EQ(m.op_state(), Cia402Master::OpState::kFailed);
    try {
      std::rethrow_exception(m.op_error());
    } catch (const E& e) {
      return e;
    } catch (const std::exception& e) {
      ADD_FAILURE() << "unexpected error: " << e.what();
    }
    throw std::logic_error("no error of the expected type");
  }
};

std::vector<uint8_t> Head(const CanFrame& f, size_t n) { return {f.data.begin(), f.data.begin() + n}; }

// ---- statusword ----

TEST(Statusword, CiA402StateTable) {
  struct Case {
    uint16_t sw;
    DriveState s;
  } cases[] = {
      {0x0000, DriveState::kNotReadyToSwitchOn}, {0x0020, DriveState::kNotReadyToSwitchOn},
      {0x0040, DriveState::kSwitchOnDisabled},   {0x0740, DriveState::kSwitchOnDisabled},
      {0x0260, DriveState::kSwitchOnDisabled},   {0x0021, DriveState::kReadyToSwitchOn},
      {0x0721, DriveState::kReadyToSwitchOn},    {0x0231, DriveState::kReadyToSwitchOn},
      {0x0023, DriveState::kSwitchedOn},         {0x0723, DriveState::kSwitchedOn},
      {0x0027, DriveState::kOperationEnabled},   {0x0737, DriveState::kOperationEnabled},
      {0x3637, DriveState::kOperationEnabled},   {0x0007, DriveState::kQuickStopActive},
      {0x0417, DriveState::kQuickStopActive},    {0x000F, DriveState::kFaultReactionActive},
      {0x002F, DriveState::kFaultReactionActive}, {0x0008, DriveState::kFault},
      {0x0228, DriveState::kFault},              {0x0001, DriveState::kUnknown},
  };
  for (const auto& c : cases) EXPECT_EQ(DecodeStatusword(c.sw), c.s) << std::hex << c.sw;
  EXPECT_EQ(DescribeStatusword(0x0737), "0x0737 (Operation enabled; voltage enabled, remote, target reached)");
  EXPECT_EQ(DescribeControlword(0x003F),
            "0x003F (Enable operation, bit 4 (new set-point / homing start), bit 5 (change set immediately))");
  EXPECT_EQ(DescribeControlword(0x0002), "0x0002 (Quick stop)");
  EXPECT_EQ(DescribeControlword(0x0080), "0x0080 (Fault reset)");
}

// ---- the maxon EPOS trace, byte for byte ----

struct TraceRow {
  uint32_t id;
  std::vector<uint8_t> data;
};

std::vector<TraceRow> ReadTrace() {
  std::ifstream in(test::DataDir() / "canopen_cia402_trace_excerpts" / "machinekit_issue589_maxon_epos_enable.txt");
  EXPECT_TRUE(in) << "trace file missing";
  std::vector<TraceRow> rows;
  const std::regex row(R"(^0x([0-9A-Fa-f]{3}) \| ([0-9A-Fa-f ]+?) \|)");
  std::string line;
  while (std::getline(in, line)) {
    std::smatch m;
    if (std::regex_search(line, m, row)) rows.push_back({static_cast<uint32_t>(std::stoul(m[1], nullptr, 16)),
                                                        Hex(m[2])});
  }
  return rows;
}

TEST(Cia402Master, ReplaysTheMaxonEposEnableTrace) {
  const auto rows = ReadTrace();
  ASSERT_EQ(rows.size(), 9u);  // 7 PDO rows, 2 SDO rows
  Rig rig;
  rig.ConfigurePdo();
  rig.m.Enable();
  size_t i = 0;
  for (; i < 7; ++i) {
    const TraceRow& r = rows[i];
    if (r.id == 0x182) {
      // The drive's statusword, as the 2-byte TPDO of the trace.
      rig.drive.out.push_back(CanFrame::Make(0x182, r.data));
      rig.Ticks(2);
    } else {
      ASSERT_EQ(r.id, 0x202u);
      const auto sent = rig.NewRpdos();
      ASSERT_EQ(sent.size(), 1u) << "row " << i;
      // RPDO1 carries controlword + target; the controlword bytes are the trace's.
      EXPECT_EQ(Head(sent[0], 2), r.data) << "row " << i;
      EXPECT_EQ(sent[0].dlc, 6);
    }
  }
  ASSERT_TRUE(rig.RunWhileBusy(10));
  EXPECT_EQ(rig.m.op_state(), Cia402Master::OpState::kDone);
  EXPECT_EQ(rig.m.status().state(), DriveState::kOperationEnabled);
  EXPECT_TRUE(rig.NewRpdos().empty());

  // The SDO read of the statusword.
  ASSERT_EQ(rows[7].id, 0x602u);
  ASSERT_EQ(rows[8].id, 0x582u);
  rig.drive.od[{0x6041, 0}] = {rows[8].data[4], rows[8].data[5]};
  rig.drive.sdo_requests.clear();
  rig.m.ReadStatus();
  ASSERT_TRUE(rig.RunWhileBusy());
  ASSERT_GE(rig.drive.sdo_requests.size(), 1u);
  EXPECT_EQ(rig.drive.sdo_requests[0], Bytes(CanFrame::Make(0x602, rows[7].data)));
  EXPECT_EQ(rig.m.status().statusword, 0x0737);
  EXPECT_EQ(rig.m.status().state(), DriveState::kOperationEnabled);
}

// ---- enable / fault reset ----

TEST(Cia402Master, FaultResetIsARisingEdgeOfBit7) {
  Rig rig;
  rig.ConfigurePdo();
  rig.drive.out.push_back(F(0x082, "10 73 81 00 00 00 00 00"));  // EMCY 0x7310
  rig.Tpdo(0x0208, 0);  // Fault
  rig.Tick();
  rig.m.Enable();
  rig.Ticks(2);
  auto s = rig.NewRpdos();
  ASSERT_EQ(s.size(), 2u);
  EXPECT_EQ(Head(s[0], 2), Hex("00 00")) << "bit 7 low first";
  EXPECT_EQ(Head(s[1], 2), Hex("80 00")) << "then the rising edge";
  rig.Tpdo(0x0240, 0);  // Switch on disabled
  rig.Ticks(2);
  s = rig.NewRpdos();
  ASSERT_EQ(s.size(), 1u);
  EXPECT_EQ(Head(s[0], 2), Hex("06 00"));
  rig.Tpdo(0x0221, 0);
  rig.Ticks(2);
  EXPECT_EQ(Head(rig.NewRpdos().at(0), 2), Hex("07 00"));
  rig.Tpdo(0x0223, 0);
  rig.Ticks(2);
  EXPECT_EQ(Head(rig.NewRpdos().at(0), 2), Hex("0F 00"));
  rig.Tpdo(0x0237, 0);
  ASSERT_TRUE(rig.RunWhileBusy(5));
  EXPECT_EQ(rig.m.op_state(), Cia402Master::OpState::kDone);
}

TEST(Cia402Master, PersistentFaultIsATypedErrorWithTheEmcy) {
  Cia402Options o;
  o.state_timeout = 200ms;
  Rig rig(o);
  rig.ConfigurePdo();
  rig.drive.out.push_back(F(0x082, "20 32 05 00 00 00 00 00"));  // EMCY 0x3220 under-voltage
  rig.Tpdo(0x0208, 0);
  rig.Tick();
  rig.m.Enable();
  ASSERT_TRUE(rig.RunWhileBusy(1000));
  const auto e = rig.Error<DriveFaultError>();
  EXPECT_EQ(e.emcy_code(), 0x3220);
  EXPECT_NE(std::string(e.what()).find("DC link under-voltage"), std::string::npos) << e.what();
  EXPECT_NE(std::string(e.what()).find("did not clear"), std::string::npos) << e.what();
  // One reset: one rising edge of bit 7 (00 then 80). RPDO1 is sent again while the drive does not
  // answer (pdo_resend_interval), as it is: the same level, no new edge.
  int edges = 0;
  uint16_t prev = 0;
  const auto sent = rig.NewRpdos();
  for (const auto& f : sent) {
    const uint16_t cw = GetLe16(f.data.data());
    if ((cw & 0x80) && !(prev & 0x80)) ++edges;
    prev = cw;
  }
  EXPECT_EQ(edges, 1) << "one reset, not more";
  ASSERT_GE(sent.size(), 2u);
  EXPECT_EQ(GetLe16(sent[0].data.data()), 0x00);
  EXPECT_EQ(GetLe16(sent[1].data.data()), 0x80);
}

TEST(Cia402Master, RefusedEnableIsATypedErrorAfterTheStateTimeout) {
  Cia402Options o;
  o.state_timeout = 100ms;
  Rig rig(o);
  rig.ConfigurePdo();
  rig.Tpdo(0x0223, 0);  // Switched on, and it stays there
  rig.Tick();
  rig.m.Enable();
  rig.Ticks(2);
  EXPECT_EQ(Head(rig.NewRpdos().at(0), 2), Hex("0F 00"));
  rig.Ticks(50);
  EXPECT_TRUE(rig.m.busy());
  ASSERT_TRUE(rig.RunWhileBusy(100));
  const auto e = rig.Error<DriveStateError>();
  EXPECT_NE(std::string(e.what()).find("stayed in 'Switched on'"), std::string::npos) << e.what();
  EXPECT_NE(std::string(e.what()).find("Enable operation"), std::string::npos) << e.what();
  EXPECT_EQ(e.statusword(), 0x0223);
  EXPECT_FALSE(e.hint().empty());
}

// ---- the set-point handshake ----

TEST(Cia402Master, SetPointHandshakeOrderingAndNoStaleTargetReached) {
  Rig rig;
  rig.Enabled(0);
  rig.Tpdo(0x0637, 0);  // at rest, target reached (of the previous move)
  rig.Tick();
  rig.m.Move(10240, 5, 5s);
  rig.Ticks(2);
  auto s = rig.NewRpdos();
  ASSERT_EQ(s.size(), 2u);
  // 1. target with bit 4 low; 2. the rising edge of bit 4 with bit 5 (change set immediately).
  EXPECT_EQ(Bytes(s[0]), "2F 00 00 28 00 00");
  EXPECT_EQ(Bytes(s[1]), "3F 00 00 28 00 00");
  // A stale "target reached" without the acknowledge changes nothing.
  rig.Tpdo(0x0637, 0);
  rig.Ticks(3);
  EXPECT_TRUE(rig.NewRpdos().empty());
  EXPECT_FALSE(rig.m.setpoint_acknowledged());
  // The acknowledge (bit 12), still with the old bit 10: bit 4 is cleared, nothing is done yet.
  rig.Tpdo(0x1637, 0);
  rig.Ticks(2);
  s = rig.NewRpdos();
  ASSERT_EQ(s.size(), 1u);
  EXPECT_EQ(Bytes(s[0]), "2F 00 00 28 00 00");
  EXPECT_TRUE(rig.m.setpoint_acknowledged());
  EXPECT_TRUE(rig.m.busy()) << "the bit 10 in the acknowledging statusword is not this set-point's";
  // Bit 12 drops, bit 10 still from before (position far from the target): not accepted.
  rig.Tpdo(0x0637, 12);
  rig.Ticks(3);
  EXPECT_TRUE(rig.m.busy()) << "bit 10 with the position outside the window is stale";
  // Moving: bit 10 clear.
  rig.Tpdo(0x0237, 5000);
  rig.Ticks(3);
  EXPECT_TRUE(rig.m.busy());
  // Settled on the target.
  rig.Tpdo(0x0637, 10238);
  ASSERT_TRUE(rig.RunWhileBusy(3));
  EXPECT_EQ(rig.m.op_state(), Cia402Master::OpState::kDone);
  EXPECT_EQ(rig.m.status().position, 10238);
  EXPECT_TRUE(rig.NewRpdos().empty());
}

TEST(Cia402Master, MoveWaitsForTheOldAcknowledgeToClear) {
  Rig rig;
  rig.Enabled(0);
  rig.Tpdo(0x1237, 0);  // bit 12 still set
  rig.Tick();
  rig.m.Move(100, 5, 5s);
  rig.Ticks(5);
  EXPECT_TRUE(rig.NewRpdos().empty()) << "no set-point while bit 12 is set";
  rig.Tpdo(0x0237, 0);
  rig.Ticks(2);
  EXPECT_EQ(rig.NewRpdos().size(), 2u);
}

TEST(Cia402Master, FollowingErrorDuringAMoveIsTyped) {
  Rig rig;
  rig.Enabled(0);
  rig.m.Move(10240, 5, 5s);
  rig.Ticks(2);
  rig.Tpdo(0x1237, 0);
  rig.Ticks(2);
  rig.drive.out.push_back(F(0x082, "11 86 21 00 00 00 00 00"));
  rig.Tpdo(0x2237, 3000);  // bit 13
  ASSERT_TRUE(rig.RunWhileBusy(3));
  const auto e = rig.Error<FollowingError>();
  EXPECT_EQ(e.statusword(), 0x2237);
  EXPECT_EQ(e.emcy_code(), 0x8611);
  EXPECT_NE(std::string(e.what()).find("following error"), std::string::npos);
}

TEST(Cia402Master, InternalLimitDuringAMoveIsTyped) {
  Rig rig;
  rig.Enabled(0);
  rig.m.Move(10240, 5, 5s);
  rig.Ticks(2);
  rig.Tpdo(0x1237, 0);
  rig.Ticks(2);
  rig.Tpdo(0x0A37, 100);  // bit 11
  ASSERT_TRUE(rig.RunWhileBusy(3));
  EXPECT_EQ(rig.Error<DriveLimitError>().statusword(), 0x0A37);
}

TEST(Cia402Master, FaultDuringAMoveIsTypedWithTheEmcy) {
  Rig rig;
  rig.Enabled(0);
  rig.m.Move(10240, 5, 5s);
  rig.Ticks(2);
  rig.Tpdo(0x1237, 0);
  rig.Ticks(2);
  rig.drive.out.push_back(F(0x082, "10 23 03 00 00 00 00 00"));  // 0x2310 over-current
  rig.Tpdo(0x0218, 4000);
  ASSERT_TRUE(rig.RunWhileBusy(3));
  const auto e = rig.Error<DriveFaultError>();
  EXPECT_EQ(e.emcy_code(), 0x2310);
  EXPECT_NE(std::string(e.what()).find("over-current"), std::string::npos);
}

TEST(Cia402Master, NoTargetReachedIsAMotionTimeout) {
  Rig rig;
  rig.Enabled(0);
  rig.m.Move(10240, 5, 500ms);
  rig.Ticks(2);
  rig.Tpdo(0x1237, 0);
  rig.Ticks(2);
  rig.Tpdo(0x0237, 4000);  // stalled at 4000
  rig.Ticks(400);
  EXPECT_TRUE(rig.m.busy());
  ASSERT_TRUE(rig.RunWhileBusy(200));
  const auto e = rig.Error<MotionTimeoutError>();
  EXPECT_NE(std::string(e.what()).find("4000"), std::string::npos) << e.what();
}

TEST(Cia402Master, MissingAcknowledgeIsATypedError) {
  Cia402Options o;
  o.setpoint_ack_timeout = 50ms;
  Rig rig(o);
  rig.Enabled(0);
  rig.m.Move(10240, 5, 5s);
  ASSERT_TRUE(rig.RunWhileBusy(100));
  const auto e = rig.Error<DriveStateError>();
  EXPECT_NE(std::string(e.what()).find("acknowledge"), std::string::npos);
}

TEST(Cia402Master, MoveWhenNotEnabledIsRefused) {
  Rig rig;
  rig.ConfigurePdo();
  rig.Tpdo(0x0240, 0);
  rig.Tick();
  rig.m.Move(10, 5, 1s);
  ASSERT_TRUE(rig.RunWhileBusy(10));
  rig.Error<DriveStateError>();
  EXPECT_TRUE(rig.NewRpdos().empty());
  EXPECT_THROW(
      {
        rig.m.Enable();
        rig.m.Enable();
      },
      std::logic_error);
}

// ---- PDO fallback ----

TEST(Cia402Master, RefusedMappingFallsBackToSdoOnlyMode) {
  for (uint32_t code : {sdo_abort::kCannotMap, sdo_abort::kReadOnly}) {
    Rig rig;
    rig.drive.abort_write[{0x1600, 1}] = code;
    rig.m.ConfigurePdo();
    ASSERT_TRUE(rig.RunWhileBusy());
    ASSERT_EQ(rig.m.op_state(), Cia402Master::OpState::kDone);
    EXPECT_FALSE(rig.m.pdo_mode());
    EXPECT_NE(rig.m.fallback_reason().find(SdoAbortText(code)), std::string::npos) << rig.m.fallback_reason();
    // The RPDO is left disabled.
    EXPECT_TRUE(rig.drive.Wrote(0x1400, 1, SdoBytesU32(0x80000202)));
  }
}

TEST(Cia402Master, SdoOnlyModeEnablesAndMovesBySdo) {
  Rig rig;
  rig.drive.abort_write[{0x1A00, 1}] = sdo_abort::kCannotMap;
  // The fake's state machine, driven by SDO writes of the controlword.
  rig.drive.SetStatus(0x0250);
  rig.drive.on_controlword = [&](uint16_t cw) {
    auto& d = rig.drive;
    if (cw == 0x06) d.SetStatus(0x0231);
    if (cw == 0x07) d.SetStatus(0x0233);
    if (cw == 0x0F) d.SetStatus(0x0637);
    if (cw == 0x3F) d.SetStatus(0x1237);  // acknowledge
    if (cw == 0x2F) {
      d.SetStatus(0x0637);
      d.od[{0x6064, 0}] = d.od[{0x607A, 0}];  // instantly there
    }
  };
  rig.m.ConfigurePdo();
  ASSERT_TRUE(rig.RunWhileBusy());
  ASSERT_FALSE(rig.m.pdo_mode());
  rig.drive.sdo_requests.clear();
  rig.m.Enable();
  ASSERT_TRUE(rig.RunWhileBusy());
  ASSERT_EQ(rig.m.op_state(), Cia402Master::OpState::kDone);
  EXPECT_TRUE(rig.drive.Wrote(0x6040, 0, SdoBytesU16(0x06)));
  EXPECT_TRUE(rig.drive.Wrote(0x6040, 0, SdoBytesU16(0x07)));
  EXPECT_TRUE(rig.drive.Wrote(0x6040, 0, SdoBytesU16(0x0F)));
  bool polled_sw = false, polled_pos = false, wrote_shutdown = false;
  for (const auto& r : rig.drive.sdo_requests) {
    polled_sw |= r == "40 41 60 00 00 00 00 00";
    polled_pos |= r == "40 64 60 00 00 00 00 00";
    wrote_shutdown |= r == "2B 40 60 00 06 00 00 00";
  }
  EXPECT_TRUE(polled_sw && polled_pos && wrote_shutdown);
  rig.m.Move(-20480, 5, 5s);
  ASSERT_TRUE(rig.RunWhileBusy());
  ASSERT_EQ(rig.m.op_state(), Cia402Master::OpState::kDone);
  EXPECT_EQ(rig.m.status().position, -20480);
  EXPECT_TRUE(rig.drive.Wrote(0x607A, 0, SdoBytesI32(-20480)));
  EXPECT_TRUE(rig.drive.rpdos.empty()) << "no PDO in SDO-only mode";
}

TEST(Cia402Master, MappingTimeoutIsAnErrorNotAFallback) {
  Rig rig;
  rig.drive.silent = true;
  rig.m.ConfigurePdo();
  ASSERT_TRUE(rig.RunWhileBusy());
  rig.Error<SdoTimeoutError>();
  EXPECT_FALSE(rig.m.pdo_mode());
}

// ---- homing ----

TEST(Cia402Master, HomingFallsBackFromMethod37To35) {
  Rig rig;
  rig.Enabled(777);
  rig.drive.abort_write[{0x6098, 0}] = sdo_abort::kInvalidValue;
  rig.drive.sdo_requests.clear();
  rig.m.Home(37, 35, 5s);
  // Requests: 0x6060 = 6, read 0x6061, 0x6098 = 37 (refused). Then accept 35.
  for (int i = 0; i < 50 && rig.drive.sdo_requests.size() < 3; ++i) rig.Tick();
  ASSERT_EQ(rig.drive.sdo_requests.at(2), "2F 98 60 00 25 00 00 00");
  rig.drive.abort_write.clear();
  rig.Ticks(10);
  auto s = rig.NewRpdos();
  ASSERT_EQ(s.size(), 1u);
  EXPECT_EQ(Head(s[0], 2), Hex("1F 00")) << "homing start: bit 4";
  EXPECT_TRUE(rig.drive.Wrote(0x6060, 0, SdoBytesI8(6)));
  EXPECT_TRUE(rig.drive.Wrote(0x6098, 0, SdoBytesI8(35)));
  EXPECT_FALSE(rig.drive.Wrote(0x6098, 0, SdoBytesI8(37)));
  rig.drive.od[{0x6064, 0}] = SdoBytesI32(0);
  rig.Tpdo(0x1637, 0);  // bits 10 and 12: homing attained
  ASSERT_TRUE(rig.RunWhileBusy());
  ASSERT_EQ(rig.m.op_state(), Cia402Master::OpState::kDone);
  EXPECT_EQ(Head(rig.NewRpdos().at(0), 2), Hex("0F 00"));
  EXPECT_EQ(rig.m.homing_method_used(), 35);
  EXPECT_EQ(rig.m.mode(), kModeProfilePosition);
  EXPECT_EQ(rig.m.status().position, 0);
}

TEST(Cia402Master, HomingErrorIsTyped) {
  Rig rig;
  rig.Enabled(0);
  rig.m.Home(37, 35, 5s);
  rig.Ticks(20);
  rig.Tpdo(0x2237, 0);  // bit 13 in homing mode
  ASSERT_TRUE(rig.RunWhileBusy());
  rig.Error<HomingError>();
}

// ---- halt ----

TEST(Cia402Master, HaltPreemptsAMoveWithQuickStopThenDisable) {
  Rig rig;
  rig.Enabled(0);
  rig.m.Move(10240, 5, 5s);
  rig.Ticks(2);
  rig.NewRpdos();
  rig.m.Halt();
  rig.Ticks(2);
  auto s = rig.NewRpdos();
  ASSERT_EQ(s.size(), 1u);
  EXPECT_EQ(Head(s[0], 2), Hex("02 00"));
  rig.Tpdo(0x0217, 3000);  // quick stop active, still moving
  rig.Ticks(3);
  EXPECT_TRUE(rig.NewRpdos().empty());
  rig.Tpdo(0x0617, 3100);  // quick stop active, stopped (bit 10)
  rig.Ticks(2);
  s = rig.NewRpdos();
  ASSERT_EQ(s.size(), 1u);
  EXPECT_EQ(Head(s[0], 2), Hex("00 00"));
  rig.Tpdo(0x0250, 3100);
  ASSERT_TRUE(rig.RunWhileBusy(3));
  EXPECT_EQ(rig.m.op_state(), Cia402Master::OpState::kDone);
}

TEST(Cia402Master, UnconfirmedHaltRetriesBothCommandsAndSaysSo) {
  Cia402Options o;
  o.quick_stop_timeout = 40ms;
  o.halt_timeout = 100ms;
  o.halt_resend_period = 10ms;
  o.halt_sdo_probe_after = 15ms;
  Rig rig(o);
  rig.Enabled(0);
  rig.drive.silent = true;  // neither TPDOs nor SDO answers
  rig.m.Halt();
  ASSERT_TRUE(rig.RunWhileBusy(300));
  const auto e = rig.Error<DriveStateError>();
  EXPECT_NE(std::string(e.what()).find("could not confirm the stop \u2014 cut the power"), std::string::npos) << e.what();
  const HaltReport& r = rig.m.halt_report();
  EXPECT_FALSE(r.MotorStopped());
  EXPECT_GE(r.quick_stop.attempts, 3) << "the quick stop is retried";
  EXPECT_GE(r.disable_voltage.attempts, 3) << "disable voltage is sent although the quick stop was not confirmed";
  EXPECT_FALSE(r.quick_stop.confirmed);
  EXPECT_FALSE(r.disable_voltage.confirmed);
  auto s = rig.NewRpdos();
  ASSERT_GE(s.size(), 6u);
  EXPECT_EQ(Head(s.front(), 2), Hex("02 00"));
  EXPECT_EQ(Head(s.back(), 2), Hex("00 00"));
  // Without a statusword the halt also tried the SDO path (unanswered here).
  int sdo_writes = 0;
  for (const auto& f : rig.wire.sent)
    if (f.id == 0x602 && testutil::Bytes(f).rfind("2B 40 60 00", 0) == 0) ++sdo_writes;
  EXPECT_GE(sdo_writes, 1);
}

TEST(Cia402Master, HaltReportSaysWhatTheDriveConfirmed) {
  Rig rig;
  rig.Enabled(0);
  rig.m.Halt();
  rig.Ticks(2);
  rig.Tpdo(0x0617, 100);  // quick stop active at standstill
  rig.Ticks(3);
  rig.Tpdo(0x0650, 100);  // switch on disabled
  ASSERT_TRUE(rig.RunWhileBusy(50));
  ASSERT_EQ(rig.m.op_state(), Cia402Master::OpState::kDone);
  const HaltReport& r = rig.m.halt_report();
  EXPECT_TRUE(r.pdo);
  EXPECT_TRUE(r.quick_stop.confirmed);
  EXPECT_EQ(r.quick_stop.statusword, 0x0617);
  EXPECT_TRUE(r.disable_voltage.confirmed);
  EXPECT_EQ(r.disable_voltage.statusword, 0x0650);
  EXPECT_TRUE(r.MotorStopped());
  EXPECT_TRUE(r.PowerOff());
  EXPECT_EQ(r.Summary().rfind("motor stopped", 0), 0u) << r.Summary();
  EXPECT_NE(r.Summary().find("Switch on disabled"), std::string::npos) << r.Summary();
}

// Issue #20 defect 1: in SDO-only mode a failing status poll used to fail the halt before the
// quick stop went out. Now the first SDO request after Halt() is the quick stop write, a failing
// poll does not stop anything, and disable voltage follows.
TEST(Cia402Master, SdoOnlyHaltIsNotBlockedByAFailingPoll) {
  Cia402Options o;
  o.use_pdo = false;
  Rig rig(o);
  uint16_t state = 0x0237;  // Operation enabled
  rig.drive.on_controlword = [&](uint16_t cw) {
    if (cw == 0x0002) state = 0x0617;  // quick stop active, at standstill
    if (cw == 0x0000) state = 0x0650;  // switch on disabled
    rig.drive.SetStatus(state);
  };
  rig.drive.SetStatus(state);
  rig.m.ConfigurePdo();
  ASSERT_TRUE(rig.RunWhileBusy());
  rig.Ticks(30);  // polls run
  rig.drive.abort_read[{0x6064, 0}] = sdo_abort::kHardware;  // the position poll fails from now on
  rig.Ticks(30);
  EXPECT_TRUE(rig.m.TakeBackgroundError()) << "the poll failed";
  rig.drive.sdo_requests.clear();
  rig.m.Halt();
  ASSERT_TRUE(rig.RunWhileBusy(2000));
  ASSERT_FALSE(rig.drive.sdo_requests.empty());
  EXPECT_EQ(rig.drive.sdo_requests.front(), "2B 40 60 00 02 00 00 00") << "the quick stop goes first";
  EXPECT_TRUE(rig.drive.Wrote(0x6040, 0, SdoBytesU16(0x0000))) << "disable voltage follows";
  EXPECT_EQ(rig.m.op_state(), Cia402Master::OpState::kDone);
  const HaltReport& r = rig.m.halt_report();
  EXPECT_FALSE(r.pdo);
  EXPECT_TRUE(r.quick_stop.confirmed);
  EXPECT_EQ(r.quick_stop.sdo_accepted, 1);
  EXPECT_TRUE(r.disable_voltage.confirmed);
  EXPECT_EQ(r.disable_voltage.statusword, 0x0650);
  for (const auto& rq : rig.drive.sdo_requests) EXPECT_NE(rq.substr(0, 8), "40 64 60") << "no position poll in the halt";
}

// The same when the drive stops answering: each command is retried until the deadline.
TEST(Cia402Master, SdoOnlyHaltRetriesWritesThatTimeOut) {
  Cia402Options o;
  o.use_pdo = false;
  o.quick_stop_timeout = 1000ms;
  o.halt_timeout = 3000ms;
  Rig rig(o);
  rig.m.ConfigurePdo();
  ASSERT_TRUE(rig.RunWhileBusy());
  rig.drive.silent = true;
  rig.m.Halt();
  ASSERT_TRUE(rig.RunWhileBusy(5000));
  const HaltReport& r = rig.m.halt_report();
  EXPECT_FALSE(r.MotorStopped());
  EXPECT_GE(r.quick_stop.attempts, 1);
  EXPECT_GE(r.disable_voltage.attempts, 2);
  EXPECT_NE(r.quick_stop.last_error.find("no SDO response"), std::string::npos) << r.quick_stop.last_error;
  int qs = 0, dv = 0;
  for (const auto& f : rig.wire.sent) {
    if (testutil::Bytes(f) == "2B 40 60 00 02 00 00 00") ++qs;
    if (testutil::Bytes(f) == "2B 40 60 00 00 00 00 00") ++dv;
  }
  EXPECT_GE(qs, 2) << "the SDO client's own retry";
  EXPECT_GE(dv, 2);
}

// #22 defect 1: frames the bus refuses (bus-off) are retried until the bus takes them.
TEST(Cia402Master, HaltRetriesFramesTheBusRefuses) {
  Cia402Options o;
  o.halt_resend_period = 20ms;
  Rig rig(o);
  rig.Enabled(0);
  rig.fail_sends = 1000000;  // bus-off
  rig.m.Halt();
  rig.Ticks(300);
  EXPECT_TRUE(rig.m.busy()) << "the halt goes on while the bus is off";
  EXPECT_TRUE(rig.NewRpdos().empty());
  rig.fail_sends = 0;  // the bus recovers at 300 ms
  rig.Ticks(25);
  auto s = rig.NewRpdos();
  ASSERT_FALSE(s.empty());
  EXPECT_EQ(Head(s.front(), 2), Hex("02 00"));
  rig.Tpdo(0x0650, 0);
  ASSERT_TRUE(rig.RunWhileBusy(100));
  const HaltReport& r = rig.m.halt_report();
  EXPECT_TRUE(r.MotorStopped());
  EXPECT_GT(r.quick_stop.attempts, r.quick_stop.sent);
  EXPECT_NE(r.bus_error.find("bus-off"), std::string::npos);
  EXPECT_NE(r.quick_stop.Describe().find("on the bus"), std::string::npos);
}

// PDO mode, but no statusword comes (the drive left NMT operational): after
// halt_sdo_probe_after the halt writes the controlword and reads the statusword by SDO.
TEST(Cia402Master, PdoHaltFallsBackToSdoWhenNoStatuswordComes) {
  Rig rig;
  rig.Enabled(0);
  uint16_t state = 0x0237;
  rig.drive.on_controlword = [&](uint16_t cw) {
    if (cw == 0x0002) state = 0x0617;
    if (cw == 0x0000) state = 0x0650;
    rig.drive.SetStatus(state);
  };
  rig.drive.SetStatus(state);
  rig.drive.sdo_requests.clear();
  rig.m.Halt();
  ASSERT_TRUE(rig.RunWhileBusy(3000));
  EXPECT_EQ(rig.m.op_state(), Cia402Master::OpState::kDone);
  EXPECT_TRUE(rig.drive.Wrote(0x6040, 0, SdoBytesU16(0x0002)));
  EXPECT_TRUE(rig.drive.Wrote(0x6040, 0, SdoBytesU16(0x0000)));
  EXPECT_TRUE(rig.m.halt_report().disable_voltage.confirmed);
  EXPECT_GE(rig.m.halt_report().sdo_reads, 2);
}

}  // namespace
}  // namespace ngarig::fw
