#include "ngarig/firmware_iface/cia402.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <array>
#include <cstdlib>
#include <stdexcept>
#include <utility>

#include "ngarig/firmware_iface/canopen_error.h"
#include "ngarig/firmware_iface/error.h"
#include "ngarig/firmware_iface/pdo.h"
#include "ngarig/util/units.h"

namespace ngarig::fw {

using namespace cia402;
using std::chrono::nanoseconds;

namespace {

// A waiting step's clock: set at the step's first call, its deadline from then and the status stamp then
// (a status is fresh when its stamp is newer than `mark`).
struct WaitClock {
  bool started = false;
  nanoseconds deadline{0};
  uint64_t mark = 0;
  void StartOnce(nanoseconds now, nanoseconds timeout, uint64_t marker) {
    if (started) return;
    started = true;
    deadline = now + timeout;
    mark = marker;
  }
};

}  // namespace

// ---- statusword / controlword ----

DriveState DecodeStatusword(uint16_t sw) {
  // CiA 402 table "state coding" — the 0x4F rows first, then the 0x6F rows.
  switch (sw & 0x4F) {
    case 0x00: return DriveState::kNotReadyToSwitchOn;
    case 0x40: return DriveState::kSwitchOnDisabled;
    case 0x0F: return DriveState::kFaultReactionActive;
    case 0x08: return DriveState::kFault;
    default: break;
  }
  switch (sw & 0x6F) {
    case 0x21: return DriveState::kReadyToSwitchOn;
    case 0x23: return DriveState::kSwitchedOn;
    case 0x27: return DriveState::kOperationEnabled;
    case 0x07: return DriveState::kQuickStopActive;
    default: return DriveState::kUnknown;
  }
}

std::string ToString(DriveState s) {
  switch (s) {
    case DriveState::kNotReadyToSwitchOn: return "Not ready to switch on";
    case DriveState::kSwitchOnDisabled: return "Switch on disabled";
    case DriveState::kReadyToSwitchOn: return "Ready to switch on";
    case DriveState::kSwitchedOn: return "Switched on";
    case DriveState::kOperationEnabled: return "Operation enabled";
    case DriveState::kQuickStopActive: return "Quick stop active";
    case DriveState::kFaultReactionActive: return "Fault reaction active";
    case DriveState::kFault: return "Fault";
    case DriveState::kUnknown: return "unknown state";
  }
  return "unknown state";
}

bool PowerStageOff(uint16_t sw) {
  switch (DecodeStatusword(sw)) {
    case DriveState::kNotReadyToSwitchOn:
    case DriveState::kSwitchOnDisabled:
    case DriveState::kReadyToSwitchOn:
    case DriveState::kSwitchedOn:
    case DriveState::kFault: return true;
    default: return false;
  }
}

std::optional<uint16_t> StatuswordInFrame(const CanFrame& f, uint8_t node) {
  if (f.error || f.rtr) return std::nullopt;
  if (f.id == 0x180u + node && f.dlc >= 2) return GetLe16(f.data.data());
  if (f.id == 0x580u + node && f.dlc == 8 && (f.data[0] & 0xE3) == 0x43 && f.data[1] == 0x41 && f.data[2] == 0x60 &&
      f.data[3] == 0)
    return GetLe16(f.data.data() + 4);
  return std::nullopt;
}

std::string DescribeStatusword(uint16_t sw) {
  std::string flags;
  auto add = [&](uint16_t bit, const char* name) {
    if (sw & bit) {
      if (!flags.empty()) flags += ", ";
      flags += name;
    }
  };
  add(kSwVoltageEnabled, "voltage enabled");
  add(kSwWarning, "warning");
  add(kSwRemote, "remote");
  add(kSwTargetReached, "target reached");
  add(kSwInternalLimit, "internal limit active");
  add(kSwSetPointAcknowledge, "set-point acknowledge");
  add(kSwFollowingError, "following error");
  return fmt::format("0x{:04X} ({}{}{})", sw, ToString(DecodeStatusword(sw)), flags.empty() ? "" : "; ", flags);
}

std::string DescribeControlword(uint16_t cw) {
  const char* cmd = "";
  if (cw & 0x80)
    cmd = "Fault reset";
  else if ((cw & 0x02) == 0)
    cmd = "Disable voltage";
  else if ((cw & 0x06) == 0x02)
    cmd = "Quick stop";
  else if ((cw & 0x0F) == 0x06)
    cmd = "Shutdown";
  else if ((cw & 0x0F) == 0x07)
    cmd = "Switch on";
  else if ((cw & 0x0F) == 0x0F)
    cmd = "Enable operation";
  std::string extra;
  if (cw & kCwNewSetPoint) extra += ", bit 4 (new set-point / homing start)";
  if (cw & kCwChangeSetImmediately) extra += ", bit 5 (change set immediately)";
  if (cw & kCwRelative) extra += ", bit 6 (relative)";
  if (cw & kCwHalt) extra += ", bit 8 (halt)";
  return fmt::format("0x{:04X} ({}{})", cw, cmd, extra);
}

void Cia402Options::Check() const {
  auto in = [](nanoseconds v, nanoseconds lo, nanoseconds hi, const char* name) {
    if (v < lo || v > hi)
      throw InputError(fmt::format("CiA 402 options: {} must be in {}..{} ms, got {} ms", name, util::WholeMs(lo), util::WholeMs(hi), util::WholeMs(v)));
  };
  in(state_timeout, std::chrono::milliseconds(1), std::chrono::seconds(60), "state_timeout");
  in(setpoint_ack_timeout, std::chrono::milliseconds(1), std::chrono::seconds(60), "setpoint_ack_timeout");
  in(pdo_resend_interval, std::chrono::milliseconds(0), std::chrono::seconds(10), "pdo_resend_interval");
  in(poll_period, nanoseconds{0}, std::chrono::seconds(1), "poll_period");
  if (max_fault_resets < 0 || max_fault_resets > 10)
    throw InputError("CiA 402 options: max_fault_resets must be in 0..10");
  in(halt_timeout, std::chrono::milliseconds(1), std::chrono::seconds(60), "halt_timeout");
  in(quick_stop_timeout, std::chrono::milliseconds(1), std::chrono::seconds(60), "quick_stop_timeout");
  in(halt_resend_period, std::chrono::milliseconds(1), std::chrono::seconds(10), "halt_resend_period");
  in(halt_sdo_probe_after, std::chrono::milliseconds(1), std::chrono::seconds(60), "halt_sdo_probe_after");
}

// ---- master ----

Cia402Master::Cia402Master(uint8_t node, SdoClient& sdo, SendFn send, Cia402Options options,
                           const EmcyConsumer* emcy)
    : node_(node), sdo_(sdo), send_(std::move(send)), options_(options), emcy_(emcy), alive_(std::make_shared<int>(0)) {
  CheckNodeId(node, "CiA 402 master");
  options_.Check();
  if (!send_) throw InputError("CiA 402 master: no send function");
  UseDefaultLayout();
}

Cia402Master::~Cia402Master() = default;

void Cia402Master::Reset() {
  sdo_.CancelAll();
  steps_.clear();
  halt_.reset();
  op_state_ = OpState::kIdle;
  op_name_.clear();
  op_error_ = nullptr;
  background_error_ = nullptr;
  status_ = DriveStatus{};
  pdo_mode_ = false;
  rpdo_sent_ = false;
  transport_ready_ = false;
  fallback_reason_.clear();
  UseDefaultLayout();
  mapping_source_.clear();
  mode_ = 0;
  setpoint_acked_ = false;
  cw_writes_inflight_ = 0;
  polling_ = false;
  poll_inflight_ = false;
}

std::exception_ptr Cia402Master::TakeBackgroundError() { return std::exchange(background_error_, nullptr); }

std::string Cia402Master::EmcyText() const {
  if (!emcy_) return "no EMCY consumer";
  if (auto r = emcy_->last()) return r->Describe();
  return "no EMCY received";
}

uint16_t Cia402Master::EmcyCode() const {
  if (emcy_)
    if (auto r = emcy_->last()) return r->code;
  return 0;
}

void Cia402Master::PublishStatus(uint16_t sw, int32_t pos, uint64_t stamp) {
  const bool changed = !status_.valid || sw != status_.statusword;
  status_.valid = true;
  status_.statusword = sw;
  status_.position = pos;
  status_.stamp = stamp;
  if (changed) spdlog::trace("node {}: statusword {}", node_, DescribeStatusword(sw));
}

bool Cia402Master::OnFrame(const CanFrame& f) {
  if (f.error || f.rtr || f.extended || !pdo_mode_ || f.id != tpdo_.can_id()) return false;
  const int sw_off = tpdo_.Offset(kStatusword, 0), pos_off = tpdo_.Offset(kPositionActual, 0);
  if (sw_off < 0 || f.dlc < sw_off + 2) return true;  // too short: not processed (CiA 301)
  const uint16_t sw = GetLe16(f.data.data() + sw_off);
  const int32_t pos =
      pos_off >= 0 && f.dlc >= pos_off + 4 ? static_cast<int32_t>(GetLe32(f.data.data() + pos_off)) : status_.position;
  PublishStatus(sw, pos, ++stamp_);
  return true;
}

void Cia402Master::SendControlword(uint16_t cw) {
  last_cw_ = cw;
  if (pdo_mode_) {
    send_(RpdoFrame(cw));
    rpdo_sent_ = true;
    next_resend_ = now_ + options_.pdo_resend_interval;
  } else {
    ++cw_writes_inflight_;
    sdo_.Download(kControlword, 0, SdoBytesU16(cw), [this, alive = std::weak_ptr<int>(alive_)](const SdoResult& r) {
      if (alive.expired()) return;
      if (cw_writes_inflight_ > 0) --cw_writes_inflight_;
      if (!r.ok() && !background_error_) background_error_ = r.error;
    });
  }
  marker_ = stamp_;
  spdlog::trace("node {}: controlword {}", node_, DescribeControlword(cw));
}

// PDOs are unconfirmed: while an operation waits for the drive to answer a controlword sent by RPDO1
// (a state transition, the set-point edge or its release, homing's start), RPDO1 goes out again as it
// is, every pdo_resend_interval. The same controlword and target again are no new edge and no new
// command, so a lost frame costs one interval instead of failing the operation.
void Cia402Master::MaybeResendRpdo(nanoseconds now) {
  if (!pdo_mode_ || !rpdo_sent_ || options_.pdo_resend_interval.count() == 0 || now < next_resend_) return;
  next_resend_ = now + options_.pdo_resend_interval;
  ++rpdo_resends_;
  spdlog::debug("node {}: RPDO1 sent again ({}), no answer yet", node_, DescribeControlword(last_cw_));
  send_(RpdoFrame(last_cw_));  // the marker stays: an answer must still be newer than the first send
}

CanFrame Cia402Master::RpdoFrame(uint16_t cw) const {
  std::array<uint8_t, 8> d{};
  const int cw_off = rpdo_.Offset(kControlword, 0), t_off = rpdo_.Offset(kTargetPosition, 0);
  if (cw_off >= 0) PutLe16(d.data() + cw_off, cw);
  if (t_off >= 0) PutLe32(d.data() + t_off, static_cast<uint32_t>(target_));
  return CanFrame::Make(rpdo_.can_id(), std::vector<uint8_t>(d.begin(), d.begin() + static_cast<std::ptrdiff_t>(rpdo_.Bytes())));
}

std::string Cia402PdoLayoutProblem(const PdoLayout& rpdo, const PdoLayout& tpdo) {
  if (!rpdo.valid()) return "RPDO1 is disabled (" + rpdo.Describe() + ")";
  if (!tpdo.valid()) return "TPDO1 is disabled (" + tpdo.Describe() + ")";
  if (rpdo.transmission_type < 254)
    return fmt::format("RPDO1 is synchronous (type {}): ngarig sends no SYNC", static_cast<int>(rpdo.transmission_type));
  if (tpdo.transmission_type < 254)
    return fmt::format("TPDO1 is synchronous (type {}): ngarig sends no SYNC", static_cast<int>(tpdo.transmission_type));
  if (rpdo.Bytes() > 8 || tpdo.Bytes() > 8) return "a PDO maps more than 64 bits";
  bool cw = false, target = false;
  for (const PdoEntry& e : rpdo.entries) {
    if (e.index == kControlword && e.sub == 0 && e.bits == 16)
      cw = true;
    else if (e.index == kTargetPosition && e.sub == 0 && e.bits == 32)
      target = true;
    else
      return fmt::format("RPDO1 maps 0x{:04X}:{:02X}, which ngarig does not write (only the controlword 0x6040 and "
                         "the target 0x607A)",
                         e.index, e.sub);
  }
  if (!cw || !target) return "RPDO1 does not map both the controlword 0x6040 and the target position 0x607A";
  if (rpdo.Offset(kControlword, 0) < 0 || rpdo.Offset(kTargetPosition, 0) < 0) return "RPDO1 objects are not byte-aligned";
  const int sw = tpdo.Offset(kStatusword, 0), pos = tpdo.Offset(kPositionActual, 0);
  if (sw < 0 || pos < 0) return "TPDO1 does not map the statusword 0x6041 and the position actual 0x6064 (byte-aligned)";
  for (const PdoEntry& e : tpdo.entries)
    if ((e.index == kStatusword && e.bits != 16) || (e.index == kPositionActual && e.bits != 32))
      return "TPDO1 maps the statusword or position with an unexpected length";
  if (rpdo.can_id() == tpdo.can_id()) return "RPDO1 and TPDO1 have the same CAN id";
  return {};
}

void Cia402Master::SendSetPoint(uint16_t cw, int32_t target) {
  target_ = target;
  if (pdo_mode_) {
    SendControlword(cw);
    return;
  }
  ++cw_writes_inflight_;
  sdo_.Download(kTargetPosition, 0, SdoBytesI32(target),
                [this, alive = std::weak_ptr<int>(alive_)](const SdoResult& r) {
                  if (alive.expired()) return;
                  if (cw_writes_inflight_ > 0) --cw_writes_inflight_;
                  if (!r.ok() && !background_error_) background_error_ = r.error;
                });
  SendControlword(cw);
}

void Cia402Master::StartPoll(nanoseconds /*now*/) {
  poll_inflight_ = true;
  const uint64_t stamp = ++stamp_;
  struct Poll {
    uint16_t sw = 0;
    bool sw_ok = false;
  };
  auto p = std::make_shared<Poll>();
  std::weak_ptr<int> alive = alive_;
  sdo_.Upload(kStatusword, 0, [this, p, alive](const SdoResult& r) {
    if (alive.expired()) return;
    if (!r.ok()) {
      if (!background_error_) background_error_ = r.error;
      return;
    }
    if (auto v = SdoValueU32(r.data, 2)) {
      p->sw = static_cast<uint16_t>(*v);
      p->sw_ok = true;
    }
  });
  sdo_.Upload(kPositionActual, 0, [this, p, alive, stamp](const SdoResult& r) {
    if (alive.expired()) return;
    poll_inflight_ = false;
    if (!r.ok()) {
      if (!background_error_) background_error_ = r.error;
      return;
    }
    auto v = SdoValueU32(r.data, 4);
    if (p->sw_ok && v) PublishStatus(p->sw, static_cast<int32_t>(*v), stamp);
  });
}

void Cia402Master::Step(nanoseconds now) {
  now_ = now;
  if (halt_) {  // nothing else runs, and no other error interrupts the halt
    StepHalt(now);
    return;
  }
  if (polling_ && !poll_inflight_ && now >= next_poll_) {
    StartPoll(now);
    next_poll_ = now + options_.poll_period;
  }
  if (op_state_ != OpState::kRunning) return;
  if (background_error_) {
    Fail(TakeBackgroundError());
    return;
  }
  try {
    while (!steps_.empty()) {
      if (!steps_.front().run(now)) {
        MaybeResendRpdo(now);  // waiting for the drive: a lost RPDO1 is sent again
        return;
      }
      steps_.pop_front();
    }
    op_state_ = OpState::kDone;
  } catch (...) {
    Fail(std::current_exception());
  }
}

void Cia402Master::BeginOp(const std::string& name, bool preempt) {
  if (op_state_ == OpState::kRunning && !preempt)
    throw std::logic_error(fmt::format("Cia402Master: '{}' started while '{}' runs", name, op_name_));
  op_state_ = OpState::kRunning;
  op_name_ = name;
  op_error_ = nullptr;
  steps_.clear();
  setpoint_acked_ = false;
}

void Cia402Master::Push(std::string what, Action a) { steps_.push_back({std::move(what), std::move(a)}); }

void Cia402Master::Fail(std::exception_ptr e) {
  const std::string step = steps_.empty() ? std::string() : steps_.front().what;
  op_state_ = OpState::kFailed;
  op_error_ = std::move(e);
  steps_.clear();
  try {
    std::rethrow_exception(op_error_);
  } catch (const std::exception& ex) {
    spdlog::debug("node {}: '{}' failed at '{}': {}", node_, op_name_, step, ex.what());
  } catch (...) {
  }
}

// ---- step builders ----

Cia402Master::Action Cia402Master::SdoWriteStep(uint16_t index, uint8_t sub, std::vector<uint8_t> data,
                                                std::function<bool(std::exception_ptr)> on_error) {
  struct St {
    bool issued = false, done = false;
    std::exception_ptr err;
  };
  auto st = std::make_shared<St>();
  return [this, st, index, sub, data = std::move(data), on_error = std::move(on_error)](nanoseconds) -> bool {
    if (!st->issued) {
      st->issued = true;
      sdo_.Download(index, sub, data, [st, alive = std::weak_ptr<int>(alive_)](const SdoResult& r) {
        if (alive.expired()) return;
        st->done = true;
        st->err = r.error;
      });
      return false;
    }
    if (!st->done) return false;
    if (st->err) {
      if (on_error && on_error(st->err)) return true;
      std::rethrow_exception(st->err);
    }
    return true;
  };
}

Cia402Master::Action Cia402Master::SdoReadStep(uint16_t index, uint8_t sub,
                                               std::function<void(const std::vector<uint8_t>&)> use) {
  struct St {
    bool issued = false, done = false;
    SdoResult res;
  };
  auto st = std::make_shared<St>();
  return [this, st, index, sub, use = std::move(use)](nanoseconds) -> bool {
    if (!st->issued) {
      st->issued = true;
      sdo_.Upload(index, sub, [st, alive = std::weak_ptr<int>(alive_)](const SdoResult& r) {
        if (alive.expired()) return;
        st->done = true;
        st->res = r;
      });
      return false;
    }
    if (!st->done) return false;
    if (st->res.error) std::rethrow_exception(st->res.error);
    use(st->res.data);
    return true;
  };
}

Cia402Master::Action Cia402Master::ConfirmModeStep(int8_t mode) {
  struct St : WaitClock {
    bool inflight = false, got = false;
    nanoseconds next{0};
    SdoResult res;
    int last = 0;
  };
  auto st = std::make_shared<St>();
  return [this, st, mode](nanoseconds now) -> bool {
    st->StartOnce(now, options_.state_timeout, marker_);
    if (st->inflight) {
      if (!st->got) return false;
      st->inflight = false;
      if (st->res.error) std::rethrow_exception(st->res.error);
      auto v = SdoValueU32(st->res.data, 1);
      st->last = v ? static_cast<int8_t>(*v) : -128;
      if (v && static_cast<int8_t>(*v) == mode) {
        mode_ = mode;
        return true;
      }
      st->next = now + options_.poll_period;
    }
    if (now >= st->deadline)
      throw DriveStateError(fmt::format("node {}: the drive did not confirm mode of operation {} (0x6061 reads {}) "
                                        "within {} ms",
                                        node_, mode, st->last, util::WholeMs(options_.state_timeout)),
                            "check that the drive supports this mode (0x6502) and is under CAN control", status_.statusword);
    if (now < st->next) return false;
    st->inflight = true;
    st->got = false;
    sdo_.Upload(kModesOfOperationDisplay, 0, [st, alive = std::weak_ptr<int>(alive_)](const SdoResult& r) {
      if (alive.expired()) return;
      st->got = true;
      st->res = r;
    });
    return false;
  };
}

Cia402Master::Action Cia402Master::WaitCwWrites() {
  return [this](nanoseconds) { return cw_writes_inflight_ == 0; };
}

Cia402Master::Action Cia402Master::WaitFresh(std::function<bool(const DriveStatus&)> pred, nanoseconds timeout,
                                             std::function<std::exception_ptr()> on_timeout) {
  auto st = std::make_shared<WaitClock>();
  return [this, st, pred = std::move(pred), timeout, on_timeout = std::move(on_timeout)](nanoseconds now) -> bool {
    st->StartOnce(now, timeout, marker_);
    if (cw_writes_inflight_ == 0 && status_.valid && status_.stamp > st->mark && pred(status_)) return true;
    if (now >= st->deadline) std::rethrow_exception(on_timeout());
    return false;
  };
}

void Cia402Master::CheckMotionHealth(const char* what) const {
  if (!status_.valid) return;
  const uint16_t sw = status_.statusword;
  const DriveState s = DecodeStatusword(sw);
  const bool fault = s == DriveState::kFault || s == DriveState::kFaultReactionActive;
  if (fault && mode_ == kModeProfilePosition && ((sw & kSwFollowingError) || EmcyCode() == 0x8611))
    throw FollowingError(fmt::format("node {}: following error during {}: the drive faulted with statusword {}; "
                                     "position actual {} counts, target {}; last {}",
                                     node_, what, DescribeStatusword(sw), status_.position, target_, EmcyText()),
                         "the table lags its profile (blocked, stalled or overloaded): check the mechanics, lower "
                         "the profile velocity/acceleration, or widen the drive's following error window (0x6065); "
                         "then reconnect",
                         sw, EmcyCode());
  if (fault)
    throw DriveFaultError(fmt::format("node {}: drive fault during {}: statusword {}; last {}", node_, what,
                                      DescribeStatusword(sw), EmcyText()),
                          "read the fault on the drive (display/LEDs, EMCY code above); fix the cause, then "
                          "reconnect (the fault is reset on connect)",
                          sw, EmcyCode());
  if (s != DriveState::kOperationEnabled)
    throw DriveStateError(fmt::format("node {}: the drive left Operation enabled during {}: statusword {}", node_, what,
                                      DescribeStatusword(sw)),
                          "something else disabled the drive (quick stop input, safe torque off, another master); "
                          "check the drive, then reconnect",
                          sw);
  if (mode_ == kModeProfilePosition && (sw & kSwFollowingError))
    throw FollowingError(fmt::format("node {}: following error during {} (statusword bit 13): statusword {}; "
                                     "position actual {} counts, target {}; last {}",
                                     node_, what, DescribeStatusword(sw), status_.position, target_, EmcyText()),
                         "the table lags its profile: check for a blocked or overloaded table, lower the profile "
                         "velocity/acceleration, or widen the drive's following error window (0x6065)",
                         sw, EmcyCode());
  if (sw & kSwInternalLimit)
    throw DriveLimitError(fmt::format("node {}: internal limit active during {} (statusword bit 11): statusword {}; "
                                      "position actual {} counts",
                                      node_, what, DescribeStatusword(sw), status_.position),
                          "a position limit (0x607D), current or velocity limit is active; check the target against "
                          "the drive's software limits and the limit switches",
                          sw, EmcyCode());
}

// ---- operations ----

void Cia402Master::UseDefaultLayout() {
  rpdo_ = PdoLayout{DefaultRpdoCobId(1, node_), options_.rpdo_transmission_type,
                    {{kControlword, 0, 16}, {kTargetPosition, 0, 32}}};
  tpdo_ = PdoLayout{DefaultTpdoCobId(1, node_), options_.tpdo_transmission_type,
                    {{kStatusword, 0, 16}, {kPositionActual, 0, 32}}};
}

void Cia402Master::ConfigurePdo() {
  BeginOp("configure PDOs");
  if (!options_.use_pdo) {
    Push("SDO-only mode", [this](nanoseconds) {
      pdo_mode_ = false;
      polling_ = true;
      transport_ready_ = true;
      fallback_reason_ = "SDO-only mode was asked for (use_pdo = false)";
      return true;
    });
    return;
  }
  struct St {
    bool read_existing = false;
    bool remap_touched = false;  // writes of the remap went through before the refusal
    std::string remap_refusal;
    std::unique_ptr<PdoMappingReader> rx, tx;
  };
  auto st = std::make_shared<St>();
  auto sdo_only = [this, st](const std::string& reason) {
    pdo_mode_ = false;
    polling_ = true;
    transport_ready_ = true;
    fallback_reason_ = reason;
    spdlog::warn("node {}: {}; falling back to SDO-only mode (controlword and target by SDO writes, statusword and "
                 "position polled every {} ms)",
                 node_, fallback_reason_, util::WholeMs(options_.poll_period));
    if (st->remap_touched) {
      // Best effort: leave both PDOs disabled so half-written mappings do not confuse anyone.
      sdo_.Download(0x1400, 1, SdoBytesU32(DefaultRpdoCobId(1, node_) | 0x80000000u), {});
      sdo_.Download(0x1800, 1, SdoBytesU32(DefaultTpdoCobId(1, node_) | 0x80000000u), {});
    }
  };
  if (!options_.use_drive_mapping) {
    auto writes = RpdoMappingWrites(node_, 1, {{kControlword, 0, 16}, {kTargetPosition, 0, 32}},
                                    options_.rpdo_transmission_type);
    auto t = TpdoMappingWrites(node_, 1, {{kStatusword, 0, 16}, {kPositionActual, 0, 32}},
                               options_.tpdo_transmission_type, options_.tpdo_inhibit_100us,
                               options_.tpdo_event_timer_ms);
    writes.insert(writes.end(), t.begin(), t.end());
    auto seq = std::make_shared<SdoWriteSequence>(sdo_, std::move(writes));
    Push("map RPDO1 (controlword, target) and TPDO1 (statusword, position)", [this, seq, st](nanoseconds) {
      if (!seq->started()) seq->Start();
      if (!seq->done()) return false;
      if (!seq->failed()) {
        UseDefaultLayout();
        pdo_mode_ = true;
        polling_ = false;
        transport_ready_ = true;
        fallback_reason_.clear();
        mapping_source_ = "remapped by ngarig";
        spdlog::debug("node {}: RPDO1 = 0x6040 + 0x607A, TPDO1 = 0x6041 + 0x6064", node_);
        return true;
      }
      try {
        std::rethrow_exception(seq->error());
      } catch (const SdoAbortError& e) {
        const auto w = seq->failed_write();
        st->remap_refusal = fmt::format("{} refused: {}", w ? w->what : std::string("PDO mapping"), e.what());
        st->remap_touched = seq->completed_writes() > 0;
        st->read_existing = true;
        spdlog::warn("node {}: the drive refuses the PDO mapping ({}); reading the mapping it has", node_,
                     st->remap_refusal);
        return true;
      }
    });
  } else {
    st->read_existing = true;
  }
  Push("read the drive's RPDO1 / TPDO1", [this, st, sdo_only](nanoseconds) -> bool {
    if (!st->read_existing) return true;
    if (!st->rx) {
      st->rx = std::make_unique<PdoMappingReader>(sdo_, true, 1);
      st->tx = std::make_unique<PdoMappingReader>(sdo_, false, 1);
      st->rx->Start();
      st->tx->Start();
    }
    if (!st->rx->done() || !st->tx->done()) return false;
    const std::string before = st->remap_refusal.empty() ? std::string() : st->remap_refusal + "; ";
    for (PdoMappingReader* r : {st->rx.get(), st->tx.get()}) {
      if (!r->failed()) continue;
      try {
        std::rethrow_exception(r->error());
      } catch (const SdoAbortError& e) {
        sdo_only(before + "the drive's PDO mapping cannot be read (" + e.what() + ")");
        return true;
      }  // a timeout propagates: an error, not a fallback
    }
    const std::string problem = Cia402PdoLayoutProblem(st->rx->layout(), st->tx->layout());
    if (!problem.empty()) {
      sdo_only(before + "the drive's own PDOs do not fit: " + problem);
      return true;
    }
    rpdo_ = st->rx->layout();
    tpdo_ = st->tx->layout();
    pdo_mode_ = true;
    polling_ = false;
    transport_ready_ = true;
    fallback_reason_.clear();
    mapping_source_ = "the drive's own";
    spdlog::info("node {}: using the drive's own PDO mapping: RPDO1 {}; TPDO1 {}", node_, rpdo_.Describe(),
                 tpdo_.Describe());
    return true;
  });
}

void Cia402Master::ReadStatus() {
  BeginOp("read status");
  struct St {
    bool issued = false;
    int done = 0;
    uint16_t sw = 0;
    int32_t pos = 0;
    uint64_t stamp = 0;
    std::exception_ptr err;
  };
  auto st = std::make_shared<St>();
  Push("read 0x6041 and 0x6064", [this, st](nanoseconds) -> bool {
    if (!st->issued) {
      st->issued = true;
      st->stamp = ++stamp_;
      std::weak_ptr<int> alive = alive_;
      // Both objects read at once; the first error (an abort, a wrong length) is the one reported.
      auto upload = [&](uint16_t index, std::size_t bytes, auto store) {
        sdo_.Upload(index, 0, [this, st, alive, index, bytes, store](const SdoResult& r) {
          if (alive.expired()) return;
          ++st->done;
          if (!r.ok()) {
            if (!st->err) st->err = r.error;
            return;
          }
          auto v = SdoValueU32(r.data, bytes);
          if (!v && !st->err)
            st->err = std::make_exception_ptr(SdoAbortError(node_, index, 0, sdo_abort::kTypeLength, true));
          store(*st, v.value_or(0));
        });
      };
      upload(kStatusword, 2, [](St& s, uint32_t v) { s.sw = static_cast<uint16_t>(v); });
      upload(kPositionActual, 4, [](St& s, uint32_t v) { s.pos = static_cast<int32_t>(v); });
      return false;
    }
    if (st->done < 2) return false;
    if (st->err) std::rethrow_exception(st->err);
    PublishStatus(st->sw, st->pos, st->stamp);
    return true;
  });
}

void Cia402Master::ConfigureProfilePosition(const ProfileParams& p) {
  BeginOp("configure profile position mode");
  warnings_.clear();
  has_position_window_ = true;
  Push("0x6060 = 1", SdoWriteStep(kModesOfOperation, 0, SdoBytesI8(kModeProfilePosition)));
  Push("confirm 0x6061 = 1", ConfirmModeStep(kModeProfilePosition));
  Push("0x6081 profile velocity", SdoWriteStep(kProfileVelocity, 0, SdoBytesU32(p.velocity)));
  Push("0x6083 profile acceleration", SdoWriteStep(kProfileAcceleration, 0, SdoBytesU32(p.acceleration)));
  // Optional in CiA 402: a drive without them keeps its own deceleration / position window.
  auto optional = [this](uint16_t index, const char* name, const char* instead) {
    return [this, index, name, instead](std::exception_ptr e) -> bool {
      try {
        std::rethrow_exception(e);
      } catch (const SdoAbortError& a) {
        const uint32_t c = a.code();
        if (c != sdo_abort::kNoObject && c != sdo_abort::kNoSubindex && c != sdo_abort::kUnsupportedAccess &&
            c != sdo_abort::kReadOnly)
          return false;
        warnings_.push_back(fmt::format("no {} (0x{:04X}: {}): {}", name, index, a.text(), instead));
        spdlog::warn("node {}: the drive has no writable {} (0x{:04X}: {}): {}", node_, name, index, a.text(), instead);
        if (index == kPositionWindow) has_position_window_ = false;
        return true;
      } catch (...) {
        return false;
      }
    };
  };
  Push("0x6084 profile deceleration",
       SdoWriteStep(kProfileDeceleration, 0, SdoBytesU32(p.deceleration),
                    optional(kProfileDeceleration, "profile deceleration", "the drive brakes with its own deceleration")));
  Push("0x6067 position window",
       SdoWriteStep(kPositionWindow, 0, SdoBytesU32(p.window),
                    optional(kPositionWindow, "position window",
                             "'target reached' is the drive's own window; ngarig does not check the position "
                             "against its window_deg")));
  Push("0x6068 position window time",
       SdoWriteStep(kPositionWindowTime, 0, SdoBytesU16(p.window_time_ms),
                    optional(kPositionWindowTime, "position window time", "the drive's own window time applies")));
}

void Cia402Master::Enable() {
  BeginOp("enable");
  struct St {
    bool started = false;
    bool have_last = false;
    DriveState last = DriveState::kUnknown;
    nanoseconds state_deadline{0}, total_deadline{0};
    int resets = 0;
    uint16_t cw = 0;
    bool cw_sent = false;
  };
  auto st = std::make_shared<St>();
  Push("walk the state machine to Operation enabled", [this, st](nanoseconds now) -> bool {
    if (!transport_ready_)
      throw std::logic_error("Cia402Master::Enable before ConfigurePdo");
    if (!st->started) {
      st->started = true;
      st->state_deadline = now + options_.state_timeout;
      st->total_deadline = now + 6 * options_.state_timeout;
    }
    if (cw_writes_inflight_ > 0) return false;
    if (!status_.valid) {
      if (now >= st->state_deadline)
        throw DriveStateError(fmt::format("node {}: no statusword from the drive within {} ms", node_,
                                          util::WholeMs(options_.state_timeout)),
                              "check the TPDO1 mapping and that the drive is operational (NMT start)", 0);
      return false;
    }
    const uint16_t sw = status_.statusword;
    const DriveState s = DecodeStatusword(sw);
    if (s == DriveState::kOperationEnabled) {
      if (mode_ == kModeProfilePosition && (sw & kSwFollowingError))
        throw FollowingError(fmt::format("node {}: following error right after enable: statusword {}", node_,
                                         DescribeStatusword(sw)),
                             "the table is blocked or the position loop is unstable; check the mechanics", sw,
                             EmcyCode());
      return true;
    }
    if (!st->have_last || s != st->last) {
      // Entered a new state: give the command that leads on from it.
      st->have_last = true;
      st->last = s;
      st->state_deadline = now + options_.state_timeout;
      st->cw_sent = true;
      auto command = [&](uint16_t cw) {
        st->cw = cw;
        SendControlword(cw);
      };
      switch (s) {
        case DriveState::kSwitchOnDisabled: command(kCwShutdown); break;
        case DriveState::kReadyToSwitchOn: command(kCwSwitchOn); break;
        case DriveState::kSwitchedOn: command(kCwEnableOperation); break;
        case DriveState::kQuickStopActive: command(kCwDisableVoltage); break;
        case DriveState::kFault:
          if (st->resets >= options_.max_fault_resets)
            throw DriveFaultError(fmt::format("node {}: the drive is in Fault (statusword {}){}; last {}", node_,
                                              DescribeStatusword(sw),
                                              st->resets ? fmt::format(" again after {} fault reset(s)", st->resets)
                                                         : std::string(),
                                              EmcyText()),
                                  "read the fault on the drive (display/LEDs, EMCY code); fix its cause, then "
                                  "reconnect",
                                  sw, EmcyCode());
          ++st->resets;
          spdlog::warn("node {}: drive in Fault ({}); fault reset {} of {}", node_, EmcyText(), st->resets,
                       options_.max_fault_resets);
          // Fault reset acts on the rising edge of bit 7: bit 7 = 0 first, then 1.
          SendControlword(kCwDisableVoltage);
          SendControlword(kCwFaultReset);
          st->cw = kCwFaultReset;
          break;
        default: st->cw_sent = false; break;  // transient states: wait
      }
      return false;
    }
    if (now >= st->state_deadline || now >= st->total_deadline) {
      const std::string after =
          st->cw_sent ? fmt::format(" after controlword {}", DescribeControlword(st->cw)) : std::string();
      if (s == DriveState::kFault || s == DriveState::kFaultReactionActive)
        throw DriveFaultError(fmt::format("node {}: the fault did not clear{}: statusword {}; last {}", node_, after,
                                          DescribeStatusword(sw), EmcyText()),
                              "the fault cause persists; read it on the drive, fix it, then reconnect", sw,
                              EmcyCode());
      throw DriveStateError(fmt::format("node {}: enable refused: the drive stayed in '{}'{} for {} ms "
                                        "(statusword {})",
                                        node_, ToString(s), after, util::WholeMs(options_.state_timeout),
                                        DescribeStatusword(sw)),
                            "check the drive's enable inputs (STO, enable, limit switches), its supply voltage and "
                            "that it is under CAN control",
                            sw);
    }
    return false;
  });
}

void Cia402Master::Move(int32_t target, uint32_t window, nanoseconds timeout) {
  BeginOp("move");
  if (mode_ != kModeProfilePosition) {
    Push("0x6060 = 1", SdoWriteStep(kModesOfOperation, 0, SdoBytesI8(kModeProfilePosition)));
    Push("confirm 0x6061 = 1", ConfirmModeStep(kModeProfilePosition));
  }
  Push("check enabled", [this](nanoseconds) -> bool {
    if (!transport_ready_) throw std::logic_error("Cia402Master::Move before ConfigurePdo");
    if (!status_.valid || status_.state() != DriveState::kOperationEnabled) {
      CheckMotionHealth("the move");  // a fault says so
      throw DriveStateError(fmt::format("node {}: cannot move: the drive is {}", node_,
                                        status_.valid ? "in '" + ToString(status_.state()) + "'" : "silent"),
                            "enable the drive first (Connect)", status_.statusword);
    }
    CheckMotionHealth("the move");
    return true;
  });
  // A set-point acknowledge still set from the previous set-point must be gone first.
  {
    auto st = std::make_shared<WaitClock>();
    Push("wait for bit 12 clear", [this, st](nanoseconds now) -> bool {
      st->StartOnce(now, options_.setpoint_ack_timeout, marker_);
      if (cw_writes_inflight_ == 0 && !(status_.statusword & kSwSetPointAcknowledge)) return true;
      if (now >= st->deadline)
        throw DriveStateError(fmt::format("node {}: set-point acknowledge (bit 12) still set {} ms after the "
                                          "previous set-point",
                                          node_, util::WholeMs(options_.setpoint_ack_timeout)),
                              "the drive does not follow the CiA 402 set-point handshake; check its PP settings",
                              status_.statusword);
      return false;
    });
  }
  const uint16_t base = kCwEnableOperation | kCwChangeSetImmediately;  // 0x2F: absolute, change immediately
  Push("write target", [this, target, base](nanoseconds) {
    SendSetPoint(base, target);                   // target 0x607A with bit 4 low
    SendControlword(base | kCwNewSetPoint);       // 0x3F: rising edge of bit 4
    return true;
  });
  {
    auto st = std::make_shared<WaitClock>();
    Push("wait for set-point acknowledge (bit 12)", [this, st, base](nanoseconds now) -> bool {
      st->StartOnce(now, options_.setpoint_ack_timeout, marker_);
      CheckMotionHealth("the move");
      if (cw_writes_inflight_ == 0 && status_.stamp > st->mark && (status_.statusword & kSwSetPointAcknowledge)) {
        SendControlword(base);  // clear bit 4
        setpoint_acked_ = true;
        return true;
      }
      if (now >= st->deadline)
        throw DriveStateError(fmt::format("node {}: the drive did not acknowledge the set-point {} (statusword bit "
                                          "12) within {} ms; statusword {}",
                                          node_, target_, util::WholeMs(options_.setpoint_ack_timeout),
                                          DescribeStatusword(status_.statusword)),
                              "check that the drive is in profile position mode (0x6061 = 1) and the target is "
                              "inside its limits",
                              status_.statusword);
      return false;
    });
  }
  {
    auto st = std::make_shared<WaitClock>();
    Push("wait for target reached (bit 10)", [this, st, target, window, timeout](nanoseconds now) -> bool {
      st->StartOnce(now, timeout, marker_);  // the status must be newer than the bit-4 clear
      CheckMotionHealth("the move");
      const int64_t err = static_cast<int64_t>(status_.position) - target;
      if (cw_writes_inflight_ == 0 && status_.stamp > st->mark && (status_.statusword & kSwTargetReached) &&
          std::llabs(err) <= static_cast<int64_t>(window))
        return true;
      if (now >= st->deadline)
        throw MotionTimeoutError(fmt::format("node {}: target {} counts not reached within {} ms: position actual {} "
                                             "counts ({:+} from the target), statusword {}",
                                             node_, target, util::WholeMs(timeout), status_.position, -err,
                                             DescribeStatusword(status_.statusword)),
                                 "the table stalled or is obstructed, or the position window is too tight for the "
                                 "mechanics; check the table, then widen the window or raise the settle timeout");
      return false;
    });
  }
}

void Cia402Master::Home(int8_t method, int8_t fallback_method, nanoseconds timeout) {
  BeginOp("home");
  Push("check enabled", [this](nanoseconds) -> bool {
    if (!transport_ready_) throw std::logic_error("Cia402Master::Home before ConfigurePdo");
    CheckMotionHealth("homing");
    if (!status_.valid) throw DriveStateError("cannot home: no statusword", "enable the drive first", 0);
    return true;
  });
  Push("0x6060 = 6", SdoWriteStep(kModesOfOperation, 0, SdoBytesI8(kModeHoming)));
  Push("confirm 0x6061 = 6", ConfirmModeStep(kModeHoming));
  auto use_fallback = std::make_shared<bool>(false);
  Push("0x6098 homing method", SdoWriteStep(kHomingMethod, 0, SdoBytesI8(method),
                                            [this, use_fallback, method, fallback_method](std::exception_ptr e) {
                                              try {
                                                std::rethrow_exception(e);
                                              } catch (const SdoAbortError& a) {
                                                if (fallback_method == 0) return false;
                                                spdlog::warn("node {}: the drive refuses homing method {} ({}); "
                                                             "trying method {}",
                                                             node_, method, a.text(), fallback_method);
                                                *use_fallback = true;
                                                return true;
                                              } catch (...) {
                                                return false;
                                              }
                                            }));
  {
    struct St {
      bool started = false;
      std::optional<Action> write;
    };
    auto st = std::make_shared<St>();
    Push("0x6098 fallback homing method", [this, st, use_fallback, method, fallback_method](nanoseconds now) -> bool {
      if (!*use_fallback) {
        homing_method_used_ = method;
        return true;
      }
      if (!st->write)
        st->write = SdoWriteStep(kHomingMethod, 0, SdoBytesI8(fallback_method), [this, method, fallback_method](
                                                                                      std::exception_ptr e) -> bool {
          try {
            std::rethrow_exception(e);
          } catch (const SdoAbortError& a) {
            throw HomingError(fmt::format("node {}: the drive refuses homing methods {} and {} ({})", node_, method,
                                          fallback_method, a.text()),
                              "pick a homing method the drive supports (see its manual) with --homing-method",
                              status_.statusword, 0);
          }
        });
      if (!(*st->write)(now)) return false;
      homing_method_used_ = fallback_method;
      return true;
    });
  }
  Push("homing start (bit 4)", [this](nanoseconds) {
    SendControlword(kCwEnableOperation | kCwNewSetPoint);
    return true;
  });
  {
    auto st = std::make_shared<WaitClock>();
    Push("wait for homing attained (bits 10 and 12)", [this, st, timeout](nanoseconds now) -> bool {
      st->StartOnce(now, timeout, marker_);
      CheckMotionHealth("homing");  // mode_ is 6 here: bit 13 is the homing error, checked below
      const uint16_t sw = status_.statusword;
      if (cw_writes_inflight_ == 0 && status_.stamp > st->mark) {
        if (sw & kSwFollowingError)
          throw HomingError(fmt::format("node {}: homing error (statusword bit 13) with method {}: statusword {}; "
                                        "last {}",
                                        node_, homing_method_used_, DescribeStatusword(sw), EmcyText()),
                            "check the homing method and the reference switch / index pulse wiring", sw, EmcyCode());
        if ((sw & kSwTargetReached) && (sw & kSwSetPointAcknowledge)) return true;
      }
      if (now >= st->deadline)
        throw MotionTimeoutError(fmt::format("node {}: homing (method {}) not attained within {} ms: statusword {}",
                                             node_, homing_method_used_, util::WholeMs(timeout), DescribeStatusword(sw)),
                                 "the table may be blocked or the reference not found; check it, raise the homing "
                                 "timeout, or choose another method");
      return false;
    });
  }
  Push("clear bit 4", [this](nanoseconds) {
    SendControlword(kCwEnableOperation);
    return true;
  });
  Push("0x6060 = 1", SdoWriteStep(kModesOfOperation, 0, SdoBytesI8(kModeProfilePosition)));
  Push("confirm 0x6061 = 1", ConfirmModeStep(kModeProfilePosition));
  Push("read 0x6064", SdoReadStep(kPositionActual, 0, [this](const std::vector<uint8_t>& d) {
         auto v = SdoValueU32(d, 4);
         if (!v) throw SdoAbortError(node_, kPositionActual, 0, sdo_abort::kTypeLength, true);
         status_.position = static_cast<int32_t>(*v);
         target_ = status_.position;
       }));
}

// ---- the halt sequence ----

namespace {
bool PowerStageOffState(DriveState s) {
  return s == DriveState::kSwitchOnDisabled || s == DriveState::kReadyToSwitchOn || s == DriveState::kSwitchedOn ||
         s == DriveState::kFault || s == DriveState::kNotReadyToSwitchOn;
}
}  // namespace

std::string HaltCommandReport::Describe() const {
  const char* name = controlword == kCwQuickStop ? "quick stop" : "disable voltage";
  std::string out = fmt::format("{} 0x{:04X}: ", name, controlword);
  if (attempts == 0) return out + "not attempted";
  out += fmt::format("{} attempt(s), {} on the bus", attempts, sent);
  if (sdo_accepted > 0) out += fmt::format(", {} SDO write(s) confirmed", sdo_accepted);
  if (confirmed && sent == 0)
    out += fmt::format("; it never reached the drive, which reported standstill anyway (statusword {})",
                       DescribeStatusword(statusword.value_or(0)));
  else if (confirmed)
    out += fmt::format("; confirmed by statusword {}", DescribeStatusword(statusword.value_or(0)));
  else if (acknowledged)
    out += fmt::format("; acknowledged (statusword {}) but not completed", DescribeStatusword(statusword.value_or(0)));
  else if (statusword)
    out += fmt::format("; not confirmed (statusword after it: {})", DescribeStatusword(*statusword));
  else
    out += "; not confirmed (no statusword after it)";
  if (!confirmed && !last_error.empty()) out += " — last failure: " + last_error;
  return out;
}

bool HaltReport::PowerOff() const {
  for (const HaltCommandReport* c : {&quick_stop, &disable_voltage})
    if (c->confirmed && c->statusword && PowerStageOffState(DecodeStatusword(*c->statusword))) return true;
  return false;
}

bool HaltReport::MotorStopped() const {
  if (PowerOff()) return true;
  return quick_stop.confirmed && quick_stop.statusword &&
         DecodeStatusword(*quick_stop.statusword) == DriveState::kQuickStopActive &&
         (*quick_stop.statusword & kSwTargetReached);
}

std::string HaltReport::Summary() const {
  if (!started) return "no stop was attempted";
  std::string detail = quick_stop.Describe() + "; " + disable_voltage.Describe();
  if (!pdo) detail += " (by SDO)";
  if (!bus_error.empty() && !MotorStopped()) detail += "; bus: " + bus_error;
  if (MotorStopped()) {
    if (PowerOff()) return "motor stopped: the drive confirmed it (" + detail + ")";
    return "motor stopped: the drive confirmed standstill in quick stop, but not the power stage off (" + detail +
           ")";
  }
  return "could not confirm the stop — cut the power (" + detail + ")";
}

struct Cia402Master::HaltRun {
  nanoseconds start{0}, qs_deadline{0}, deadline{0};
  bool started = false;
  int phase = 0;  // 0 quick stop, 1 disable voltage, 2 done
  uint16_t cw = 0;
  nanoseconds cmd_start{0};
  uint64_t mark = 0;          // status stamp when the command first went out
  bool mark_set = false;
  nanoseconds next_rpdo{0};
  // SDO: one request of the halt in flight at a time.
  bool sdo_inflight = false;
  bool sdo_write_next = true;  // alternate: write the controlword, read the statusword
  nanoseconds next_sdo{0};
  uint64_t sdo_generation = 0;  // requests of an earlier command are ignored
};

void Cia402Master::Halt() {
  const bool was_running = op_state_ == OpState::kRunning && !halt_;
  const std::string was = op_name_;
  BeginOp("halt", true);
  if (was_running) spdlog::debug("node {}: halt pre-empts '{}'", node_, was);
  // Nothing queued may delay the stop.
  sdo_.CancelAll();
  cw_writes_inflight_ = 0;
  poll_inflight_ = false;
  halt_ = std::make_shared<HaltRun>();
  halt_report_ = HaltReport{};
  halt_report_.started = true;
  halt_report_.pdo = pdo_mode_ && transport_ready_;
  halt_report_.quick_stop.controlword = kCwQuickStop;
  halt_report_.disable_voltage.controlword = kCwDisableVoltage;
}

void Cia402Master::HaltBeginCommand(nanoseconds now, uint16_t cw) {
  HaltRun& h = *halt_;
  h.cw = cw;
  h.cmd_start = now;
  h.mark_set = false;
  h.next_rpdo = now;
  h.next_sdo = now;
  h.sdo_write_next = true;
  h.sdo_inflight = false;
  ++h.sdo_generation;
  sdo_.CancelAll();  // a request of the previous command must not delay this one
  last_cw_ = cw;
}

void Cia402Master::HaltFinish(nanoseconds now) {
  HaltRun& h = *halt_;
  h.phase = 2;
  halt_report_.finished = true;
  halt_report_.duration = now - h.start;
  halt_.reset();
  sdo_.CancelAll();
  next_poll_ = now;
  if (halt_report_.MotorStopped()) {
    op_state_ = OpState::kDone;
    spdlog::info("node {}: {}", node_, halt_report_.Summary());
  } else {
    op_state_ = OpState::kFailed;
    op_error_ = std::make_exception_ptr(DriveStateError(
        fmt::format("node {}: halt: {}", node_, halt_report_.Summary()),
        "the drive did not confirm the stop: cut its power / press the emergency stop if the table still moves",
        status_.statusword));
    spdlog::error("node {}: {}", node_, halt_report_.Summary());
  }
  steps_.clear();
}

void Cia402Master::StepHalt(nanoseconds now) {
  HaltRun& h = *halt_;
  if (!h.started) {
    h.started = true;
    h.start = now;
    h.deadline = now + options_.halt_timeout;
    h.qs_deadline = now + std::min(options_.quick_stop_timeout, options_.halt_timeout);
    HaltBeginCommand(now, kCwQuickStop);
  }
  HaltCommandReport& rep = h.phase == 0 ? halt_report_.quick_stop : halt_report_.disable_voltage;

  // 1. What the drive reported since the command went out.
  const bool fresh = h.mark_set && status_.valid && status_.stamp > h.mark;
  if (fresh) {
    const uint16_t sw = status_.statusword;
    const DriveState s = DecodeStatusword(sw);
    rep.statusword = sw;
    halt_report_.last_statusword = sw;
    if (h.phase == 0) {
      rep.acknowledged = rep.acknowledged || s == DriveState::kQuickStopActive || PowerStageOffState(s);
      rep.confirmed = PowerStageOffState(s) || (s == DriveState::kQuickStopActive && (sw & kSwTargetReached));
    } else {
      rep.acknowledged = rep.acknowledged || PowerStageOffState(s);
      rep.confirmed = PowerStageOffState(s);
    }
  }
  // 2. The next command, or the end.
  if (h.phase == 0 && (rep.confirmed || now >= h.qs_deadline)) {
    if (!rep.confirmed)
      spdlog::warn("node {}: quick stop not confirmed within {} ms; disable voltage follows", node_,
                   util::WholeMs(now - h.start));
    h.phase = 1;
    HaltBeginCommand(now, kCwDisableVoltage);
    StepHalt(now);
    return;
  }
  if (h.phase == 1 && (rep.confirmed || now >= h.deadline)) {
    HaltFinish(now);
    return;
  }

  // 3. Attempts. PDO: the RPDO until the drive shows the command took effect.
  const bool pdo = pdo_mode_ && transport_ready_;
  if (pdo && !rep.acknowledged && now >= h.next_rpdo) {
    h.next_rpdo = now + options_.halt_resend_period;
    ++rep.attempts;
    try {
      if (!h.mark_set) {
        h.mark = stamp_;
        h.mark_set = true;
      }
      send_(RpdoFrame(h.cw));
      ++rep.sent;
    } catch (const std::exception& e) {
      rep.last_error = e.what();
      halt_report_.bus_error = e.what();
    }
  }
  // SDO: always in SDO-only mode; in PDO mode when no statusword came for halt_sdo_probe_after.
  const bool want_sdo = !pdo || (now - h.cmd_start >= options_.halt_sdo_probe_after && !fresh);
  if (want_sdo && !h.sdo_inflight && now >= h.next_sdo) {
    h.sdo_inflight = true;
    const uint64_t gen = h.sdo_generation;
    std::weak_ptr<HaltRun> weak = halt_;
    std::weak_ptr<int> alive = alive_;
    const bool write = h.sdo_write_next && !rep.acknowledged && rep.sdo_accepted == 0;
    if (write) {
      ++rep.attempts;
      if (!h.mark_set) {
        h.mark = stamp_;
        h.mark_set = true;
      }
      sdo_.Download(kControlword, 0, SdoBytesU16(h.cw), [this, weak, alive, gen](const SdoResult& r) {
        if (alive.expired()) return;
        auto hp = weak.lock();
        if (!hp || hp->sdo_generation != gen) return;
        hp->sdo_inflight = false;
        hp->next_sdo = now_;
        HaltCommandReport& c = hp->phase == 0 ? halt_report_.quick_stop : halt_report_.disable_voltage;
        if (r.ok()) {
          ++c.sent;
          ++c.sdo_accepted;
        } else {
          try {
            std::rethrow_exception(r.error);
          } catch (const CanOperationError& e) {
            c.last_error = e.what();
            halt_report_.bus_error = e.what();
            hp->next_sdo = now_ + options_.halt_resend_period;  // the bus is down: do not spin
            return;  // the write never left: write again once the bus takes frames
          } catch (const std::exception& e) {
            ++c.sent;  // a timeout or an abort: the request did go out
            c.last_error = e.what();
          }
        }
        hp->sdo_write_next = false;  // read the statusword next (the write may have taken effect)
      });
    } else {
      const uint64_t stamp = ++stamp_;
      ++halt_report_.sdo_reads;
      sdo_.Upload(kStatusword, 0, [this, weak, alive, gen, stamp](const SdoResult& r) {
        if (alive.expired()) return;
        auto hp = weak.lock();
        if (!hp || hp->sdo_generation != gen) return;
        hp->sdo_inflight = false;
        hp->next_sdo = now_ + options_.poll_period;
        hp->sdo_write_next = true;
        auto v = r.ok() ? SdoValueU32(r.data, 2) : std::nullopt;
        if (!v) {
          ++halt_report_.sdo_read_failures;
          if (!r.ok()) {
            try {
              std::rethrow_exception(r.error);
            } catch (const CanOperationError& e) {
              halt_report_.bus_error = e.what();
              hp->next_sdo = now_ + options_.halt_resend_period;
            } catch (...) {
            }
          }
          return;
        }
        PublishStatus(static_cast<uint16_t>(*v), status_.position, stamp);
      });
    }
  }
}

}  // namespace ngarig::fw
