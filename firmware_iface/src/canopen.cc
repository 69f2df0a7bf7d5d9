#include "ngarig/firmware_iface/canopen.h"

#include <fmt/format.h>

#include <algorithm>
#include <utility>

#include "ngarig/firmware_iface/error.h"

namespace ngarig::fw {

void CheckNodeId(int node, const std::string& what) {
  if (node < 1 || node > 127) throw InputError(fmt::format("{}: CANopen node id must be in 1..127, got {}", what, node));
}

std::string ToString(NmtState s) {
  switch (s) {
    case NmtState::kBootUp: return "boot-up";
    case NmtState::kStopped: return "stopped";
    case NmtState::kOperational: return "operational";
    case NmtState::kPreOperational: return "pre-operational";
  }
  return fmt::format("unknown NMT state 0x{:02X}", static_cast<unsigned>(s));
}

std::string ToString(NmtCommand c) {
  switch (c) {
    case NmtCommand::kStart: return "start remote node";
    case NmtCommand::kStop: return "stop remote node";
    case NmtCommand::kEnterPreOperational: return "enter pre-operational";
    case NmtCommand::kResetNode: return "reset node";
    case NmtCommand::kResetCommunication: return "reset communication";
  }
  return fmt::format("NMT command 0x{:02X}", static_cast<unsigned>(c));
}

// ---- NMT ----

CanFrame Nmt::Frame(NmtCommand cs, uint8_t node) {
  const uint8_t d[2] = {static_cast<uint8_t>(cs), node};
  return CanFrame::Make(cob::kNmt, d);
}

void Nmt::Command(NmtCommand cs, uint8_t node) { send_(Frame(cs, node)); }

// ---- Heartbeat ----

void HeartbeatOptions::Check() const {
  if (first_timeout <= std::chrono::nanoseconds{0} || first_timeout > std::chrono::minutes(10))
    throw InputError("heartbeat: first_timeout must be in (0, 10 min]");
  if (consumer_time <= std::chrono::nanoseconds{0} || consumer_time > std::chrono::seconds(65))
    throw InputError("heartbeat: consumer_time must be in (0, 65 s] (CiA 301: 16-bit milliseconds)");
  if (held_up_after < std::chrono::nanoseconds{0} || held_up_after > std::chrono::seconds(65))
    throw InputError("heartbeat: held_up_after must be in [0, 65 s]");
}

HeartbeatConsumer::HeartbeatConsumer(uint8_t node, HeartbeatOptions options) : node_(node), options_(options) {
  CheckNodeId(node, "heartbeat consumer");
  options_.Check();
}

void HeartbeatConsumer::set_options(const HeartbeatOptions& o) {
  o.Check();
  options_ = o;
}

void HeartbeatConsumer::Arm() {
  arm_pending_ = true;
  last_alive_.reset();
  longest_gap_ = std::chrono::nanoseconds{0};
  status_ = Status::kWaitingFirst;
  boot_ups_ = 0;
  heard_ = 0;
  heard_since_step_ = false;
  bootup_since_step_ = false;
}

void HeartbeatConsumer::Disarm() {
  status_ = Status::kIdle;
  arm_pending_ = false;
}

bool HeartbeatConsumer::OnFrame(const CanFrame& f) {
  if (f.error || f.rtr || f.extended || f.id != cob::Heartbeat(node_) || f.dlc < 1) return false;
  const uint8_t s = f.data[0] & 0x7F;  // bit 7: node-guarding toggle
  state_ = static_cast<NmtState>(s);
  ++heard_;
  heard_since_step_ = true;
  if (s == static_cast<uint8_t>(NmtState::kBootUp)) {
    ++boot_ups_;
    bootup_since_step_ = true;
  }
  return true;
}

void HeartbeatConsumer::Step(std::chrono::nanoseconds now) {
  if (options_.held_up_after.count() > 0 && last_step_ && now - *last_step_ > options_.held_up_after) {
    deadline_ += now - *last_step_;  // not watched meanwhile: not the producer's silence
    ++held_up_;
  }
  last_step_ = now;
  if (arm_pending_) {
    arm_pending_ = false;
    deadline_ = now + options_.first_timeout;
  }
  if (heard_since_step_) {
    heard_since_step_ = false;
    last_heard_ = now;
    if (status_ == Status::kWaitingFirst || status_ == Status::kAlive) {
      if (bootup_since_step_) {
        // After a boot-up the producer starts with its (maybe just configured) period: allow the
        // first-heartbeat time again.
        status_ = Status::kWaitingFirst;
        deadline_ = now + std::max(options_.first_timeout, options_.consumer_time);
      } else {
        if (status_ == Status::kAlive && last_alive_) longest_gap_ = std::max(longest_gap_, now - *last_alive_);
        status_ = Status::kAlive;
        deadline_ = now + options_.consumer_time;
        last_alive_ = now;
      }
    }
    bootup_since_step_ = false;
  }
  if ((status_ == Status::kWaitingFirst || status_ == Status::kAlive) && now >= deadline_) status_ = Status::kTimedOut;
}

// ---- Heartbeat producer ----

HeartbeatProducer::HeartbeatProducer(uint8_t node, std::chrono::nanoseconds period, SendFn send)
    : node_(node), period_(period), send_(std::move(send)) {
  CheckNodeId(node, "heartbeat producer");
  if (period < std::chrono::milliseconds(1) || period > std::chrono::milliseconds(65535))
    throw InputError("heartbeat producer: period must be in 1..65535 ms");
  if (!send_) throw InputError("heartbeat producer: no send function");
}

void HeartbeatProducer::Start() {
  if (running_) return;
  running_ = true;
  start_pending_ = true;
}

void HeartbeatProducer::Stop() {
  running_ = false;
  start_pending_ = false;
}

void HeartbeatProducer::Step(std::chrono::nanoseconds now) {
  if (!running_) return;
  if (start_pending_) {
    start_pending_ = false;
    next_ = now;
  }
  if (now < next_) return;
  const uint8_t d[1] = {static_cast<uint8_t>(state)};
  try {
    send_(CanFrame::Make(cob::Heartbeat(node_), d));
    ++sent_;
    last_sent_ = now;
  } catch (const std::exception&) {
    ++failed_;
    return;  // tried again at the next Step
  }
  next_ += period_;
  if (next_ <= now) next_ = now + period_;  // missed periods are dropped, not made up
}

// ---- EMCY ----

namespace {

struct CodeName {
  uint16_t code;
  const char* name;
};

// CiA 301 table 21 and CiA 402 (drive) emergency codes.
constexpr CodeName kExact[] = {
    {0x0000, "error reset or no error"},
    {0x1000, "generic error"},
    {0x2000, "current"},
    {0x2100, "current, device input side"},
    {0x2200, "current inside the device"},
    {0x2300, "current, device output side"},
    {0x2310, "continuous over-current"},
    {0x2320, "short circuit / earth leakage"},
    {0x2330, "earth leakage"},
    {0x2340, "short circuit"},
    {0x3000, "voltage"},
    {0x3100, "mains voltage"},
    {0x3110, "mains over-voltage"},
    {0x3120, "mains under-voltage"},
    {0x3200, "voltage inside the device"},
    {0x3210, "DC link over-voltage"},
    {0x3220, "DC link under-voltage"},
    {0x3300, "output voltage"},
    {0x4000, "temperature"},
    {0x4100, "ambient temperature"},
    {0x4200, "device temperature"},
    {0x4210, "excess temperature device"},
    {0x4310, "excess temperature drive"},
    {0x5000, "device hardware"},
    {0x5400, "power section"},
    {0x5500, "data storage"},
    {0x6000, "device software"},
    {0x6100, "internal software"},
    {0x6200, "user software"},
    {0x6300, "data set"},
    {0x6320, "parameter error"},
    {0x7000, "additional modules"},
    {0x7100, "power"},
    {0x7120, "motor blocked"},
    {0x7121, "motor blocked (stall)"},
    {0x7200, "measurement circuit"},
    {0x7300, "sensor"},
    {0x7305, "incremental sensor 1 fault"},
    {0x7310, "speed sensor"},
    {0x7320, "position sensor"},
    {0x7400, "computation circuit"},
    {0x7500, "communication"},
    {0x7600, "data storage"},
    {0x8000, "monitoring"},
    {0x8100, "communication"},
    {0x8110, "CAN overrun (objects lost)"},
    {0x8120, "CAN in error passive mode"},
    {0x8130, "life guard error or heartbeat error"},
    {0x8140, "recovered from bus off"},
    {0x8150, "CAN-ID collision"},
    {0x8200, "protocol error"},
    {0x8210, "PDO not processed due to length error"},
    {0x8220, "PDO length exceeded"},
    {0x8230, "DAM MPDO not processed, destination object not available"},
    {0x8240, "unexpected SYNC data length"},
    {0x8250, "RPDO timeout"},
    {0x8300, "torque control"},
    {0x8400, "velocity speed controller"},
    {0x8500, "position controller"},
    {0x8600, "positioning controller"},
    {0x8611, "following error"},
    {0x8612, "reference limit"},
    {0x8700, "sync controller"},
    {0x8800, "winding controller"},
    {0x9000, "external error"},
    {0xF000, "additional functions"},
    {0xFF00, "device specific"},
};

const char* FindName(uint16_t code) {
  for (const auto& e : kExact)
    if (e.code == code) return e.name;
  return nullptr;
}

}  // namespace

std::string EmcyCodeName(uint16_t code) {
  if (const char* n = FindName(code)) return n;
  // Fall back to the class: 0xABCx -> 0xABC0, 0xABxx -> 0xAB00, 0xAxxx -> 0xA000.
  for (uint16_t mask : {uint16_t{0xFFF0}, uint16_t{0xFF00}, uint16_t{0xF000}}) {
    if (const char* n = FindName(static_cast<uint16_t>(code & mask))) {
      if ((code & 0xFF00) == 0xFF00) return "device specific";
      return std::string(n) + " (class)";
    }
  }
  return "unknown";
}

std::string ErrorRegisterText(uint8_t reg) {
  static constexpr const char* kBits[8] = {"generic",         "current", "voltage",  "temperature",
                                           "communication",   "device profile specific",
                                           "reserved",        "manufacturer specific"};
  std::string out;
  for (int b = 0; b < 8; ++b) {
    if (reg & (1u << b)) {
      if (!out.empty()) out += ", ";
      out += kBits[b];
    }
  }
  return out.empty() ? "none" : out;
}

std::string EmcyRecord::Describe() const {
  std::string mfr;
  for (uint8_t b : manufacturer) mfr += fmt::format("{:02X}", b);
  return fmt::format("EMCY 0x{:04X} {} (error register 0x{:02X}: {}; manufacturer bytes {})", code, EmcyCodeName(code),
                     error_register, ErrorRegisterText(error_register), mfr);
}

EmcyConsumer::EmcyConsumer(uint8_t node, size_t history_capacity) : node_(node), capacity_(history_capacity) {
  CheckNodeId(node, "EMCY consumer");
  if (capacity_ == 0) throw InputError("EMCY consumer: history capacity must be at least 1");
}

bool EmcyConsumer::OnFrame(const CanFrame& f) {
  if (f.error || f.rtr || f.extended || f.id != cob::Emcy(node_) || f.dlc < 2) return false;
  EmcyRecord r;
  r.code = GetLe16(f.data.data());
  r.error_register = f.dlc >= 3 ? f.data[2] : 0;
  for (size_t i = 0; i < 5; ++i) r.manufacturer[i] = (3 + i < f.dlc) ? f.data[3 + i] : 0;
  r.at = last_now_;
  history_.push_back(r);
  ++count_;
  ++unstamped_;
  while (history_.size() > capacity_) history_.pop_front();
  unstamped_ = std::min(unstamped_, history_.size());
  return true;
}

void EmcyConsumer::Step(std::chrono::nanoseconds now) {
  last_now_ = now;
  for (size_t i = 0; i < unstamped_; ++i) history_[history_.size() - 1 - i].at = now;
  unstamped_ = 0;
}

std::optional<EmcyRecord> EmcyConsumer::last() const {
  if (history_.empty()) return std::nullopt;
  return history_.back();
}

std::optional<EmcyRecord> EmcyConsumer::active() const {
  if (history_.empty() || history_.back().code == 0) return std::nullopt;
  return history_.back();
}

void EmcyConsumer::Clear() {
  history_.clear();
  unstamped_ = 0;
}

}  // namespace ngarig::fw
