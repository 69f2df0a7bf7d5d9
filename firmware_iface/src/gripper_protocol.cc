// The gripper protocol's frames: the signal table (the C++ side of gripper.dbc), checksums,
// encoders and decoders, quantisation and the JSON-lines form of a panel.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "ngarig/firmware_iface/error.h"
#include "ngarig/firmware_iface/gripper_export.h"

namespace ngarig::fw {
namespace gripper {
namespace {

constexpr double kUnit = 1.0 / 32767.0;

SignalSpec U(std::string_view name, int start, int len, double scale = 1, double min = 0, double max = -1,
             std::string_view unit = "") {
  const double mx = max < min ? static_cast<double>((uint64_t{1} << len) - 1) * scale : max;
  return SignalSpec{name, start, len, false, scale, 0, min, mx, unit};
}
SignalSpec S(std::string_view name, int start, int len, double scale, double min, double max,
             std::string_view unit = "") {
  return SignalSpec{name, start, len, true, scale, 0, min, max, unit};
}
SignalSpec Seq() { return U("Seq", 0, 8); }
SignalSpec CrcSig() { return U("Crc", 56, 8); }

std::vector<MessageSpec> MakeMessages() {
  std::vector<MessageSpec> m(kMessageCount);
  m[0] = {Msg::kPanelBegin, "PANEL_BEGIN", "NGARIG",
          {Seq(), U("TransferId", 8, 8), U("AxisCount", 16, 8, 1, 1, kMaxAxes), U("PanelCrc", 24, 16),
           U("Frame", 40, 1), U("Version", 48, 8), CrcSig()}};
  m[1] = {Msg::kAxisPosition, "AXIS_POSITION", "NGARIG",
          {Seq(), S("PositionX", 8, 16, 1e-4, -3.2767, 3.2767, "m"), S("PositionY", 24, 16, 1e-4, -3.2767, 3.2767, "m"),
           S("PositionZ", 40, 16, 1e-4, -3.2767, 3.2767, "m"), CrcSig()}};
  m[2] = {Msg::kAxisDirection, "AXIS_DIRECTION", "NGARIG",
          {Seq(), S("AxisX", 8, 16, kUnit, -1, 1), S("AxisY", 24, 16, kUnit, -1, 1), S("AxisZ", 40, 16, kUnit, -1, 1),
           CrcSig()}};
  m[3] = {Msg::kAxisApproach, "AXIS_APPROACH", "NGARIG",
          {Seq(), S("ApproachX", 8, 16, kUnit, -1, 1), S("ApproachY", 24, 16, kUnit, -1, 1),
           S("ApproachZ", 40, 16, kUnit, -1, 1), CrcSig()}};
  m[4] = {Msg::kAxisQuality, "AXIS_QUALITY", "NGARIG",
          {Seq(), U("Rank", 8, 8, 1, 1, 255), U("Width", 16, 16, 1e-4, 0, 6.5535, "m"),
           U("Score", 32, 24, 1e-6, 0, 16.777215, "m^2"), CrcSig()}};
  m[5] = {Msg::kAxisChecks, "AXIS_CHECKS", "NGARIG",
          {Seq(), U("EigenGap", 8, 14, 1e-4, 0, 1), U("WorstContactAngle", 22, 12, 0.05, 0, 180, "deg"),
           U("SegmentLength", 34, 16, 1e-4, 0, 6.5535, "m"), U("IllDefined", 50, 1), U("Passed", 51, 1),
           U("ContactsFound", 52, 1), U("ForceClosure", 53, 1), U("WidthOk", 54, 1), U("PlateClear", 55, 1),
           CrcSig()}};
  m[6] = {Msg::kPanelEnd, "PANEL_END", "NGARIG",
          {Seq(), U("TransferId", 8, 8), U("AxisCount", 16, 8, 1, 1, kMaxAxes), U("PanelCrc", 24, 16), CrcSig()}};
  m[7] = {Msg::kPanelAck, "PANEL_ACK", "GRIPPER",
          {U("AckCounter", 0, 8), U("TransferId", 8, 8), U("NextExpected", 16, 16), U("ReceivedMask", 32, 16),
           U("Status", 48, 8, 1, 0, 3), CrcSig()}};
  m[8] = {Msg::kPanelStart, "PANEL_START", "PANEL",
          {U("Counter", 0, 8), U("Command", 8, 8, 1, 1, 2), U("Button", 16, 8), CrcSig()}};
  m[9] = {Msg::kRigStatus, "RIG_STATUS", "NGARIG",
          {U("Counter", 0, 8), U("State", 8, 4, 1, 0, 3), U("Stage", 12, 4, 1, 0, 5),
           U("Progress", 16, 8, 1, 0, 100, "%"), U("ErrorCode", 24, 16), U("Axes", 40, 8), CrcSig()}};
  m[10] = {Msg::kAxisGrasp, "AXIS_GRASP", "NGARIG",
           {Seq(), U("Epsilon", 8, 16, 1.0 / 65535, 0, 1), U("RankWeight", 24, 16, 1e-4, 0, 1), CrcSig()}};
  return m;
}

uint64_t Word(const std::array<uint8_t, 8>& d) {
  uint64_t w = 0;
  for (int i = 7; i >= 0; --i) w = (w << 8) | d[static_cast<size_t>(i)];
  return w;
}

int64_t MinRaw(const SignalSpec& s) { return std::llround((s.min - s.offset) / s.scale); }
int64_t MaxRaw(const SignalSpec& s) { return std::llround((s.max - s.offset) / s.scale); }
double Phys(const SignalSpec& s, int64_t raw) { return static_cast<double>(raw) * s.scale + s.offset; }

// The raw value of a physical value, or nullopt when it is not finite or outside [min, max]
// once rounded to the resolution.
std::optional<int64_t> ToRaw(const SignalSpec& s, double v) {
  if (!std::isfinite(v)) return std::nullopt;
  const double r = std::round((v - s.offset) / s.scale);
  if (r < static_cast<double>(MinRaw(s)) || r > static_cast<double>(MaxRaw(s))) return std::nullopt;
  return static_cast<int64_t>(r);
}

void Put(std::array<uint8_t, 8>& d, Msg m, std::string_view name, int64_t raw) { WriteRaw(d, Signal(m, name), raw); }
void PutPhys(std::array<uint8_t, 8>& d, Msg m, std::string_view name, double v) {
  const SignalSpec& s = Signal(m, name);
  const auto raw = ToRaw(s, v);
  if (!raw)
    throw InputError(fmt::format("gripper frame {}: {} = {} is outside {}..{} {}", Spec(m).name, name, v, s.min, s.max,
                                 s.unit));
  WriteRaw(d, s, *raw);
}
int64_t Get(const std::array<uint8_t, 8>& d, Msg m, std::string_view name) { return ReadSigned(d, Signal(m, name)); }
double GetPhys(const std::array<uint8_t, 8>& d, Msg m, std::string_view name) {
  const SignalSpec& s = Signal(m, name);
  return Phys(s, ReadSigned(d, s));
}

CanFrame Finish(Msg m, int node, uint8_t key, std::array<uint8_t, 8>& d) {
  CanFrame f;
  f.id = CanId(m, node);
  f.dlc = 8;
  d[7] = 0;
  d[7] = FrameCrc(f.id, key, d);
  f.data = d;
  return f;
}

// The checks shared by every decoder; the key is read from the frame when key_signal is given.
Verdict Open(const CanFrame& f, Msg m, int node, std::optional<uint8_t> key, std::string_view key_signal,
             uint8_t* key_used) {
  if (f.extended || f.rtr || f.error || node < 1 || node > kMaxNode || f.id != CanId(m, node)) return Verdict::kOtherId;
  if (f.dlc != 8) return Verdict::kBadLength;
  const uint8_t k = key ? *key : static_cast<uint8_t>(Get(f.data, m, key_signal));
  if (FrameCrc(f.id, k, f.data) != f.data[7]) return Verdict::kBadChecksum;
  for (const SignalSpec& s : Spec(m).signals) {
    const int64_t raw = ReadSigned(f.data, s);
    if (raw < MinRaw(s) || raw > MaxRaw(s)) return Verdict::kBadValue;
  }
  if (key_used) *key_used = k;
  return Verdict::kOk;
}

bool UnitOk(const std::array<double, 3>& v) {
  const double n = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
  return std::abs(n - 1) <= 1e-3;
}

}  // namespace

uint32_t CanId(Msg m, int node) {
  if (node < 1 || node > kMaxNode) throw InputError(fmt::format("gripper node {} is outside 1..{}", node, kMaxNode));
  return kIdBlockFirst + 8U * static_cast<uint32_t>(m) + static_cast<uint32_t>(node - 1);
}

std::optional<std::pair<Msg, int>> ParseId(uint32_t id) {
  if (id < kIdBlockFirst || id > kIdBlockLast) return std::nullopt;
  const uint32_t off = id - kIdBlockFirst;
  if (off / 8 >= static_cast<uint32_t>(kMessageCount)) return std::nullopt;
  return std::make_pair(static_cast<Msg>(off / 8), static_cast<int>(off % 8) + 1);
}

const std::vector<MessageSpec>& Messages() {
  static const std::vector<MessageSpec> m = MakeMessages();
  return m;
}
const MessageSpec& Spec(Msg m) { return Messages().at(static_cast<size_t>(m)); }
const SignalSpec& Signal(Msg m, std::string_view name) {
  for (const SignalSpec& s : Spec(m).signals)
    if (s.name == name) return s;
  throw std::out_of_range(fmt::format("gripper message {} has no signal {}", Spec(m).name, name));
}

uint64_t ReadRaw(const std::array<uint8_t, 8>& data, const SignalSpec& s) {
  const uint64_t mask = s.length >= 64 ? ~uint64_t{0} : (uint64_t{1} << s.length) - 1;
  return (Word(data) >> s.start_bit) & mask;
}
int64_t ReadSigned(const std::array<uint8_t, 8>& data, const SignalSpec& s) {
  const uint64_t raw = ReadRaw(data, s);
  if (s.is_signed && s.length < 64 && (raw >> (s.length - 1)) & 1U)
    return static_cast<int64_t>(raw) - static_cast<int64_t>(uint64_t{1} << s.length);
  return static_cast<int64_t>(raw);
}
void WriteRaw(std::array<uint8_t, 8>& data, const SignalSpec& s, int64_t raw) {
  const uint64_t mask = (uint64_t{1} << s.length) - 1;
  const int64_t lo = s.is_signed ? -(int64_t{1} << (s.length - 1)) : 0;
  const int64_t hi = s.is_signed ? (int64_t{1} << (s.length - 1)) - 1 : static_cast<int64_t>(mask);
  if (raw < lo || raw > hi) throw InputError(fmt::format("gripper signal {}: raw value {} does not fit", s.name, raw));
  uint64_t w = Word(data);
  w &= ~(mask << s.start_bit);
  w |= (static_cast<uint64_t>(raw) & mask) << s.start_bit;
  for (size_t i = 0; i < 8; ++i) data[i] = static_cast<uint8_t>(w >> (8 * i));
}

uint8_t Crc8(std::span<const uint8_t> bytes) {
  uint8_t crc = 0xFF;
  for (uint8_t b : bytes) {
    crc ^= b;
    for (int i = 0; i < 8; ++i) crc = static_cast<uint8_t>((crc & 0x80) ? (crc << 1) ^ 0x1D : crc << 1);
  }
  return static_cast<uint8_t>(crc ^ 0xFF);
}

uint16_t Crc16(std::span<const uint8_t> bytes, uint16_t crc) {
  for (uint8_t b : bytes) {
    crc = static_cast<uint16_t>(crc ^ (static_cast<uint16_t>(b) << 8));
    for (int i = 0; i < 8; ++i)
      crc = static_cast<uint16_t>((crc & 0x8000) ? (crc << 1) ^ 0x1021 : crc << 1);
  }
  return crc;
}

uint8_t FrameCrc(uint32_t can_id, uint8_t key, const std::array<uint8_t, 8>& data) {
  const std::array<uint8_t, 10> b = {static_cast<uint8_t>(can_id & 0xFF), static_cast<uint8_t>((can_id >> 8) & 0xFF),
                                     key, data[0], data[1], data[2], data[3], data[4], data[5], data[6]};
  return Crc8(b);
}

std::string_view ToString(Verdict v) {
  switch (v) {
    case Verdict::kOk: return "ok";
    case Verdict::kOtherId: return "another message";
    case Verdict::kBadLength: return "bad length";
    case Verdict::kBadChecksum: return "bad checksum";
    case Verdict::kBadValue: return "value out of range";
  }
  return "?";
}

std::string_view ToString(AckStatus s) {
  switch (s) {
    case AckStatus::kReceiving: return "receiving";
    case AckStatus::kStored: return "stored";
    case AckStatus::kRejected: return "rejected";
    case AckStatus::kStoreFailed: return "store failed";
  }
  return "?";
}

// ---- the messages ------------------------------------------------------------------------------

CanFrame Encode(const PanelBegin& m, int node) {
  std::array<uint8_t, 8> d{};
  Put(d, Msg::kPanelBegin, "Seq", m.seq);
  Put(d, Msg::kPanelBegin, "TransferId", m.transfer_id);
  Put(d, Msg::kPanelBegin, "AxisCount", m.axis_count);
  Put(d, Msg::kPanelBegin, "PanelCrc", m.panel_crc);
  Put(d, Msg::kPanelBegin, "Frame", static_cast<int64_t>(m.frame));
  Put(d, Msg::kPanelBegin, "Version", m.version);
  return Finish(Msg::kPanelBegin, node, m.transfer_id, d);
}
Verdict Decode(const CanFrame& f, int node, PanelBegin* out) {
  const Msg m = Msg::kPanelBegin;
  const Verdict v = Open(f, m, node, std::nullopt, "TransferId", nullptr);
  if (v != Verdict::kOk) return v;
  if (Get(f.data, m, "Version") != kProtocolVersion) return Verdict::kBadValue;
  if ((f.data[5] & 0xFE) != 0) return Verdict::kBadValue;  // reserved bits 41..47
  PanelBegin b;
  b.seq = static_cast<uint8_t>(Get(f.data, m, "Seq"));
  b.transfer_id = static_cast<uint8_t>(Get(f.data, m, "TransferId"));
  b.axis_count = static_cast<int>(Get(f.data, m, "AxisCount"));
  b.panel_crc = static_cast<uint16_t>(Get(f.data, m, "PanelCrc"));
  b.frame = static_cast<PanelFrame>(Get(f.data, m, "Frame"));
  b.version = static_cast<int>(Get(f.data, m, "Version"));
  if (b.seq != 0) return Verdict::kBadValue;
  *out = b;
  return Verdict::kOk;
}

CanFrame Encode(const PanelEnd& m, int node) {
  std::array<uint8_t, 8> d{};
  Put(d, Msg::kPanelEnd, "Seq", m.seq);
  Put(d, Msg::kPanelEnd, "TransferId", m.transfer_id);
  Put(d, Msg::kPanelEnd, "AxisCount", m.axis_count);
  Put(d, Msg::kPanelEnd, "PanelCrc", m.panel_crc);
  return Finish(Msg::kPanelEnd, node, m.transfer_id, d);
}
Verdict Decode(const CanFrame& f, int node, PanelEnd* out) {
  const Msg m = Msg::kPanelEnd;
  const Verdict v = Open(f, m, node, std::nullopt, "TransferId", nullptr);
  if (v != Verdict::kOk) return v;
  if (f.data[5] != 0 || f.data[6] != 0) return Verdict::kBadValue;  // reserved bits 40..55
  PanelEnd e;
  e.seq = static_cast<uint8_t>(Get(f.data, m, "Seq"));
  e.transfer_id = static_cast<uint8_t>(Get(f.data, m, "TransferId"));
  e.axis_count = static_cast<int>(Get(f.data, m, "AxisCount"));
  e.panel_crc = static_cast<uint16_t>(Get(f.data, m, "PanelCrc"));
  *out = e;
  return Verdict::kOk;
}

CanFrame Encode(const PanelAck& m, int node) {
  std::array<uint8_t, 8> d{};
  Put(d, Msg::kPanelAck, "AckCounter", m.counter);
  Put(d, Msg::kPanelAck, "TransferId", m.transfer_id);
  Put(d, Msg::kPanelAck, "NextExpected", m.next_expected);
  Put(d, Msg::kPanelAck, "ReceivedMask", m.received_mask);
  Put(d, Msg::kPanelAck, "Status", static_cast<int64_t>(m.status));
  return Finish(Msg::kPanelAck, node, m.transfer_id, d);
}
Verdict Decode(const CanFrame& f, int node, PanelAck* out) {
  const Msg m = Msg::kPanelAck;
  const Verdict v = Open(f, m, node, std::nullopt, "TransferId", nullptr);
  if (v != Verdict::kOk) return v;
  PanelAck a;
  a.counter = static_cast<uint8_t>(Get(f.data, m, "AckCounter"));
  a.transfer_id = static_cast<uint8_t>(Get(f.data, m, "TransferId"));
  a.next_expected = static_cast<int>(Get(f.data, m, "NextExpected"));
  a.received_mask = static_cast<uint16_t>(Get(f.data, m, "ReceivedMask"));
  a.status = static_cast<AckStatus>(Get(f.data, m, "Status"));
  *out = a;
  return Verdict::kOk;
}

CanFrame Encode(const PanelStart& m, int node) {
  std::array<uint8_t, 8> d{};
  Put(d, Msg::kPanelStart, "Counter", m.counter);
  Put(d, Msg::kPanelStart, "Command", static_cast<int64_t>(m.command));
  Put(d, Msg::kPanelStart, "Button", m.button);
  return Finish(Msg::kPanelStart, node, 0, d);
}
Verdict Decode(const CanFrame& f, int node, PanelStart* out) {
  const Msg m = Msg::kPanelStart;
  const Verdict v = Open(f, m, node, uint8_t{0}, {}, nullptr);
  if (v != Verdict::kOk) return v;
  if (f.data[3] || f.data[4] || f.data[5] || f.data[6]) return Verdict::kBadValue;  // reserved
  PanelStart s;
  s.counter = static_cast<uint8_t>(Get(f.data, m, "Counter"));
  s.command = static_cast<StartCommand>(Get(f.data, m, "Command"));
  s.button = static_cast<uint8_t>(Get(f.data, m, "Button"));
  *out = s;
  return Verdict::kOk;
}

CanFrame Encode(const RigStatus& m, int node) {
  if (m.progress_percent < 0 || m.progress_percent > 100)
    throw InputError(fmt::format("RIG_STATUS: progress {} % is outside 0..100", m.progress_percent));
  std::array<uint8_t, 8> d{};
  Put(d, Msg::kRigStatus, "Counter", m.counter);
  Put(d, Msg::kRigStatus, "State", static_cast<int64_t>(m.state));
  Put(d, Msg::kRigStatus, "Stage", static_cast<int64_t>(m.stage));
  Put(d, Msg::kRigStatus, "Progress", m.progress_percent);
  Put(d, Msg::kRigStatus, "ErrorCode", m.error_code);
  Put(d, Msg::kRigStatus, "Axes", m.axes);
  return Finish(Msg::kRigStatus, node, 0, d);
}
Verdict Decode(const CanFrame& f, int node, RigStatus* out) {
  const Msg m = Msg::kRigStatus;
  const Verdict v = Open(f, m, node, uint8_t{0}, {}, nullptr);
  if (v != Verdict::kOk) return v;
  if (f.data[6] != 0) return Verdict::kBadValue;  // reserved
  RigStatus s;
  s.counter = static_cast<uint8_t>(Get(f.data, m, "Counter"));
  s.state = static_cast<RigState>(Get(f.data, m, "State"));
  s.stage = static_cast<RigStage>(Get(f.data, m, "Stage"));
  s.progress_percent = static_cast<int>(Get(f.data, m, "Progress"));
  s.error_code = static_cast<uint16_t>(Get(f.data, m, "ErrorCode"));
  s.axes = static_cast<int>(Get(f.data, m, "Axes"));
  *out = s;
  return Verdict::kOk;
}

// ---- axis frames ---------------------------------------------------------------------------------

namespace {
// The message of each axis part, in transfer order (part 5 came with protocol version 2).
constexpr std::array<Msg, kFramesPerAxis> kPartMessages = {Msg::kAxisPosition, Msg::kAxisDirection,
                                                           Msg::kAxisApproach, Msg::kAxisQuality,
                                                           Msg::kAxisChecks,   Msg::kAxisGrasp};
}  // namespace

Msg PartMessage(int part) {
  if (part < 0 || part >= kFramesPerAxis)
    throw InputError(fmt::format("gripper axis part {} is outside 0..{}", part, kFramesPerAxis - 1));
  return kPartMessages[static_cast<size_t>(part)];
}
int MessagePart(Msg m) {
  for (int p = 0; p < kFramesPerAxis; ++p)
    if (kPartMessages[static_cast<size_t>(p)] == m) return p;
  return -1;
}

namespace {
using Names = std::array<std::string_view, 3>;
constexpr Names kPositionNames = {"PositionX", "PositionY", "PositionZ"};
constexpr Names kAxisNames = {"AxisX", "AxisY", "AxisZ"};
constexpr Names kApproachNames = {"ApproachX", "ApproachY", "ApproachZ"};
void PutVec(std::array<uint8_t, 8>& d, Msg m, const Names& names, const std::array<double, 3>& v) {
  for (size_t i = 0; i < 3; ++i) PutPhys(d, m, names[i], v[i]);
}
std::array<double, 3> GetVec(const std::array<uint8_t, 8>& d, Msg m, const Names& names) {
  std::array<double, 3> v{};
  for (size_t i = 0; i < 3; ++i) v[i] = GetPhys(d, m, names[i]);
  return v;
}
}  // namespace

CanFrame EncodeAxisPart(const AxisRecord& r, int part, uint8_t seq, uint8_t transfer_id, int node) {
  const Msg m = PartMessage(part);  // throws for a part outside 0..5
  std::array<uint8_t, 8> d{};
  Put(d, m, "Seq", seq);
  switch (part) {
    case 0: PutVec(d, m, kPositionNames, r.position_m); break;
    case 1: PutVec(d, m, kAxisNames, r.axis); break;
    case 2: PutVec(d, m, kApproachNames, r.approach); break;
    case 3:
      PutPhys(d, m, "Rank", r.rank);
      PutPhys(d, m, "Width", r.width_m);
      PutPhys(d, m, "Score", r.score_m2);
      break;
    case 5:
      PutPhys(d, m, "Epsilon", r.epsilon);
      PutPhys(d, m, "RankWeight", r.rank_weight);
      break;
    default:
      PutPhys(d, m, "EigenGap", r.eigen_gap);
      PutPhys(d, m, "WorstContactAngle", r.worst_contact_angle_deg);
      PutPhys(d, m, "SegmentLength", r.segment_length_m);
      Put(d, m, "IllDefined", r.ill_defined);
      Put(d, m, "Passed", r.passed);
      Put(d, m, "ContactsFound", r.contacts_found);
      Put(d, m, "ForceClosure", r.force_closure);
      Put(d, m, "WidthOk", r.width_ok);
      Put(d, m, "PlateClear", r.plate_clear);
      break;
  }
  return Finish(m, node, transfer_id, d);
}

Verdict DecodeAxisPart(const CanFrame& f, int node, uint8_t transfer_id, AxisRecord* into, int* part, uint8_t* seq) {
  const auto id = ParseId(f.id);
  if (!id || id->second != node || f.extended || f.rtr || f.error) return Verdict::kOtherId;
  const int p = MessagePart(id->first);
  if (p < 0) return Verdict::kOtherId;
  const Msg m = id->first;
  const Verdict v = Open(f, m, node, transfer_id, {}, nullptr);
  if (v != Verdict::kOk) return v;
  const auto& d = f.data;
  AxisRecord r = *into;
  switch (p) {
    case 0: r.position_m = GetVec(d, m, kPositionNames); break;
    case 1:
      r.axis = GetVec(d, m, kAxisNames);
      if (!UnitOk(r.axis)) return Verdict::kBadValue;
      break;
    case 2:
      r.approach = GetVec(d, m, kApproachNames);
      if (!UnitOk(r.approach)) return Verdict::kBadValue;
      break;
    case 3:
      r.rank = static_cast<int>(Get(d, m, "Rank"));
      r.width_m = GetPhys(d, m, "Width");
      r.score_m2 = GetPhys(d, m, "Score");
      break;
    case 5:
      if (f.data[5] != 0 || f.data[6] != 0) return Verdict::kBadValue;  // reserved bits 40..55
      r.epsilon = GetPhys(d, m, "Epsilon");
      r.rank_weight = GetPhys(d, m, "RankWeight");
      break;
    default:
      r.eigen_gap = GetPhys(d, m, "EigenGap");
      r.worst_contact_angle_deg = GetPhys(d, m, "WorstContactAngle");
      r.segment_length_m = GetPhys(d, m, "SegmentLength");
      r.ill_defined = Get(d, m, "IllDefined") != 0;
      r.passed = Get(d, m, "Passed") != 0;
      r.contacts_found = Get(d, m, "ContactsFound") != 0;
      r.force_closure = Get(d, m, "ForceClosure") != 0;
      r.width_ok = Get(d, m, "WidthOk") != 0;
      r.plate_clear = Get(d, m, "PlateClear") != 0;
      break;
  }
  *into = r;
  *part = p;
  *seq = static_cast<uint8_t>(Get(d, m, "Seq"));
  return Verdict::kOk;
}

int TransferFrameCount(int axis_count) { return 2 + kFramesPerAxis * axis_count; }

Msg ExpectedMessage(int index, int axis_count) {
  if (index <= 0) return Msg::kPanelBegin;
  if (index >= 1 + kFramesPerAxis * axis_count) return Msg::kPanelEnd;
  return PartMessage((index - 1) % kFramesPerAxis);
}

uint16_t PanelCrc(std::span<const CanFrame> axis_frames) {
  uint16_t crc = 0xFFFF;
  for (const CanFrame& f : axis_frames) crc = Crc16(std::span<const uint8_t>(f.data.data() + 1, 6), crc);
  return crc;
}

std::vector<CanFrame> EncodeTransfer(const GripperPanel& panel, int node, uint8_t transfer_id) {
  CheckPanel(panel);
  const int n = static_cast<int>(panel.axes.size());
  std::vector<CanFrame> frames;
  frames.reserve(static_cast<size_t>(TransferFrameCount(n)));
  frames.emplace_back();  // Begin, once the panel CRC is known
  for (int i = 0; i < n; ++i)
    for (int p = 0; p < kFramesPerAxis; ++p) {
      const int k = 1 + kFramesPerAxis * i + p;
      frames.push_back(EncodeAxisPart(panel.axes[static_cast<size_t>(i)], p, static_cast<uint8_t>(k & 0xFF),
                                      transfer_id, node));
    }
  const uint16_t crc = PanelCrc(std::span<const CanFrame>(frames).subspan(1));
  PanelBegin b;
  b.transfer_id = transfer_id;
  b.axis_count = n;
  b.panel_crc = crc;
  b.frame = panel.frame;
  frames[0] = Encode(b, node);
  PanelEnd e;
  e.seq = static_cast<uint8_t>(frames.size() & 0xFF);
  e.transfer_id = transfer_id;
  e.axis_count = n;
  e.panel_crc = crc;
  frames.push_back(Encode(e, node));
  return frames;
}

}  // namespace gripper

// ---- records ------------------------------------------------------------------------------------

std::string_view ToString(PanelFrame f) { return f == PanelFrame::kTable ? "table" : "robot"; }

namespace {

using gripper::Msg;

void CheckValue(size_t index, const AxisRecord& r, Msg m, std::string_view signal, std::string_view field, double v) {
  const gripper::SignalSpec& s = gripper::Signal(m, signal);
  const double q = std::round((v - s.offset) / s.scale) * s.scale + s.offset;
  if (!std::isfinite(v) || q < s.min - 1e-12 || q > s.max + 1e-12)
    throw InputError(fmt::format("gripper panel: axis {} (rank {}): {} = {} is outside {}..{}{}{} (the range of CAN "
                                 "signal {}.{}; see firmware_iface/gripper.dbc)",
                                 index, r.rank, field, v, s.min, s.max, s.unit.empty() ? "" : " ", s.unit,
                                 gripper::Spec(m).name, signal));
}

double Quant(Msg m, std::string_view signal, double v) {
  const gripper::SignalSpec& s = gripper::Signal(m, signal);
  const int64_t raw = std::llround((v - s.offset) / s.scale);
  return static_cast<double>(raw) * s.scale + s.offset;
}

std::string Num(double v) { return fmt::format("{:.10g}", v); }
// For the signals of resolution 1/65535 (10 digits would lose up to 5e-11 of the quantised value).
std::string Fine(double v) { return fmt::format("{:.15g}", v); }
std::string Vec(const std::array<double, 3>& v) { return fmt::format("[{:.10g},{:.10g},{:.10g}]", v[0], v[1], v[2]); }
const char* Bool(bool b) { return b ? "true" : "false"; }

}  // namespace

void CheckPanel(const GripperPanel& panel) {
  if (panel.axes.empty()) throw InputError("gripper panel: no axes to send (the panel is empty)");
  if (panel.axes.size() > static_cast<size_t>(gripper::kMaxAxes))
    throw InputError(fmt::format("gripper panel: {} axes; the protocol carries at most {}", panel.axes.size(),
                                 gripper::kMaxAxes));
  const char* xyz[] = {"x", "y", "z"};
  for (size_t i = 0; i < panel.axes.size(); ++i) {
    const AxisRecord& r = panel.axes[i];
    if (r.rank < 1 || r.rank > 255)
      throw InputError(fmt::format("gripper panel: axis {}: rank {} is outside 1..255", i, r.rank));
    for (size_t c = 0; c < 3; ++c) {
      CheckValue(i, r, Msg::kAxisPosition, gripper::kPositionNames[c], fmt::format("position_m.{}", xyz[c]),
                 r.position_m[c]);
      CheckValue(i, r, Msg::kAxisDirection, gripper::kAxisNames[c], fmt::format("axis.{}", xyz[c]), r.axis[c]);
      CheckValue(i, r, Msg::kAxisApproach, gripper::kApproachNames[c], fmt::format("approach.{}", xyz[c]),
                 r.approach[c]);
    }
    for (const auto* v : {&r.axis, &r.approach}) {
      const double n = std::sqrt((*v)[0] * (*v)[0] + (*v)[1] * (*v)[1] + (*v)[2] * (*v)[2]);
      if (std::abs(n - 1) > 1e-3)
        throw InputError(fmt::format("gripper panel: axis {} (rank {}): {} has length {}, not a unit vector", i, r.rank,
                                     v == &r.axis ? "axis" : "approach", n));
    }
    CheckValue(i, r, Msg::kAxisQuality, "Width", "width_m", r.width_m);
    CheckValue(i, r, Msg::kAxisQuality, "Score", "score_m2", r.score_m2);
    CheckValue(i, r, Msg::kAxisChecks, "EigenGap", "eigen_gap", r.eigen_gap);
    CheckValue(i, r, Msg::kAxisChecks, "WorstContactAngle", "worst_contact_angle_deg", r.worst_contact_angle_deg);
    CheckValue(i, r, Msg::kAxisChecks, "SegmentLength", "segment_length_m", r.segment_length_m);
    CheckValue(i, r, Msg::kAxisGrasp, "Epsilon", "epsilon", r.epsilon);
    CheckValue(i, r, Msg::kAxisGrasp, "RankWeight", "rank_weight", r.rank_weight);
  }
}

AxisRecord QuantiseAxis(const AxisRecord& r) {
  AxisRecord q = r;
  for (size_t c = 0; c < 3; ++c) {
    q.position_m[c] = Quant(Msg::kAxisPosition, gripper::kPositionNames[c], r.position_m[c]);
    q.axis[c] = Quant(Msg::kAxisDirection, gripper::kAxisNames[c], r.axis[c]);
    q.approach[c] = Quant(Msg::kAxisApproach, gripper::kApproachNames[c], r.approach[c]);
  }
  q.width_m = Quant(Msg::kAxisQuality, "Width", r.width_m);
  q.score_m2 = Quant(Msg::kAxisQuality, "Score", r.score_m2);
  q.eigen_gap = Quant(Msg::kAxisChecks, "EigenGap", r.eigen_gap);
  q.worst_contact_angle_deg = Quant(Msg::kAxisChecks, "WorstContactAngle", r.worst_contact_angle_deg);
  q.segment_length_m = Quant(Msg::kAxisChecks, "SegmentLength", r.segment_length_m);
  q.epsilon = Quant(Msg::kAxisGrasp, "Epsilon", r.epsilon);
  q.rank_weight = Quant(Msg::kAxisGrasp, "RankWeight", r.rank_weight);
  return q;
}

GripperPanel QuantisePanel(const GripperPanel& panel) {
  GripperPanel q = panel;
  for (auto& a : q.axes) a = QuantiseAxis(a);
  return q;
}

std::string PanelToJsonLines(const GripperPanel& panel) {
  std::string out = fmt::format(R"({{"format":"ngarig-gripper-panel","version":2,"frame":"{}","axes":{}}})",
                                ToString(panel.frame), panel.axes.size());
  out += "\n";
  for (const AxisRecord& raw : panel.axes) {
    const AxisRecord a = QuantiseAxis(raw);
    out += fmt::format(
        R"({{"rank":{},"position_m":{},"axis":{},"approach":{},"width_m":{},"score_m2":{},"eigen_gap":{},)"
        R"("segment_length_m":{},"worst_contact_angle_deg":{},"ill_defined":{},"passed":{},"contacts_found":{},)"
        R"("force_closure":{},"width_ok":{},"plate_clear":{},"epsilon":{},"rank_weight":{}}})",
        a.rank, Vec(a.position_m), Vec(a.axis), Vec(a.approach), Num(a.width_m), Num(a.score_m2), Num(a.eigen_gap),
        Num(a.segment_length_m), Num(a.worst_contact_angle_deg), Bool(a.ill_defined), Bool(a.passed),
        Bool(a.contacts_found), Bool(a.force_closure), Bool(a.width_ok), Bool(a.plate_clear), Fine(a.epsilon),
        Fine(a.rank_weight));
    out += "\n";
  }
  return out;
}

}  // namespace ngarig::fw
