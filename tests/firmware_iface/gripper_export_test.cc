// The gripper protocol: checksums, ids, the DBC file against the C++ signal table and encoder
// (a small independent DBC parser, so firmware_iface/gripper.dbc and the code cannot drift),
// quantisation, every message's round trip and rejection of bad frames, the JSON-lines form,
// and the sender's timeouts against a silent bus. The transfer against the simulated receiver
// is in tests/sim/sim_gripper_test.cc.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "ngarig/firmware_iface/error.h"
#include "ngarig/firmware_iface/gripper_export.h"
#include "ngarig/test/support.h"

namespace ngarig::fw {
namespace {

using namespace std::chrono_literals;
namespace gp = gripper;

// ---- a small DBC reader (BO_ and SG_ lines only) ------------------------------------------------

struct DbcSignal {
  std::string name;
  int start = 0, length = 0;
  bool intel = true, is_signed = false;
  double scale = 1, offset = 0, min = 0, max = 0;
  std::string unit;
};
struct DbcMessage {
  uint32_t id = 0;
  std::string name, sender;
  int dlc = 0;
  std::vector<DbcSignal> signals;
};

std::vector<DbcMessage> ReadDbc(const std::string& path) {
  std::ifstream f(path);
  EXPECT_TRUE(f.good()) << "cannot read " << path;
  const std::regex bo(R"(^BO_ (\d+) (\w+): (\d+) (\w+)\s*$)");
  const std::regex sg(
      R"re(^ SG_ (\w+) : (\d+)\|(\d+)@([01])([+-]) \(([-+0-9.eE]+),([-+0-9.eE]+)\) \[([-+0-9.eE]+)\|([-+0-9.eE]+)\] "([^"]*)" (\w+(,\w+)*)\s*$)re");
  std::vector<DbcMessage> out;
  std::string line;
  int n = 0;
  while (std::getline(f, line)) {
    ++n;
    std::smatch m;
    if (line.rfind("BO_ ", 0) == 0) {
      EXPECT_TRUE(std::regex_match(line, m, bo)) << "line " << n << " is not a BO_ line: " << line;
      if (m.empty()) continue;
      out.push_back({static_cast<uint32_t>(std::stoul(m[1])), m[2], m[4], std::stoi(m[3]), {}});
    } else if (line.rfind(" SG_ ", 0) == 0) {
      EXPECT_TRUE(std::regex_match(line, m, sg)) << "line " << n << " is not an SG_ line: " << line;
      EXPECT_FALSE(out.empty()) << "SG_ before any BO_ at line " << n;
      if (m.empty() || out.empty()) continue;
      DbcSignal s{m[1], std::stoi(m[2]), std::stoi(m[3]), m[4] == "1", m[5] == "-", std::stod(m[6]), std::stod(m[7]),
                  std::stod(m[8]), std::stod(m[9]), m[10]};
      out.back().signals.push_back(s);
    }
  }
  return out;
}

// Independent Intel-order extraction (DBC semantics: bit `start` is the LSB, counting bit 0 =
// byte 0 bit 0).
double DbcPhysical(const DbcSignal& s, const std::array<uint8_t, 8>& d) {
  uint64_t raw = 0;
  for (int b = 0; b < s.length; ++b) {
    const int bit = s.start + b;
    if ((d[static_cast<size_t>(bit / 8)] >> (bit % 8)) & 1U) raw |= uint64_t{1} << b;
  }
  int64_t v = static_cast<int64_t>(raw);
  if (s.is_signed && ((raw >> (s.length - 1)) & 1U)) v -= int64_t{1} << s.length;
  return static_cast<double>(v) * s.scale + s.offset;
}

const DbcSignal& Find(const DbcMessage& m, const std::string& name) {
  for (const auto& s : m.signals)
    if (s.name == name) return s;
  throw std::runtime_error("DBC message " + m.name + " has no signal " + name);
}

AxisRecord RandomAxis(std::mt19937_64& rng, int rank) {
  std::uniform_real_distribution<double> pos(-1.5, 1.5), u(-1, 1), unit01(0, 1);
  AxisRecord r;
  r.rank = rank;
  for (auto& p : r.position_m) p = pos(rng);
  std::array<double, 3> a{u(rng), u(rng), u(rng)}, b{u(rng), u(rng), u(rng)};
  auto norm = [](std::array<double, 3>& v) {
    const double n = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    for (auto& c : v) c /= n;
  };
  norm(a);
  norm(b);
  r.axis = a;
  r.approach = b;
  r.width_m = 0.2 * unit01(rng);
  r.score_m2 = 0.05 * unit01(rng);
  r.eigen_gap = unit01(rng);
  r.segment_length_m = 0.3 * unit01(rng);
  r.worst_contact_angle_deg = 180 * unit01(rng);
  r.ill_defined = unit01(rng) < 0.5;
  r.passed = unit01(rng) < 0.5;
  r.contacts_found = unit01(rng) < 0.5;
  r.force_closure = unit01(rng) < 0.5;
  r.width_ok = unit01(rng) < 0.5;
  r.plate_clear = unit01(rng) < 0.5;
  r.epsilon = 0.3 * unit01(rng);
  r.rank_weight = 0.5 + 0.5 * unit01(rng);
  return r;
}

GripperPanel RandomPanel(int n, uint64_t salt) {
  auto rng = test::Rng(salt);
  GripperPanel p;
  for (int i = 0; i < n; ++i) p.axes.push_back(RandomAxis(rng, i + 1));
  return p;
}

// ---- checksums and ids --------------------------------------------------------------------------

TEST(GripperProtocol, ChecksumsMatchTheirCatalogueCheckValues) {
  const std::string check = "123456789";
  const std::vector<uint8_t> b(check.begin(), check.end());
  EXPECT_EQ(gp::Crc8(b), 0x4B);    // CRC-8/SAE-J1850
  EXPECT_EQ(gp::Crc16(b), 0x29B1); // CRC-16/CCITT-FALSE
}

TEST(GripperProtocol, IdsStayInTheBlockClearOfCanopen) {
  for (int m = 0; m < gp::kMessageCount; ++m)
    for (int node = 1; node <= gp::kMaxNode; ++node) {
      const uint32_t id = gp::CanId(static_cast<gp::Msg>(m), node);
      EXPECT_GE(id, gp::kIdBlockFirst);
      EXPECT_LE(id, gp::kIdBlockLast);
      // CiA 301 predefined connection set and restricted ids.
      EXPECT_FALSE(id <= 0x7F) << std::hex << id;
      EXPECT_FALSE(id >= 0x80 && id <= 0x100) << std::hex << id;   // SYNC, EMCY, TIME
      EXPECT_FALSE(id >= 0x181 && id <= 0x57F) << std::hex << id;  // PDOs
      EXPECT_FALSE(id >= 0x581 && id <= 0x67F) << std::hex << id;  // SDO
      EXPECT_FALSE(id >= 0x6E0) << std::hex << id;                 // restricted, heartbeat, LSS
      const auto back = gp::ParseId(id);
      ASSERT_TRUE(back);
      EXPECT_EQ(static_cast<int>(back->first), m);
      EXPECT_EQ(back->second, node);
    }
  EXPECT_FALSE(gp::ParseId(0x67F));
  EXPECT_FALSE(gp::ParseId(0x6D8));  // reserved message 11
  EXPECT_FALSE(gp::ParseId(0x701));
  EXPECT_THROW(gp::CanId(gp::Msg::kPanelAck, 0), InputError);
  EXPECT_THROW(gp::CanId(gp::Msg::kPanelAck, 9), InputError);
}

// ---- the DBC file against the code --------------------------------------------------------------

TEST(GripperDbc, EveryMessageAndSignalMatchesTheCode) {
  const auto dbc = ReadDbc(NGARIG_GRIPPER_DBC);
  ASSERT_EQ(dbc.size(), gp::Messages().size());
  for (const gp::MessageSpec& spec : gp::Messages()) {
    SCOPED_TRACE(std::string(spec.name));
    const DbcMessage* m = nullptr;
    for (const auto& d : dbc)
      if (d.name == spec.name) m = &d;
    ASSERT_NE(m, nullptr) << "missing from gripper.dbc";
    EXPECT_EQ(m->id, gp::CanId(spec.msg, 1));
    EXPECT_EQ(m->dlc, 8);
    EXPECT_EQ(m->sender, spec.sender);
    ASSERT_EQ(m->signals.size(), spec.signals.size());
    uint64_t used = 0;
    for (const gp::SignalSpec& s : spec.signals) {
      SCOPED_TRACE(std::string(s.name));
      const DbcSignal& d = Find(*m, std::string(s.name));
      EXPECT_TRUE(d.intel);
      EXPECT_EQ(d.start, s.start_bit);
      EXPECT_EQ(d.length, s.length);
      EXPECT_EQ(d.is_signed, s.is_signed);
      EXPECT_NEAR(d.scale, s.scale, 1e-12 * std::abs(s.scale));
      EXPECT_EQ(d.offset, s.offset);
      EXPECT_NEAR(d.min, s.min, 1e-9);
      EXPECT_NEAR(d.max, s.max, 1e-9);
      EXPECT_EQ(d.unit, s.unit);
      ASSERT_LE(s.start_bit + s.length, 64);
      const uint64_t mask = (s.length == 64 ? ~uint64_t{0} : ((uint64_t{1} << s.length) - 1)) << s.start_bit;
      EXPECT_EQ(used & mask, 0U) << "overlaps another signal";
      used |= mask;
    }
    const DbcSignal& crc = Find(*m, "Crc");
    EXPECT_EQ(crc.start, 56);
    EXPECT_EQ(crc.length, 8);
  }
}

TEST(GripperDbc, DecodingEncoderOutputWithTheDbcGivesTheRecord) {
  const auto dbc = ReadDbc(NGARIG_GRIPPER_DBC);
  auto msg = [&](const std::string& name) -> const DbcMessage& {
    for (const auto& d : dbc)
      if (d.name == name) return d;
    throw std::runtime_error("no " + name);
  };
  const GripperPanel panel = RandomPanel(20, 1);
  const auto frames = gp::EncodeTransfer(panel, 1, 0x5A);
  ASSERT_EQ(frames.size(), 122U);  // 2 + 6 x 20
  for (size_t i = 0; i < panel.axes.size(); ++i) {
    const AxisRecord& r = panel.axes[i];
    auto f = [&](int part) -> const CanFrame& { return frames[1 + 6 * i + static_cast<size_t>(part)]; };
    auto phys = [&](int part, const char* m, const char* s) { return DbcPhysical(Find(msg(m), s), f(part).data); };
    const char* names[] = {"AXIS_POSITION", "AXIS_DIRECTION", "AXIS_APPROACH", "AXIS_QUALITY", "AXIS_CHECKS", "AXIS_GRASP"};
    for (int p = 0; p < 6; ++p) {
      EXPECT_EQ(f(p).id, msg(names[p]).id);
      EXPECT_EQ(phys(p, "AXIS_POSITION", "Seq"), static_cast<double>((1 + 6 * i + static_cast<size_t>(p)) & 0xFF));
    }
    EXPECT_NEAR(phys(5, "AXIS_GRASP", "Epsilon"), r.epsilon, 0.5 / 65535 + 1e-12);
    EXPECT_NEAR(phys(5, "AXIS_GRASP", "RankWeight"), r.rank_weight, 0.5e-4 + 1e-12);
    const char* xyz[] = {"X", "Y", "Z"};
    for (size_t c = 0; c < 3; ++c) {
      EXPECT_NEAR(phys(0, "AXIS_POSITION", (std::string("Position") + xyz[c]).c_str()), r.position_m[c], 0.5e-4 + 1e-12);
      EXPECT_NEAR(phys(1, "AXIS_DIRECTION", (std::string("Axis") + xyz[c]).c_str()), r.axis[c], 0.5 / 32767 + 1e-12);
      EXPECT_NEAR(phys(2, "AXIS_APPROACH", (std::string("Approach") + xyz[c]).c_str()), r.approach[c],
                  0.5 / 32767 + 1e-12);
    }
    EXPECT_EQ(phys(3, "AXIS_QUALITY", "Rank"), r.rank);
    EXPECT_NEAR(phys(3, "AXIS_QUALITY", "Width"), r.width_m, 0.5e-4 + 1e-12);
    EXPECT_NEAR(phys(3, "AXIS_QUALITY", "Score"), r.score_m2, 0.5e-6 + 1e-12);
    EXPECT_NEAR(phys(4, "AXIS_CHECKS", "EigenGap"), r.eigen_gap, 0.5e-4 + 1e-12);
    EXPECT_NEAR(phys(4, "AXIS_CHECKS", "WorstContactAngle"), r.worst_contact_angle_deg, 0.025 + 1e-9);
    EXPECT_NEAR(phys(4, "AXIS_CHECKS", "SegmentLength"), r.segment_length_m, 0.5e-4 + 1e-12);
    EXPECT_EQ(phys(4, "AXIS_CHECKS", "IllDefined"), r.ill_defined);
    EXPECT_EQ(phys(4, "AXIS_CHECKS", "Passed"), r.passed);
    EXPECT_EQ(phys(4, "AXIS_CHECKS", "ContactsFound"), r.contacts_found);
    EXPECT_EQ(phys(4, "AXIS_CHECKS", "ForceClosure"), r.force_closure);
    EXPECT_EQ(phys(4, "AXIS_CHECKS", "WidthOk"), r.width_ok);
    EXPECT_EQ(phys(4, "AXIS_CHECKS", "PlateClear"), r.plate_clear);
  }
  // Begin and End through the DBC.
  EXPECT_EQ(DbcPhysical(Find(msg("PANEL_BEGIN"), "AxisCount"), frames[0].data), 20);
  EXPECT_EQ(DbcPhysical(Find(msg("PANEL_BEGIN"), "TransferId"), frames[0].data), 0x5A);
  EXPECT_EQ(DbcPhysical(Find(msg("PANEL_BEGIN"), "Version"), frames[0].data), 2);
  EXPECT_EQ(DbcPhysical(Find(msg("PANEL_END"), "Seq"), frames.back().data), 121);
  EXPECT_EQ(DbcPhysical(Find(msg("PANEL_END"), "PanelCrc"), frames.back().data),
            DbcPhysical(Find(msg("PANEL_BEGIN"), "PanelCrc"), frames[0].data));
  // Status frames through the DBC.
  gp::RigStatus st;
  st.counter = 7;
  st.state = gp::RigState::kError;
  st.stage = gp::RigStage::kReconstruct;
  st.progress_percent = 42;
  st.error_code = 0x302;
  st.axes = 3;
  const CanFrame sf = gp::Encode(st, 1);
  EXPECT_EQ(sf.id, msg("RIG_STATUS").id);
  EXPECT_EQ(DbcPhysical(Find(msg("RIG_STATUS"), "State"), sf.data), 3);
  EXPECT_EQ(DbcPhysical(Find(msg("RIG_STATUS"), "Stage"), sf.data), 3);
  EXPECT_EQ(DbcPhysical(Find(msg("RIG_STATUS"), "Progress"), sf.data), 42);
  EXPECT_EQ(DbcPhysical(Find(msg("RIG_STATUS"), "ErrorCode"), sf.data), 0x302);
  EXPECT_EQ(DbcPhysical(Find(msg("RIG_STATUS"), "Axes"), sf.data), 3);
  // The Crc as the DBC's file comment defines it.
  const CanFrame& p0 = frames[1];
  const std::array<uint8_t, 10> c = {static_cast<uint8_t>(p0.id & 0xFF), static_cast<uint8_t>(p0.id >> 8), 0x5A,
                                     p0.data[0], p0.data[1], p0.data[2], p0.data[3], p0.data[4], p0.data[5], p0.data[6]};
  EXPECT_EQ(gp::Crc8(c), p0.data[7]);
}

// ---- panels, records, quantisation ---------------------------------------------------------------

TEST(GripperProtocol, TransferDecodesToTheQuantisedPanel) {
  for (int node : {1, 5, 8}) {
    const GripperPanel panel = RandomPanel(6, 2 + static_cast<uint64_t>(node));
    const auto frames = gp::EncodeTransfer(panel, node, 200);
    ASSERT_EQ(frames.size(), 38U);  // 2 + 6 x 6
    gp::PanelBegin b;
    ASSERT_EQ(gp::Decode(frames[0], node, &b), gp::Verdict::kOk);
    EXPECT_EQ(b.axis_count, 6);
    EXPECT_EQ(b.transfer_id, 200);
    gp::PanelEnd e;
    ASSERT_EQ(gp::Decode(frames.back(), node, &e), gp::Verdict::kOk);
    EXPECT_EQ(e.panel_crc, b.panel_crc);
    EXPECT_EQ(e.seq, 37);
    EXPECT_EQ(gp::PanelCrc(std::span<const CanFrame>(frames).subspan(1, 36)), b.panel_crc);
    GripperPanel got;
    got.axes.resize(6);
    for (size_t k = 1; k + 1 < frames.size(); ++k) {
      int part = -1;
      uint8_t seq = 0;
      ASSERT_EQ(gp::DecodeAxisPart(frames[k], node, 200, &got.axes[(k - 1) / 6], &part, &seq), gp::Verdict::kOk);
      EXPECT_EQ(part, static_cast<int>((k - 1) % 6));
      EXPECT_EQ(seq, k);
      EXPECT_EQ(gp::ExpectedMessage(static_cast<int>(k), 6), gp::PartMessage(part));
      EXPECT_EQ(gp::MessagePart(gp::PartMessage(part)), part);
    }
    EXPECT_EQ(got, QuantisePanel(panel));
    for (size_t i = 0; i < 6; ++i) {
      const AxisRecord& q = got.axes[i];
      EXPECT_NEAR(q.position_m[0], panel.axes[i].position_m[0], 0.5e-4 + 1e-12);
      const double n = std::sqrt(q.axis[0] * q.axis[0] + q.axis[1] * q.axis[1] + q.axis[2] * q.axis[2]);
      EXPECT_NEAR(n, 1, 1e-4);
    }
  }
}

TEST(GripperProtocol, CheckPanelNamesTheAxisAndFieldOutOfRange) {
  auto expect_bad = [](GripperPanel p, const std::string& needle) {
    try {
      CheckPanel(p);
      ADD_FAILURE() << "accepted; expected an error naming " << needle;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  const GripperPanel ok = RandomPanel(3, 9);
  EXPECT_NO_THROW(CheckPanel(ok));
  expect_bad(GripperPanel{}, "empty");
  expect_bad(RandomPanel(101, 3), "at most 100");
  GripperPanel p = ok;
  p.axes[1].position_m[2] = 3.5;
  expect_bad(p, "position_m.z");
  p = ok;
  p.axes[2].axis = {1, 1, 0};
  expect_bad(p, "not a unit vector");
  p = ok;
  p.axes[0].width_m = std::nan("");
  expect_bad(p, "width_m");
  p = ok;
  p.axes[0].score_m2 = -1e-3;
  expect_bad(p, "score_m2");
  p = ok;
  p.axes[0].rank = 0;
  expect_bad(p, "rank 0");
  p = ok;
  p.axes[0].worst_contact_angle_deg = 181;
  expect_bad(p, "worst_contact_angle_deg");
  p = ok;
  p.axes[0].position_m[0] = 3.2767;  // the limit itself fits
  EXPECT_NO_THROW(CheckPanel(p));
}

TEST(GripperProtocol, BadFramesAreRejectedWithTheirReason) {
  const GripperPanel panel = RandomPanel(2, 11);
  const auto frames = gp::EncodeTransfer(panel, 2, 9);
  AxisRecord r;
  int part = 0;
  uint8_t seq = 0;
  ASSERT_EQ(gp::DecodeAxisPart(frames[3], 2, 9, &r, &part, &seq), gp::Verdict::kOk);
  EXPECT_EQ(gp::DecodeAxisPart(frames[3], 1, 9, &r, &part, &seq), gp::Verdict::kOtherId);  // other node
  EXPECT_EQ(gp::DecodeAxisPart(frames[3], 2, 10, &r, &part, &seq), gp::Verdict::kBadChecksum);  // other transfer
  for (int bit = 0; bit < 64; ++bit) {  // every single-bit flip is caught by the CRC-8
    CanFrame f = frames[4];
    f.data[static_cast<size_t>(bit / 8)] ^= static_cast<uint8_t>(1U << (bit % 8));
    EXPECT_EQ(gp::DecodeAxisPart(f, 2, 9, &r, &part, &seq), gp::Verdict::kBadChecksum) << "bit " << bit;
  }
  CanFrame shortf = frames[3];
  shortf.dlc = 7;
  EXPECT_EQ(gp::DecodeAxisPart(shortf, 2, 9, &r, &part, &seq), gp::Verdict::kBadLength);
  CanFrame ext = frames[3];
  ext.extended = true;
  EXPECT_EQ(gp::DecodeAxisPart(ext, 2, 9, &r, &part, &seq), gp::Verdict::kOtherId);
  // A non-unit direction with a valid checksum (a sender bug) is a bad value.
  CanFrame dir = frames[2];
  ASSERT_EQ(gp::ParseId(dir.id)->first, gp::Msg::kAxisDirection);
  gp::WriteRaw(dir.data, gp::Signal(gp::Msg::kAxisDirection, "AxisX"), 32767);
  gp::WriteRaw(dir.data, gp::Signal(gp::Msg::kAxisDirection, "AxisY"), 32767);
  dir.data[7] = gp::FrameCrc(dir.id, 9, dir.data);
  EXPECT_EQ(gp::DecodeAxisPart(dir, 2, 9, &r, &part, &seq), gp::Verdict::kBadValue);
  // Raw -32768 is outside the declared range [-1, 1].
  gp::WriteRaw(dir.data, gp::Signal(gp::Msg::kAxisDirection, "AxisX"), -32768);
  dir.data[7] = gp::FrameCrc(dir.id, 9, dir.data);
  EXPECT_EQ(gp::DecodeAxisPart(dir, 2, 9, &r, &part, &seq), gp::Verdict::kBadValue);
  // Begin with another version (1: five parts per axis, what a version-2 receiver must not take).
  CanFrame b = frames[0];
  gp::WriteRaw(b.data, gp::Signal(gp::Msg::kPanelBegin, "Version"), 1);
  b.data[7] = gp::FrameCrc(b.id, 9, b.data);
  gp::PanelBegin pb;
  EXPECT_EQ(gp::Decode(b, 2, &pb), gp::Verdict::kBadValue);
}

TEST(GripperProtocol, AckStartAndStatusRoundTrip) {
  gp::PanelAck a{17, 0xC3, 300, 0xA5F0, gp::AckStatus::kStored};
  gp::PanelAck a2;
  ASSERT_EQ(gp::Decode(gp::Encode(a, 3), 3, &a2), gp::Verdict::kOk);
  EXPECT_EQ(a2, a);
  EXPECT_EQ(gp::Encode(a, 3).id, 0x6BAU);
  gp::PanelStart s{4, gp::StartCommand::kAbort, 2};
  gp::PanelStart s2;
  ASSERT_EQ(gp::Decode(gp::Encode(s, 1), 1, &s2), gp::Verdict::kOk);
  EXPECT_EQ(s2, s);
  EXPECT_EQ(gp::Encode(s, 1).id, 0x6C0U);
  gp::RigStatus st{9, gp::RigState::kBusy, gp::RigStage::kPlan, 80, 0, 0};
  gp::RigStatus st2;
  ASSERT_EQ(gp::Decode(gp::Encode(st, 1), 1, &st2), gp::Verdict::kOk);
  EXPECT_EQ(st2, st);
  EXPECT_EQ(gp::Decode(gp::Encode(st, 1), 1, &s2), gp::Verdict::kOtherId);  // not a start frame
  CanFrame bad = gp::Encode(s, 1);
  bad.data[1] = 3;  // command 3 with a fixed-up CRC: a bad value
  bad.data[7] = gp::FrameCrc(bad.id, 0, bad.data);
  EXPECT_EQ(gp::Decode(bad, 1, &s2), gp::Verdict::kBadValue);
  st.progress_percent = 101;
  EXPECT_THROW(gp::Encode(st, 1), InputError);
}

TEST(GripperProtocol, JsonLinesHoldTheQuantisedPanel) {
  GripperPanel p = RandomPanel(3, 21);
  p.frame = PanelFrame::kTable;
  const std::string text = PanelToJsonLines(p);
  std::istringstream in(text);
  std::string line;
  ASSERT_TRUE(std::getline(in, line));
  const auto head = nlohmann::json::parse(line);
  EXPECT_EQ(head["format"], "ngarig-gripper-panel");
  EXPECT_EQ(head["version"], 2);
  EXPECT_EQ(head["frame"], "table");
  EXPECT_EQ(head["axes"], 3);
  const GripperPanel q = QuantisePanel(p);
  for (size_t i = 0; i < 3; ++i) {
    ASSERT_TRUE(std::getline(in, line));
    const auto j = nlohmann::json::parse(line);
    EXPECT_EQ(j["rank"], q.axes[i].rank);
    for (size_t c = 0; c < 3; ++c) {
      EXPECT_NEAR(j["position_m"][c].get<double>(), q.axes[i].position_m[c], 1e-12);
      EXPECT_NEAR(j["axis"][c].get<double>(), q.axes[i].axis[c], 1e-10);
      EXPECT_NEAR(j["approach"][c].get<double>(), q.axes[i].approach[c], 1e-10);
    }
    EXPECT_NEAR(j["width_m"].get<double>(), q.axes[i].width_m, 1e-12);
    EXPECT_NEAR(j["score_m2"].get<double>(), q.axes[i].score_m2, 1e-12);
    EXPECT_NEAR(j["eigen_gap"].get<double>(), q.axes[i].eigen_gap, 1e-12);
    EXPECT_EQ(j["passed"], q.axes[i].passed);
    EXPECT_EQ(j["ill_defined"], q.axes[i].ill_defined);
    EXPECT_NEAR(j["epsilon"].get<double>(), q.axes[i].epsilon, 1e-12);
    EXPECT_NEAR(j["rank_weight"].get<double>(), q.axes[i].rank_weight, 1e-12);
    EXPECT_EQ(j.size(), 17U);
  }
  EXPECT_FALSE(std::getline(in, line));
  EXPECT_EQ(PanelToJsonLines(q), text);  // quantising is idempotent
}

// ---- the sender against a bus that never answers ------------------------------------------------

class SilentBus final : public CanBus {
 public:
  std::string Name() const override { return "silent"; }
  void Send(const CanFrame& f) override { sent.push_back(f); }
  std::vector<CanFrame> sent;

 protected:
  std::optional<CanFrame> ReceiveRaw(std::chrono::nanoseconds, bool*) override { return std::nullopt; }
};

TEST(GripperExporter, OptionsAreChecked) {
  EXPECT_NO_THROW(GripperExportOptions{}.Check());
  GripperExportOptions o;
  o.node = 9;
  EXPECT_THROW(o.Check(), InputError);
  o = {};
  o.window = 17;
  EXPECT_THROW(o.Check(), InputError);
  o = {};
  o.retransmit_timeout = 0ms;
  EXPECT_THROW(o.Check(), InputError);
  o = {};
  o.transfer_id = 256;
  EXPECT_THROW(o.Check(), InputError);
}

TEST(GripperExporter, GivesUpAfterMaxTriesWithTheFrameNamed) {
  SilentBus bus;
  ManualClock clock;
  GripperExportOptions o;
  o.max_tries = 3;
  o.window = 4;
  o.transfer_id = 1;
  GripperExporter ex(bus, clock, RandomPanel(6, 4), o);
  ex.Poll();
  EXPECT_EQ(bus.sent.size(), 5U);  // frames 0..4: NextExpected + window
  clock.Advance(49ms);
  ex.Poll();
  EXPECT_EQ(bus.sent.size(), 5U);  // not yet due
  clock.Advance(1ms);
  ex.Poll();
  EXPECT_EQ(bus.sent.size(), 10U);
  EXPECT_EQ(ex.stats().retransmissions, 5);
  EXPECT_EQ(ex.NextDeadline(), clock.Now() + 50ms);
  clock.Advance(50ms);
  ex.Poll();
  clock.Advance(50ms);
  try {
    ex.Poll();
    FAIL() << "no timeout";
  } catch (const CanTimeoutError& e) {
    EXPECT_NE(std::string(e.what()).find("did not acknowledge frame 0 (PANEL_BEGIN"), std::string::npos) << e.what();
    EXPECT_NE(e.hint().find("ngarig sim gripper --can silent --node 1"), std::string::npos) << e.hint();
  }
  EXPECT_FALSE(ex.done());
}

TEST(GripperExporter, OverallTimeoutIsEnforced) {
  SilentBus bus;
  ManualClock clock;
  GripperExportOptions o;
  o.timeout = 120ms;
  o.max_tries = 1000;
  GripperExporter ex(bus, clock, RandomPanel(1, 5), o);
  ex.Poll();
  clock.Advance(100ms);
  ex.Poll();
  clock.Advance(21ms);
  EXPECT_THROW(ex.Poll(), CanTimeoutError);
}

}  // namespace
}  // namespace ngarig::fw
