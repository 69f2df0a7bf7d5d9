#pragma once
// The panel export to the gripper controller over CAN (issue #8), and the appliance frames of
// issue #9 (the panel's start button, the rig's status), in one protocol:
//
//   - frame layouts: firmware_iface/gripper.dbc (checked against gripper::Messages() by
//     tests/firmware_iface/gripper_export_test.cc, so the file and this code cannot drift);
//   - the transfer (sequence counter, CRC-8 per frame, CRC-16 over the panel, selective
//     acknowledgement, retransmission): docs/gripper-export.md.
//
// The sender (GripperExporter, master side) is a non-blocking state machine: it is fed the
// frames received (OnFrame) and polled (Poll) against an injectable fw::Clock; it never blocks
// and never reads the system clock. ExportPanel() is the blocking edge loop for the CLI. The
// receiver is sim::SimGripper (sim/include/ngarig/sim/sim_gripper.h).
//
// This header knows nothing of the planner: an axis is a plain AxisRecord (the app converts
// axes.json into records, app/src/axes_records.h).
#include <array>
#include <chrono>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "ngarig/firmware_iface/can_bus.h"
#include "ngarig/firmware_iface/can_frame.h"
#include "ngarig/firmware_iface/clock.h"

namespace ngarig::fw {

// One grasping axis as the gripper controller receives it. Ranges and resolutions are those of
// the CAN signals (gripper.dbc); CheckPanel() rejects what does not fit, nothing is clipped.
struct AxisRecord {
  int rank = 1;                                 // 1 = best; 1..255
  std::array<double, 3> position_m{0, 0, 0};    // grasp centre, m; each in [-3.2767, 3.2767], 0.1 mm
  std::array<double, 3> axis{0, 0, 1};          // unit grasping axis u; components 1/32767
  std::array<double, 3> approach{0, 0, -1};     // unit approach direction of the hand; 1/32767
  double width_m = 0;                           // grasp width (between the contacts), 0..6.5535 m, 0.1 mm
  double score_m2 = 0;                          // ranking score, 0..16.777215 m^2, 1 mm^2
  double eigen_gap = 0;                         // criterion eigen-gap, 0..1, 1e-4
  double segment_length_m = 0;                  // confined axis length, 0..6.5535 m, 0.1 mm
  double worst_contact_angle_deg = 0;           // 0..180 deg, 0.05 deg
  bool ill_defined = false;                     // eigen_gap below the planner's threshold
  bool passed = false;                          // every grasp check passed
  bool contacts_found = false;
  bool force_closure = false;
  bool width_ok = false;
  bool plate_clear = false;
  double epsilon = 0;                           // Ferrari-Canny epsilon of the grasp's contacts, 0..1, 1/65535
  double rank_weight = 1;                       // the planner's rank weight (score x weight ranks), 0..1, 1e-4
  bool operator==(const AxisRecord&) const = default;
};

// The coordinate frame of the positions and directions of a panel.
enum class PanelFrame : uint8_t { kRobot = 0, kTable = 1 };
std::string_view ToString(PanelFrame f);

struct GripperPanel {
  PanelFrame frame = PanelFrame::kRobot;
  std::vector<AxisRecord> axes;  // 1..100 axes, in panel order (rank order)
  bool operator==(const GripperPanel&) const = default;
};

// Throws InputError naming the axis (by index and rank) and the field when a value is not finite,
// out of its signal's range, or a direction is not a unit vector (|n - 1| > 1e-3); also for an
// empty panel or one of more than 100 axes.
void CheckPanel(const GripperPanel& panel);
// The record exactly as the receiver decodes it: every field rounded to its resolution (the
// direction components are rounded one by one; the result stays unit within 1e-4).
AxisRecord QuantiseAxis(const AxisRecord& record);
GripperPanel QuantisePanel(const GripperPanel& panel);

// The panel as JSON lines (docs/gripper-export.md): a header line
//   {"format":"ngarig-gripper-panel","version":1,"frame":"robot","axes":N}
// then one object per axis, every number the quantised value (so a file holds exactly what the
// CAN transfer delivers). The simulated controller stores what it received in this form.
std::string PanelToJsonLines(const GripperPanel& panel);

namespace gripper {

// ---- identifiers ---------------------------------------------------------------------------
// 11-bit ids 0x680..0x6DF: the one block that CiA 301's predefined connection set neither
// assigns (SDO ends at 0x67F, heartbeat starts at 0x700) nor restricts (0x6E0..0x6FF and
// 0x780..0x7FF, with LSS 0x7E4/0x7E5, are restricted). id = 0x680 + 8 * message + (node - 1).
inline constexpr uint32_t kIdBlockFirst = 0x680;
inline constexpr uint32_t kIdBlockLast = 0x6DF;
inline constexpr int kMaxNode = 8;
inline constexpr int kMaxAxes = 100;
inline constexpr int kFramesPerAxis = 6;
inline constexpr int kMaxWindow = 16;  // frames acknowledged selectively beyond NextExpected
// 2: a sixth axis part (AXIS_GRASP: epsilon, rank weight); a version-1 controller rejects the
// transfer at PANEL_BEGIN (its Version check), not halfway through.
inline constexpr uint8_t kProtocolVersion = 2;

enum class Msg : uint8_t {
  kPanelBegin = 0,    // master -> gripper: starts a transfer
  kAxisPosition = 1,  // master -> gripper: axis i, part 0
  kAxisDirection = 2, // part 1
  kAxisApproach = 3,  // part 2
  kAxisQuality = 4,   // part 3
  kAxisChecks = 5,    // part 4
  kPanelEnd = 6,      // master -> gripper: ends a transfer
  kPanelAck = 7,      // gripper -> master: selective acknowledgement and transfer status
  kPanelStart = 8,    // panel button -> master (issue #9, `ngarig serve`)
  kRigStatus = 9,     // master -> panel: busy / done / error code (issue #9)
  kAxisGrasp = 10,    // master -> gripper: axis part 5 (grasp quality, protocol version 2)
};
inline constexpr int kMessageCount = 11;

// The CAN id of message m for gripper node 1..kMaxNode.
uint32_t CanId(Msg m, int node);
// The message and node of a standard id in the block; nullopt for any other id.
std::optional<std::pair<Msg, int>> ParseId(uint32_t id);

// ---- signal layout (the C++ side of gripper.dbc) -------------------------------------------
// Intel byte order (DBC @1): a signal's raw value occupies bits start_bit .. start_bit+length-1
// of the little-endian 64-bit payload. physical = raw * scale + offset.
struct SignalSpec {
  std::string_view name;
  int start_bit = 0;
  int length = 0;
  bool is_signed = false;
  double scale = 1;
  double offset = 0;
  double min = 0, max = 0;  // physical range accepted
  std::string_view unit;
};
struct MessageSpec {
  Msg msg = Msg::kPanelBegin;
  std::string_view name;    // as in the DBC
  std::string_view sender;  // DBC node: NGARIG, GRIPPER or PANEL
  std::vector<SignalSpec> signals;  // every message is 8 bytes; the last signal is Crc (bits 56..63)
};
const std::vector<MessageSpec>& Messages();  // indexed by Msg
const MessageSpec& Spec(Msg m);
const SignalSpec& Signal(Msg m, std::string_view name);  // throws std::out_of_range

uint64_t ReadRaw(const std::array<uint8_t, 8>& data, const SignalSpec& s);  // unsigned bits
int64_t ReadSigned(const std::array<uint8_t, 8>& data, const SignalSpec& s);  // sign-extended if signed
void WriteRaw(std::array<uint8_t, 8>& data, const SignalSpec& s, int64_t raw);  // raw must fit

// ---- checksums -----------------------------------------------------------------------------
// CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, xorout 0xFF; check("123456789") = 0x4B).
uint8_t Crc8(std::span<const uint8_t> bytes);
// CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no xorout; check = 0x29B1).
uint16_t Crc16(std::span<const uint8_t> bytes, uint16_t crc = 0xFFFF);
// The Crc signal of a frame: Crc8 over {id & 0xFF, id >> 8, key, data[0..6]}. key is the
// transfer id for the panel messages (so a frame of another transfer fails), 0 for PanelStart
// and RigStatus.
uint8_t FrameCrc(uint32_t can_id, uint8_t key, const std::array<uint8_t, 8>& data);

// ---- messages ------------------------------------------------------------------------------
enum class Verdict : uint8_t {
  kOk,
  kOtherId,       // not this message for this node (another id, extended, error or RTR frame)
  kBadLength,     // DLC is not 8
  kBadChecksum,   // Crc does not match
  kBadValue,      // a field out of its range (a version, a count, a non-unit direction, ...)
};
std::string_view ToString(Verdict v);

struct PanelBegin {
  uint8_t seq = 0;          // sequence counter: frame index mod 256 (0 for Begin)
  uint8_t transfer_id = 0;
  int axis_count = 0;       // 1..100
  uint16_t panel_crc = 0;   // CRC-16 of the axis frames (PanelCrc)
  PanelFrame frame = PanelFrame::kRobot;
  int version = kProtocolVersion;
  bool operator==(const PanelBegin&) const = default;
};
struct PanelEnd {
  uint8_t seq = 0;
  uint8_t transfer_id = 0;
  int axis_count = 0;
  uint16_t panel_crc = 0;
  bool operator==(const PanelEnd&) const = default;
};
enum class AckStatus : uint8_t { kReceiving = 0, kStored = 1, kRejected = 2, kStoreFailed = 3 };
std::string_view ToString(AckStatus s);
struct PanelAck {
  uint8_t counter = 0;          // increments with every ack sent
  uint8_t transfer_id = 0;
  int next_expected = 0;        // every frame with a lower index has been received, 0..65535
  uint16_t received_mask = 0;   // bit k: frame next_expected + 1 + k has been received
  AckStatus status = AckStatus::kReceiving;
  bool operator==(const PanelAck&) const = default;
};
enum class StartCommand : uint8_t { kStart = 1, kAbort = 2 };
struct PanelStart {
  uint8_t counter = 0;  // increments with every press, so a repeated frame is recognised
  StartCommand command = StartCommand::kStart;
  uint8_t button = 0;   // which button of the panel, 0..255
  bool operator==(const PanelStart&) const = default;
};
enum class RigState : uint8_t { kIdle = 0, kBusy = 1, kDone = 2, kError = 3 };
enum class RigStage : uint8_t { kNone = 0, kScan = 1, kCalibrate = 2, kReconstruct = 3, kPlan = 4, kExport = 5 };
struct RigStatus {
  uint8_t counter = 0;        // increments with every status frame
  RigState state = RigState::kIdle;
  RigStage stage = RigStage::kNone;
  int progress_percent = 0;   // 0..100
  // 0 none; else exit code * 256 + detail (0x1xx job failed, 0x2xx bad input, 0x3xx hardware fault)
  uint16_t error_code = 0;
  int axes = 0;               // axes found by the last run, 0..255
  bool operator==(const RigStatus&) const = default;
};

CanFrame Encode(const PanelBegin& m, int node);
CanFrame Encode(const PanelEnd& m, int node);
CanFrame Encode(const PanelAck& m, int node);
CanFrame Encode(const PanelStart& m, int node);
CanFrame Encode(const RigStatus& m, int node);
// Each fills *out only when it returns kOk. The key of the checksum is the transfer id carried in
// the frame itself (Begin, End, Ack) or 0 (Start, Status).
Verdict Decode(const CanFrame& f, int node, PanelBegin* out);
Verdict Decode(const CanFrame& f, int node, PanelEnd* out);
Verdict Decode(const CanFrame& f, int node, PanelAck* out);
Verdict Decode(const CanFrame& f, int node, PanelStart* out);
Verdict Decode(const CanFrame& f, int node, RigStatus* out);

// Axis frames: part 0..5 = AxisPosition, AxisDirection, AxisApproach, AxisQuality, AxisChecks, AxisGrasp.
// The record's values must pass CheckPanel.
CanFrame EncodeAxisPart(const AxisRecord& r, int part, uint8_t seq, uint8_t transfer_id, int node);
// Verifies the frame (id, length, checksum with key transfer_id, ranges) and sets the fields of
// *into that the part carries; *part and *seq receive the part number and the sequence counter.
Verdict DecodeAxisPart(const CanFrame& f, int node, uint8_t transfer_id, AxisRecord* into, int* part, uint8_t* seq);

// The frames of one transfer, by index k: 0 PanelBegin, 1 + 6 i + p axis i part p, the last
// (1 + 6 N) PanelEnd; the sequence counter of frame k is k mod 256. Runs CheckPanel.
std::vector<CanFrame> EncodeTransfer(const GripperPanel& panel, int node, uint8_t transfer_id);
int TransferFrameCount(int axis_count);  // 2 + 6 N
// The message of axis part 0..kFramesPerAxis-1, and the part of an axis message (-1 for any other).
Msg PartMessage(int part);
int MessagePart(Msg m);
// The message frame k of a transfer of N axes must be.
Msg ExpectedMessage(int index, int axis_count);
// CRC-16 over bytes 1..6 (between the sequence counter and the Crc) of the axis frames, in order.
uint16_t PanelCrc(std::span<const CanFrame> axis_frames);

}  // namespace gripper

// ---- the sender ------------------------------------------------------------------------------

struct GripperExportOptions {
  // The ranges Check() accepts (also named by app's export options, whose keys differ).
  static constexpr int kMaxRetransmitMs = 10000, kMaxTries = 1000, kMaxAttempts = 10, kMaxTimeoutMs = 600000;
  int node = 1;                                         // gripper controller node, 1..8
  std::chrono::milliseconds retransmit_timeout{50};     // resend an unacknowledged frame after, 1..10000 ms
  int max_tries = 20;                                   // sends of one frame before giving up, 1..1000
  int window = gripper::kMaxWindow;                     // frames in flight beyond NextExpected, 1..16
  std::chrono::milliseconds timeout{10000};             // the whole transfer, 1..600000 ms
  int transfer_id = -1;                                 // 0..255; -1 = derived from the clock and the panel
  int max_attempts = 2;                                 // whole transfers when the receiver rejects, 1..10
  void Check() const;                                   // throws InputError naming the field
};

struct GripperExportStats {
  int frames_in_transfer = 0;   // 2 + 6 N (kFramesPerAxis)
  int frames_sent = 0;          // including retransmissions
  int retransmissions = 0;
  int acks_received = 0;        // acks of this transfer that passed their checksum
  int acks_ignored = 0;         // other transfers, bad checksum, other messages
  int attempts = 1;             // whole transfers started
  std::chrono::nanoseconds elapsed{0};  // clock time from the first Poll to the Stored ack
};

class GripperExporter {
 public:
  // Encodes the panel (CheckPanel: InputError) and checks the options. Nothing is sent before
  // the first Poll. bus and clock are not owned and must outlive the exporter.
  GripperExporter(CanBus& bus, const Clock& clock, const GripperPanel& panel, GripperExportOptions options = {});

  // Feeds one received frame; anything but this node's PanelAck is ignored. Throws
  // CanOperationError when the controller could not store the panel, or rejected it
  // max_attempts times.
  void OnFrame(const CanFrame& frame);
  // Sends what is due (new frames inside the window, retransmissions). Never blocks. Throws
  // CanTimeoutError when a frame was sent max_tries times without an acknowledgement or the
  // transfer took longer than options.timeout.
  void Poll();
  // Drains bus.Receive(0) into OnFrame, then Poll().
  void Step();

  bool done() const { return done_; }
  // Clock time at which Poll has something to do next (a retransmission or the overall timeout).
  std::chrono::nanoseconds NextDeadline() const;
  uint8_t transfer_id() const { return transfer_id_; }
  const GripperExportStats& stats() const { return stats_; }
  const std::vector<CanFrame>& frames() const { return frames_; }

 private:
  struct Slot {
    int tries = 0;
    std::chrono::nanoseconds last_sent{0};
    uint64_t serial = 0;      // order of the last send
    bool acked = false;
    bool fast_resend = false; // resend at the next Poll (a later frame was acknowledged first)
  };
  void StartTransfer(uint8_t transfer_id);
  void Send(int index, std::chrono::nanoseconds now);

  CanBus& bus_;
  const Clock& clock_;
  GripperPanel panel_;
  GripperExportOptions options_;
  uint8_t transfer_id_ = 0;
  std::vector<CanFrame> frames_;
  std::vector<Slot> slots_;
  int next_expected_ = 0;
  uint64_t serial_ = 0;
  bool started_ = false;
  bool done_ = false;
  std::chrono::nanoseconds start_{0};
  GripperExportStats stats_;
};

// The blocking edge loop (CLI): runs an exporter to completion, waiting on bus.Receive until its
// next deadline (at most `poll` at a time). Throws what the exporter throws.
GripperExportStats ExportPanel(CanBus& bus, const Clock& clock, const GripperPanel& panel,
                               const GripperExportOptions& options,
                               std::chrono::nanoseconds poll = std::chrono::milliseconds(5));

}  // namespace ngarig::fw
