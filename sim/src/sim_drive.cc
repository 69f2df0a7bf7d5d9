// The simulated CiA 402 drive: time stepping, NMT, heartbeat, EMCY, PDOs, the CiA 402 device
// state machine, profile position and homing modes, the servo model and the injected faults.
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <fmt/format.h>
#include <numbers>

#include "ngarig/firmware_iface/error.h"
#include "sim_drive_impl.h"

namespace ngarig::sim {
namespace {

using Ns = SimDrive::Impl::Ns;

Ns ToNs(std::chrono::nanoseconds d) { return d.count(); }
Ns MsToNs(int64_t ms) { return ms * 1'000'000; }

// The step a -> b reached or passed p.
bool Crossed(double a, double b, double p) { return (a < p && b >= p) || (a > p && b <= p); }

}  // namespace

std::string ToString(Cia402State s) {
  switch (s) {
    case Cia402State::kNotReadyToSwitchOn: return "Not ready to switch on";
    case Cia402State::kSwitchOnDisabled: return "Switch on disabled";
    case Cia402State::kReadyToSwitchOn: return "Ready to switch on";
    case Cia402State::kSwitchedOn: return "Switched on";
    case Cia402State::kOperationEnabled: return "Operation enabled";
    case Cia402State::kQuickStopActive: return "Quick stop active";
    case Cia402State::kFaultReactionActive: return "Fault reaction active";
    case Cia402State::kFault: return "Fault";
  }
  return "?";
}

std::string ToString(SimNmtState s) {
  switch (s) {
    case SimNmtState::kOff: return "off";
    case SimNmtState::kBooting: return "booting";
    case SimNmtState::kPreOperational: return "pre-operational";
    case SimNmtState::kOperational: return "operational";
    case SimNmtState::kStopped: return "stopped";
  }
  return "?";
}

// ============================================================================ lifecycle

SimDrive::Impl::Impl(fw::CanBus& bus, const fw::Clock& clock, SimDriveOptions options)
    : bus_(bus), clock_(clock), opt_(std::move(options)) {
  opt_.Check();
  node_ = opt_.node_id;
  BuildDictionary(false);
}

void SimDrive::Impl::Log(const std::string& msg) const {
  if (opt_.log_state_changes)
    spdlog::info("sim drive {}: {}", node_, msg);
  else
    spdlog::debug("sim drive {}: {}", node_, msg);
}

// A controller that cannot transmit (bus-off) loses the frame; the drive goes on, as a real one.
void SimDrive::Impl::Send(const fw::CanFrame& f) {
  try {
    bus_.Send(f);
  } catch (const fw::CanOperationError& e) {
    if (send_failures_++ == 0) spdlog::debug("sim drive {}: frame lost: {}", node_, e.what());
  }
}

void SimDrive::Impl::SendFrame(uint32_t id, std::initializer_list<uint8_t> bytes) {
  std::vector<uint8_t> v(bytes);
  Send(fw::CanFrame::Make(id, v));
}

void SimDrive::Impl::PowerOn() {
  if (powered_) return;
  powered_ = true;
  t0_ = sim_ = now_ = clock_.Now().count();
  Log("power on");
  Reboot("power on");
}

void SimDrive::Impl::Reboot(const char* why) {
  if (boot_count_ > 0) Log(fmt::format("reboot ({})", why));
  // Everything volatile is lost: the object dictionary goes back to its defaults, the state
  // machines restart, the position counter restarts at 0 (the shaft does not move).
  BuildDictionary(false);
  history_.clear();
  fault_reg_ = 0;
  comm_warning_ = false;
  state_ = Cia402State::kNotReadyToSwitchOn;
  cw_ = 0;
  mode_ = 0;
  fe_latched_ = false;
  fe_since_ = -1;
  profile_active_ = false;
  purpose_ = kNone;
  shaft_offset_ += x_;
  x_ = 0;
  v_ = 0;
  pd_ = vd_ = ad_ = 0;
  stalled_ = false;
  pp_ = Pp{};
  homing_ = Homing::kIdle;
  sdo_ = SdoTransfer{};
  sdo_out_.clear();
  tpdo_last_time_ = -1;
  tpdo_force_ = false;
  for (Consumer& c : consumers_) c = Consumer{};
  hb_error_ = false;
  nmt_ = SimNmtState::kBooting;
  boot_due_ = sim_ + ToNs(opt_.boot_time);
  if (opt_.boot_time.count() == 0) FinishBoot();
}

void SimDrive::Impl::FinishBoot() {
  nmt_ = SimNmtState::kPreOperational;
  state_ = Cia402State::kSwitchOnDisabled;  // Not ready to switch on -> Switch on disabled (transition 1)
  ++boot_count_;
  SendFrame(0x700u + node_, {0x00});  // boot-up
  RestartHeartbeat();
  Log("boot-up sent; pre-operational, " + ToString(state_));
}

void SimDrive::Impl::Poll(const std::optional<fw::CanFrame>& first) {
  if (!powered_) PowerOn();
  now_ = std::max(now_, static_cast<Ns>(clock_.Now().count()));
  const Ns held_up_after = std::chrono::duration_cast<std::chrono::nanoseconds>(opt_.held_up_after).count();
  if (held_up_after > 0 && last_poll_ >= 0 && now_ - last_poll_ > held_up_after) {
    // This thread was held up (the host paused the process): the consumers did not watch meanwhile.
    const Ns held = now_ - last_poll_;
    for (Consumer& c : consumers_)
      if (c.armed) c.last += held;
    ++held_up_;
    if (held_up_ == 1 || held_up_ % 100 == 0)
      Log(fmt::format("held up {:.0f} ms by the host (#{}): the heartbeat consumers do not count it",
                      static_cast<double>(held) / 1e6, held_up_));
  }
  last_poll_ = now_;
  Advance(now_);
  if (first) HandleFrame(*first);
  while (auto f = bus_.Receive(std::chrono::nanoseconds(0))) HandleFrame(*f);
  CheckConsumers();
  Outputs();
}

// The motion is stepped in 250 us ticks up to `now`; the outputs (heartbeat, TPDOs, SDO
// answers) are served once, at `now`, as a drive's timers would after its CAN task was held up:
// a period missed while this process was stalled is dropped, not sent late in a burst, and the
// inhibit time is measured on the clock at which the frames really go out.
void SimDrive::Impl::Advance(Ns now) {
  while (sim_ + kTick <= now) {
    sim_ += kTick;
    Tick();
  }
}

void SimDrive::Impl::Outputs() {
  if (nmt_ == SimNmtState::kOff || nmt_ == SimNmtState::kBooting) return;
  SdoOutput();
  // Heartbeat producer.
  const int64_t period_ms = Value(0x1017, 0);
  if (period_ms > 0 && !hb_stopped_ && now_ >= hb_next_) {
    const uint8_t st = nmt_ == SimNmtState::kOperational ? 0x05 : nmt_ == SimNmtState::kStopped ? 0x04 : 0x7F;
    SendFrame(0x700u + node_, {st});
    hb_next_ += MsToNs(period_ms);
    if (hb_next_ <= now_) hb_next_ = now_ + MsToNs(period_ms);  // missed periods are dropped
  }
  TpdoOutput(false);
}

void SimDrive::Impl::RestartHeartbeat() { hb_next_ = now_ + MsToNs(Value(0x1017, 0)); }

int64_t SimDrive::Impl::ValueOr(uint16_t index, uint8_t sub, int64_t fallback) const {
  const OdEntry* e = Find(index, sub);
  return e ? EntryValue(*e) : fallback;
}

// ============================================================================ heartbeat consumer

void SimDrive::Impl::HandleHeartbeatOf(uint8_t node, uint8_t /*state*/) {
  for (uint8_t k = 1; k <= 4; ++k) {
    const OdEntry* e = Find(0x1016, k);
    if (!e) return;
    const auto v = static_cast<uint32_t>(e->value);
    if (((v >> 16) & 0xFF) != node || (v & 0xFFFF) == 0) continue;
    Consumer& c = consumers_[k];
    if (c.lost) {
      Log(fmt::format("heartbeat of node {} is back", node));
      c.lost = false;
      bool any = false;
      for (uint8_t j = 1; j <= 4; ++j) any = any || consumers_[j].lost;
      if (!any && hb_error_) {
        hb_error_ = false;
        SendEmcy(emcy_code::kNoError, ErrorRegister());
      }
    }
    c.armed = true;  // CiA 301: monitoring starts with the first heartbeat
    c.last = now_;
  }
}

void SimDrive::Impl::CheckConsumers() {
  if (nmt_ == SimNmtState::kOff || nmt_ == SimNmtState::kBooting) return;
  for (uint8_t k = 1; k <= 4; ++k) {
    const OdEntry* e = Find(0x1016, k);
    if (!e) return;
    Consumer& c = consumers_[k];
    const auto v = static_cast<uint32_t>(e->value);
    const int64_t ms = v & 0xFFFF;
    if (!c.armed || ms == 0) continue;
    if (now_ - c.last >= MsToNs(ms)) {
      c.armed = false;  // until the next heartbeat
      c.lost = true;
      HeartbeatLost(static_cast<uint8_t>((v >> 16) & 0xFF), ms);
    }
  }
}

// The master (or another node this drive consumes) went silent: EMCY 0x8130, the abort connection
// option (0x6007) on the power drive, then the error behaviour (0x1029:01) on NMT.
void SimDrive::Impl::HeartbeatLost(uint8_t node, int64_t ms) {
  ++heartbeat_losses_;
  last_heartbeat_loss_ = now_;
  const int64_t option = ValueOr(0x6007, 0, 0);
  Log(fmt::format("heartbeat of node {} lost (consumer time {} ms); abort connection option {}", node, ms, option));
  hb_error_ = true;
  if (option == 1 || option < 0) {  // fault signal (manufacturer-specific codes: the same here)
    RaiseFault(emcy_code::kHeartbeat, fmt::format("heartbeat of node {} lost", node));
  } else {
    SendEmcy(emcy_code::kHeartbeat, ErrorRegister());
    if (option == 2 && PowerStageOn()) {  // disable voltage command
      PowerStageOff();
      SetState(Cia402State::kSwitchOnDisabled);
    } else if (option == 3 && state_ == Cia402State::kOperationEnabled) {  // quick stop command
      HandleControlword(static_cast<uint16_t>((cw_ & ~0x0086u) | 0x0002u));
    }
  }
  TpdoOutput(true);  // the new statusword goes out before the NMT reaction ends the PDOs
  const int64_t behaviour = ValueOr(0x1029, 1, 1);
  if (behaviour == 0 && nmt_ == SimNmtState::kOperational) SetNmt(SimNmtState::kPreOperational);
  if (behaviour == 2) SetNmt(SimNmtState::kStopped);
}

void SimDrive::Impl::HandleFrame(const fw::CanFrame& f) {
  if (nmt_ == SimNmtState::kOff || nmt_ == SimNmtState::kBooting) return;
  if (f.error || f.extended) return;
  if (f.id == 0x000) return HandleNmt(f);
  if (f.id == 0x600u + node_) return HandleSdo(f);
  if (f.id > 0x700u && f.id <= 0x77Fu && f.id != 0x700u + node_ && f.dlc >= 1 && !f.rtr)
    return HandleHeartbeatOf(static_cast<uint8_t>(f.id - 0x700u), f.data[0]);
  const uint32_t rpdo_id = static_cast<uint32_t>(Value(0x1400, 1)) & 0x7FF;
  if (f.id == rpdo_id && !f.rtr) return HandleRpdo(f);
}

// ============================================================================ NMT, EMCY

void SimDrive::Impl::HandleNmt(const fw::CanFrame& f) {
  if (f.dlc != 2) return;
  const uint8_t cs = f.data[0], node = f.data[1];
  if (node != 0 && node != node_) return;
  switch (cs) {
    case 0x01: SetNmt(SimNmtState::kOperational); break;
    case 0x02: SetNmt(SimNmtState::kStopped); break;
    case 0x80: SetNmt(SimNmtState::kPreOperational); break;
    case 0x81: Reboot("NMT reset node"); break;
    case 0x82: ResetCommunication(); break;
    default: Log(fmt::format("unknown NMT command 0x{:02X} ignored", cs));
  }
}

void SimDrive::Impl::SetNmt(SimNmtState s) {
  if (s == nmt_) return;
  Log("NMT " + ToString(nmt_) + " -> " + ToString(s));
  nmt_ = s;
  if (s == SimNmtState::kOperational) tpdo_force_ = true;  // event-driven TPDO: sent on entering operational
  if (s == SimNmtState::kStopped) sdo_ = SdoTransfer{};
}

void SimDrive::Impl::ResetCommunication() {
  Log("NMT reset communication");
  BuildDictionary(true);  // 0x1000..0x1FFF back to the defaults
  history_.clear();
  for (Consumer& c : consumers_) c = Consumer{};
  hb_error_ = false;
  sdo_ = SdoTransfer{};
  sdo_out_.clear();
  tpdo_last_time_ = -1;
  tpdo_force_ = false;
  nmt_ = SimNmtState::kPreOperational;
  ++boot_count_;
  SendFrame(0x700u + node_, {0x00});
  RestartHeartbeat();
}

uint8_t SimDrive::Impl::RegisterBitsFor(uint16_t code) {
  uint8_t reg = 0x01;  // generic
  switch (code >> 12) {
    case 0x2: reg |= 0x02; break;  // current
    case 0x3: reg |= 0x04; break;  // voltage
    case 0x4: reg |= 0x08; break;  // temperature
    case 0x8:
      if ((code & 0xFF00) == 0x8100 || (code & 0xFF00) == 0x8200)
        reg |= 0x10;  // communication
      else
        reg |= 0x20;  // device profile specific (0x86xx following error, ...)
      break;
    case 0xF: reg |= 0x80; break;  // manufacturer specific
    default: break;
  }
  return reg;
}

uint8_t SimDrive::Impl::ErrorRegister() const {
  return static_cast<uint8_t>(fault_reg_ | ((comm_warning_ || hb_error_) ? 0x11 : 0));
}

void SimDrive::Impl::SendEmcy(uint16_t code, uint8_t reg) {
  if (code != 0) {
    history_.push_front(code);
    if (history_.size() > 8) history_.pop_back();
    last_error_code_ = code;
  }
  if (nmt_ != SimNmtState::kPreOperational && nmt_ != SimNmtState::kOperational) return;
  SendFrame(0x80u + node_, {static_cast<uint8_t>(code), static_cast<uint8_t>(code >> 8), reg, 0, 0, 0, 0, 0});
}

// ============================================================================ CiA 402

bool SimDrive::Impl::PowerStageOn() const {
  return state_ == Cia402State::kOperationEnabled || state_ == Cia402State::kQuickStopActive ||
         state_ == Cia402State::kFaultReactionActive;
}

void SimDrive::Impl::SetState(Cia402State s) {
  if (s == state_) return;
  Log(ToString(state_) + " -> " + ToString(s));
  state_ = s;
}

void SimDrive::Impl::PowerStageOff() {
  profile_active_ = false;
  purpose_ = kNone;
  v_ = 0;
  pd_ = x_;
  vd_ = ad_ = 0;
  pp_.moving = false;
  pp_.buffered.reset();
  pp_.ack = false;
  pp_.halted = false;
  pp_.limited = false;
  fe_since_ = -1;
  if (homing_ == Homing::kInProgress) homing_ = Homing::kInterrupted;
}

void SimDrive::Impl::EnterOperationEnabled() {
  SetState(Cia402State::kOperationEnabled);
  pd_ = x_;
  vd_ = ad_ = 0;
  profile_active_ = false;
  purpose_ = kNone;
  pp_ = Pp{};
  pp_.target = pp_.last_target = std::round(x_);
  pp_.reached = true;
  pp_.in_window_since = sim_ - MsToNs(ValueOr(0x6068, 0, opt_.position_window_time.count()));
  homing_ = Homing::kIdle;
  fe_since_ = -1;
}

void SimDrive::Impl::HandleControlword(uint16_t cw) {
  const uint16_t prev = cw_;
  cw_ = cw;
  const bool reset_edge = (cw & 0x80) && !(prev & 0x80);
  if (state_ == Cia402State::kFault) {
    if (reset_edge) FaultReset();
    return;
  }
  if (state_ == Cia402State::kFaultReactionActive || state_ == Cia402State::kNotReadyToSwitchOn) return;
  if (cw & 0x80) return;  // bit 7 high: only its rising edge means something (fault reset)

  const bool shutdown = (cw & 0x87) == 0x06;
  const bool switch_on = (cw & 0x8F) == 0x07;  // also "disable operation"
  const bool enable = (cw & 0x8F) == 0x0F;     // "switch on + enable operation" / "enable operation"
  const bool disable_voltage = (cw & 0x82) == 0x00;
  const bool quick_stop = (cw & 0x86) == 0x02;

  auto try_enable = [&] {
    const SimDriveFaults& f = opt_.faults;
    if (f.refuse_enable != SimDriveFaults::RefuseEnable::kNo &&
        (f.refuse_enable_attempts == 0 || enable_refusals_ < f.refuse_enable_attempts)) {
      ++enable_refusals_;
      if (f.refuse_enable == SimDriveFaults::RefuseEnable::kStaySwitchedOn) {
        Log("enable operation refused (fault injection): staying in Switched on");
      } else {
        RaiseFault(f.refuse_enable_error_code, "enable operation refused (fault injection)");
      }
      return;
    }
    EnterOperationEnabled();  // transition 4
  };

  switch (state_) {
    case Cia402State::kSwitchOnDisabled:
      if (shutdown) SetState(Cia402State::kReadyToSwitchOn);  // 2
      break;
    case Cia402State::kReadyToSwitchOn:
      if (switch_on) {
        SetState(Cia402State::kSwitchedOn);  // 3
      } else if (enable) {
        SetState(Cia402State::kSwitchedOn);  // 3, then 4 at once
        try_enable();
      } else if (disable_voltage || quick_stop) {
        SetState(Cia402State::kSwitchOnDisabled);  // 7
      }
      break;
    case Cia402State::kSwitchedOn:
      if (enable)
        try_enable();  // 4
      else if (shutdown)
        SetState(Cia402State::kReadyToSwitchOn);  // 6
      else if (disable_voltage || quick_stop)
        SetState(Cia402State::kSwitchOnDisabled);  // 10
      break;
    case Cia402State::kOperationEnabled:
      if (switch_on) {
        PowerStageOff();
        SetState(Cia402State::kSwitchedOn);  // 5
      } else if (shutdown) {
        PowerStageOff();
        SetState(Cia402State::kReadyToSwitchOn);  // 8
      } else if (disable_voltage) {
        PowerStageOff();
        SetState(Cia402State::kSwitchOnDisabled);  // 9
      } else if (quick_stop) {
        SetState(Cia402State::kQuickStopActive);  // 11; quick stop option code 2: ramp, then Switch on disabled
        pp_.moving = false;
        pp_.buffered.reset();
        pp_.halted = false;
        StartStop(std::min<double>(static_cast<double>(Value(0x6085, 0)), opt_.max_accel_counts_s2), kQuickStop);
      }
      break;
    case Cia402State::kQuickStopActive:
      if (disable_voltage) {
        PowerStageOff();
        SetState(Cia402State::kSwitchOnDisabled);  // 12
      }
      break;
    default: break;
  }

  if (state_ != Cia402State::kOperationEnabled) return;
  // Operation-mode specific bits.
  const bool b4 = cw & 0x10;
  const bool rising4 = b4 && !(prev & 0x10);
  if (mode_ == 1) {
    if (!b4) pp_.ack = false;
    if (rising4 && !(pp_.ack || pp_.buffered)) {  // ready for a new set-point
      AcceptSetpoint(static_cast<int32_t>(Value(0x607A, 0)), cw & 0x40, cw & 0x20);
      if (state_ != Cia402State::kOperationEnabled) return;  // a reboot on this set-point
    } else if (rising4) {
      Log("new set-point ignored: not ready (set-point buffer full)");
    }
    const bool halt = cw & 0x100;
    if (halt && !pp_.halted) {
      pp_.halted = true;
      StartStop(std::min<double>(static_cast<double>(ValueOr(0x6084, 0, Value(0x6083, 0))), opt_.max_accel_counts_s2),
                kHalt);
    } else if (!halt && pp_.halted) {
      pp_.halted = false;
      if (pp_.moving) StartMoveProfile(pp_.target);
    }
  } else if (mode_ == 6) {
    if (rising4) StartHoming();
    if (!b4 && homing_ == Homing::kInProgress) {
      homing_ = Homing::kInterrupted;
      Log("homing interrupted (bit 4 cleared)");
    }
  }
}

void SimDrive::Impl::RaiseFault(uint16_t code, const std::string& why) {
  const uint8_t reg = RegisterBitsFor(code);
  Log(fmt::format("fault 0x{:04X}: {}", code, why));
  fault_reg_ |= reg;
  SendEmcy(code, ErrorRegister());
  switch (state_) {
    case Cia402State::kOperationEnabled:
    case Cia402State::kQuickStopActive:
      SetState(Cia402State::kFaultReactionActive);
      pp_.moving = false;
      pp_.buffered.reset();
      pp_.ack = false;
      pp_.halted = false;
      if (homing_ == Homing::kInProgress) homing_ = Homing::kInterrupted;
      StartStop(std::min<double>(static_cast<double>(Value(0x6085, 0)), opt_.max_accel_counts_s2), kFaultReaction);
      break;
    case Cia402State::kFaultReactionActive:
    case Cia402State::kFault: break;
    default:
      PowerStageOff();
      SetState(Cia402State::kFault);
  }
}

void SimDrive::Impl::FaultReset() {
  Log("fault reset");
  fault_reg_ = 0;
  fe_latched_ = false;
  fe_since_ = -1;
  stalled_ = false;  // the jam is cleared with the fault
  SetState(Cia402State::kSwitchOnDisabled);  // 15
  SendEmcy(emcy_code::kNoError, ErrorRegister());
}

void SimDrive::Impl::SetMode(int8_t mode) {
  if (mode == mode_) return;
  Log(fmt::format("mode of operation {} -> {}", mode_, mode));
  mode_ = mode;
  if (state_ == Cia402State::kOperationEnabled) {
    if (profile_active_ && purpose_ != kModeStop)
      StartStop(std::min<double>(static_cast<double>(ValueOr(0x6084, 0, Value(0x6083, 0))), opt_.max_accel_counts_s2),
                kModeStop);
    const double where = profile_active_ ? profile_.end_position() : pd_;
    pp_ = Pp{};
    pp_.target = pp_.last_target = std::round(where);
    pp_.reached = false;
  }
  homing_ = Homing::kIdle;
}

void SimDrive::Impl::AcceptSetpoint(int32_t raw, bool relative, bool immediate) {
  ++setpoints_;
  const SimDriveFaults& f = opt_.faults;
  if (f.reboot_at_setpoint && !fired_reboot_sp_ && setpoints_ == *f.reboot_at_setpoint) {
    fired_reboot_sp_ = true;
    Reboot(fmt::format("fault injection: set-point {}", setpoints_).c_str());
    return;
  }
  const double target = (relative ? pp_.last_target : 0.0) + static_cast<double>(raw);
  pp_.last_target = target;
  pp_.ack = true;
  pp_.reached = false;
  pp_.in_window_since = -1;
  if (!pp_.moving || immediate) {
    pp_.moving = true;
    pp_.target = target;
    pp_.buffered.reset();
    if (!pp_.halted) StartMoveProfile(target);
    Log(fmt::format("set-point {} accepted: target {:.0f}{}{}", setpoints_, target, relative ? " (relative)" : "",
                    immediate ? " (immediately)" : ""));
  } else {
    pp_.buffered = target;
    Log(fmt::format("set-point {} buffered: target {:.0f}", setpoints_, target));
  }
}

void SimDrive::Impl::StartMoveProfile(double target) {
  const double v_set = static_cast<double>(Value(0x6081, 0)), a_set = static_cast<double>(Value(0x6083, 0)),
               d_set = static_cast<double>(ValueOr(0x6084, 0, Value(0x6083, 0)));
  const double v_max = std::min(static_cast<double>(Value(0x607F, 0)), opt_.max_velocity_counts_s);
  const double vmax = std::min(v_set, v_max), acc = std::min(a_set, opt_.max_accel_counts_s2),
               dec = std::min(d_set, opt_.max_accel_counts_s2);
  pp_.limited = vmax < v_set || acc < a_set || dec < d_set;
  profile_ = MotionProfile::ToTarget(pd_, vd_, target, vmax, acc, dec);
  profile_start_ = sim_;
  profile_active_ = true;
  purpose_ = kMove;
}

void SimDrive::Impl::StartStop(double dec, int purpose) {
  profile_ = MotionProfile::Stop(pd_, vd_, dec);
  profile_start_ = sim_;
  profile_active_ = true;
  purpose_ = purpose;
}

void SimDrive::Impl::OnDemandDone() {
  const int purpose = purpose_;
  purpose_ = kNone;
  switch (purpose) {
    case kMove:
      pp_.limited = false;
      if (pp_.buffered) {
        pp_.target = *pp_.buffered;
        pp_.buffered.reset();
        StartMoveProfile(pp_.target);
      } else {
        pp_.moving = false;
        pp_.in_window_since = -1;
      }
      break;
    case kQuickStop:
    case kFaultReaction:
      // The demand is at rest; the power stage goes off once the shaft is (StepMotion).
      purpose_ = purpose;
      stopping_since_ = sim_;
      break;
    default: break;  // halt, mode stop: hold
  }
}

void SimDrive::Impl::StartHoming() {
  if (profile_active_ || std::fabs(vd_) > 0) {
    homing_ = Homing::kError;
    Log("homing refused: the axis is moving");
    return;
  }
  homing_ = Homing::kInProgress;
  homing_done_at_ = sim_ + ToNs(opt_.homing_time);
  Log(fmt::format("homing method {} started", Value(0x6098, 0)));
}

uint16_t SimDrive::Impl::Statusword() const {
  uint16_t sw = 0;
  switch (state_) {
    case Cia402State::kNotReadyToSwitchOn: sw = 0x0000; break;
    case Cia402State::kSwitchOnDisabled: sw = 0x0040; break;
    case Cia402State::kReadyToSwitchOn: sw = 0x0021; break;
    case Cia402State::kSwitchedOn: sw = 0x0023; break;
    case Cia402State::kOperationEnabled: sw = 0x0037; break;
    case Cia402State::kQuickStopActive: sw = 0x0017; break;
    case Cia402State::kFaultReactionActive: sw = 0x001F; break;
    case Cia402State::kFault: sw = 0x0008; break;
  }
  if (state_ != Cia402State::kNotReadyToSwitchOn) sw |= 0x0100;  // maxon: offset current measured
  sw |= 0x0200;                                                  // remote: the controlword is obeyed
  if (comm_warning_) sw |= 0x0080;                               // warning
  const bool at_rest = std::fabs(vd_) < 1e-9 &&
                       (!profile_active_ || static_cast<double>(sim_ - profile_start_) * 1e-9 >= profile_.duration());
  bool reached = true;
  if (state_ == Cia402State::kOperationEnabled) {
    if (mode_ == 1) {
      reached = pp_.halted ? at_rest : pp_.reached;
      if (pp_.ack || pp_.buffered) sw |= 0x1000;
      if (pp_.limited && pp_.moving) sw |= 0x0800;
    } else if (mode_ == 6) {
      switch (homing_) {
        case Homing::kIdle:
        case Homing::kInterrupted: reached = true; break;
        case Homing::kInProgress: reached = false; break;
        case Homing::kAttained: reached = true; sw |= 0x1000; break;
        case Homing::kError: reached = at_rest; sw |= 0x2000; break;
      }
    } else {
      reached = at_rest;
    }
  } else if (state_ == Cia402State::kQuickStopActive || state_ == Cia402State::kFaultReactionActive) {
    reached = at_rest;
  }
  if (reached) sw |= 0x0400;
  if (fe_latched_) sw |= 0x2000;
  return sw;
}

// ============================================================================ time step

void SimDrive::Impl::Tick() {
  if (nmt_ == SimNmtState::kOff) return;
  if (nmt_ == SimNmtState::kBooting) {
    if (sim_ >= boot_due_) FinishBoot();
    return;
  }
  const SimDriveFaults& f = opt_.faults;
  const Ns rel = sim_ - t0_;
  if (f.reboot_at && !fired_reboot_at_ && rel >= ToNs(*f.reboot_at)) {
    fired_reboot_at_ = true;
    Reboot("fault injection: reboot_at");
    return;
  }
  if (f.heartbeat_stops_at && !hb_stopped_ && rel >= ToNs(*f.heartbeat_stops_at)) {
    hb_stopped_ = true;
    Log("heartbeat producer stopped (fault injection)");
  }
  if (f.fault_at && !fired_fault_at_ && rel >= ToNs(*f.fault_at)) {
    fired_fault_at_ = true;
    RaiseFault(f.fault_error_code, "fault injection: fault_at");
  }
  if (f.stall_at && !fired_stall_at_ && rel >= ToNs(*f.stall_at)) {
    fired_stall_at_ = true;
    stalled_ = true;
    v_ = 0;
    Log(fmt::format("shaft stalled at {:.1f} (fault injection)", x_));
  }
  StepMotion();
}

void SimDrive::Impl::StepMotion() {
  const double dt = static_cast<double>(kTick) * 1e-9;
  if (!PowerStageOn()) {
    v_ = 0;
    pd_ = x_;
    vd_ = ad_ = 0;
    return;
  }
  // Demand.
  if (profile_active_) {
    const double t = static_cast<double>(sim_ - profile_start_) * 1e-9;
    profile_.Sample(t, &pd_, &vd_, &ad_);
    if (t >= profile_.duration()) {
      profile_active_ = false;
      OnDemandDone();
      if (!PowerStageOn()) return;
    }
  } else {
    vd_ = ad_ = 0;
  }
  // Servo: PD on the position error with velocity feed-forward, no acceleration feed-forward.
  const SimDriveFaults& f = opt_.faults;
  const double w = 2 * std::numbers::pi * opt_.servo_bandwidth_hz, z = opt_.servo_damping;
  const double x_prev = x_;
  if (!stalled_) {
    const double acc = w * w * (pd_ - x_) + 2 * z * w * (vd_ - v_);
    v_ += acc * dt;
    if (f.overload_max_velocity_counts_s)
      v_ = std::clamp(v_, -*f.overload_max_velocity_counts_s, *f.overload_max_velocity_counts_s);
    x_ += v_ * dt;
    if (f.stall_at_position_counts && !fired_stall_pos_ && Crossed(x_prev, x_, *f.stall_at_position_counts)) {
      fired_stall_pos_ = true;
      stalled_ = true;
      x_ = *f.stall_at_position_counts;
      v_ = 0;
      Log(fmt::format("shaft stalled at {:.1f} (fault injection)", x_));
    }
  } else {
    v_ = 0;
  }
  if (f.fault_at_position_counts && !fired_fault_pos_ && Crossed(x_prev, x_, *f.fault_at_position_counts)) {
    fired_fault_pos_ = true;
    RaiseFault(f.fault_error_code, fmt::format("fault injection: position {:.0f} reached", *f.fault_at_position_counts));
  }
  if (!profile_active_ && (purpose_ == kQuickStop || purpose_ == kFaultReaction)) {
    // Standstill: the servo has settled on the stopped demand (or a stall holds the shaft).
    const bool still = stalled_ || (std::fabs(v_) < 10 && std::fabs(pd_ - x_) < 2) ||
                       sim_ - stopping_since_ >= MsToNs(250);
    if (still) {
      const bool fault = purpose_ == kFaultReaction;
      PowerStageOff();
      SetState(fault ? Cia402State::kFault : Cia402State::kSwitchOnDisabled);
      return;
    }
  }
  if (state_ != Cia402State::kOperationEnabled) return;

  // Following error (0x6065 window, 0x6066 timeout); the maxon reaction: EMCY 0x8611, Fault.
  const int64_t fe_window = Value(0x6065, 0);
  if (fe_window != 0xFFFFFFFFll && std::fabs(pd_ - x_) > static_cast<double>(fe_window)) {
    if (fe_since_ < 0) fe_since_ = sim_;
    if (sim_ - fe_since_ >= MsToNs(Value(0x6066, 0))) {
      fe_latched_ = true;
      RaiseFault(emcy_code::kFollowingError,
                 fmt::format("following error {:.0f} counts beyond the window of {}", pd_ - x_, fe_window));
      return;
    }
  } else {
    fe_since_ = -1;
  }

  if (mode_ == 1) {  // target reached: profile done, |actual - target| <= window for window time
    if (!pp_.moving && !pp_.buffered) {
      const int64_t window = ValueOr(0x6067, 0, opt_.position_window_counts);
      const double err = std::fabs(std::round(x_) - pp_.target);
      if (window == 0xFFFFFFFFll || err <= static_cast<double>(window)) {
        if (pp_.in_window_since < 0) pp_.in_window_since = sim_;
        const bool was = pp_.reached;
        pp_.reached = sim_ - pp_.in_window_since >= MsToNs(ValueOr(0x6068, 0, opt_.position_window_time.count()));
        if (pp_.reached && !was) Log(fmt::format("target {:.0f} reached", pp_.target));
      } else {
        pp_.in_window_since = -1;
        pp_.reached = false;
      }
    }
  } else if (mode_ == 6 && homing_ == Homing::kInProgress && sim_ >= homing_done_at_) {
    if (f.homing_error) {
      homing_ = Homing::kError;
      Log("homing error (fault injection)");
    } else {
      // Methods 35 / 37: the current position is the home position (0x6064 := home offset).
      const double home = static_cast<double>(Value(0x607C, 0));
      const double shift = home - x_;
      shaft_offset_ -= shift;
      x_ += shift;
      pd_ = x_;
      pp_.target = pp_.last_target = std::round(x_);
      homing_ = Homing::kAttained;
      Log(fmt::format("homing attained: position := {:.0f}", home));
    }
  }
}

// ============================================================================ PDOs

void SimDrive::Impl::HandleRpdo(const fw::CanFrame& f) {
  if (nmt_ != SimNmtState::kOperational || !PdoValid(0x1400)) return;
  const int n = static_cast<int>(Value(0x1600, 0));
  struct M {
    uint16_t index;
    uint8_t sub;
    size_t bytes;
  };
  std::vector<M> maps;
  size_t total = 0;
  for (int i = 1; i <= n; ++i) {
    const uint32_t e = static_cast<uint32_t>(Value(0x1600, static_cast<uint8_t>(i)));
    maps.push_back({static_cast<uint16_t>(e >> 16), static_cast<uint8_t>(e >> 8), (e & 0xFF) / 8u});
    total += (e & 0xFF) / 8u;
  }
  if (f.dlc < total) {
    Log(fmt::format("RPDO with {} bytes, {} mapped: not processed", f.dlc, total));
    comm_warning_ = true;
    SendEmcy(emcy_code::kPdoLength, ErrorRegister());
    return;
  }
  if (comm_warning_) {
    comm_warning_ = false;
    SendEmcy(emcy_code::kNoError, ErrorRegister());
  }
  // Write every mapped object, the controlword last (so a target in the same frame is used).
  size_t off = 0;
  std::optional<std::pair<const uint8_t*, size_t>> cw;
  for (const M& m : maps) {
    const uint8_t* p = f.data.data() + off;
    off += m.bytes;
    if (m.index == 0x6040 && m.sub == 0) {
      cw = {p, m.bytes};
      continue;
    }
    if (uint32_t c = Write(m.index, m.sub, p, m.bytes))
      Log(fmt::format("RPDO value for {:04X}:{:02X} refused (0x{:08X})", m.index, m.sub, c));
  }
  if (cw) Write(0x6040, 0, cw->first, cw->second);
}

void SimDrive::Impl::TpdoOutput(bool force) {
  if (nmt_ != SimNmtState::kOperational || !PdoValid(0x1800)) return;
  const uint16_t sw = Statusword();
  bool due = force || tpdo_force_ || sw != tpdo_last_sw_;
  const int64_t event_ms = Value(0x1800, 5);
  if (event_ms > 0 && tpdo_last_time_ >= 0 && now_ - tpdo_last_time_ >= MsToNs(event_ms)) due = true;
  if (event_ms > 0 && tpdo_last_time_ < 0) due = true;
  if (!due) return;
  const Ns inhibit = Value(0x1800, 3) * 100'000;
  if (tpdo_last_time_ >= 0 && now_ - tpdo_last_time_ < inhibit) return;  // sent when the inhibit time is over
  std::vector<uint8_t> data;
  const int n = static_cast<int>(Value(0x1A00, 0));
  for (int i = 1; i <= n; ++i) {
    const uint32_t e = static_cast<uint32_t>(Value(0x1A00, static_cast<uint8_t>(i)));
    std::vector<uint8_t> bytes;
    if (Read(static_cast<uint16_t>(e >> 16), static_cast<uint8_t>(e >> 8), &bytes) != 0) bytes.assign((e & 0xFF) / 8u, 0);
    data.insert(data.end(), bytes.begin(), bytes.end());
  }
  data.resize(std::min<size_t>(data.size(), 8));
  Send(fw::CanFrame::Make(static_cast<uint32_t>(Value(0x1800, 1)) & 0x7FF, data));
  tpdo_last_time_ = now_;
  tpdo_last_sw_ = sw;
  tpdo_force_ = false;
}

// ============================================================================ public API

SimDrive::SimDrive(fw::CanBus& bus, const fw::Clock& clock, SimDriveOptions options)
    : impl_(std::make_unique<Impl>(bus, clock, std::move(options))) {}
SimDrive::~SimDrive() = default;

void SimDrive::PowerOn() { impl_->PowerOn(); }
void SimDrive::Poll() { impl_->Poll(std::nullopt); }
void SimDrive::Poll(const std::optional<fw::CanFrame>& first) { impl_->Poll(first); }

double SimDrive::PositionCounts() const { return impl_->x_; }
double SimDrive::PositionDeg() const { return impl_->x_ * 360.0 / impl_->opt_.counts_per_rev; }
double SimDrive::ShaftDeg() const { return (impl_->x_ + impl_->shaft_offset_) * 360.0 / impl_->opt_.counts_per_rev; }
double SimDrive::VelocityCountsS() const { return impl_->v_; }
double SimDrive::DemandCounts() const { return impl_->pd_; }
uint16_t SimDrive::Statusword() const { return impl_->Statusword(); }
uint16_t SimDrive::Controlword() const { return impl_->cw_; }
int8_t SimDrive::ModeDisplay() const { return impl_->mode_; }
Cia402State SimDrive::State() const { return impl_->state_; }
SimNmtState SimDrive::Nmt() const { return impl_->nmt_; }
uint8_t SimDrive::ErrorRegister() const { return impl_->ErrorRegister(); }
const SimDriveOptions& SimDrive::options() const { return impl_->opt_; }

SimDriveSnapshot SimDrive::Snapshot() const {
  const Impl& d = *impl_;
  SimDriveSnapshot s;
  s.nmt = d.nmt_;
  s.state = d.state_;
  s.statusword = d.Statusword();
  s.controlword = d.cw_;
  s.mode_display = d.mode_;
  s.position_counts = d.x_;
  s.demand_counts = d.pd_;
  s.velocity_counts_s = d.v_;
  s.target_counts = d.pp_.target;
  s.shaft_deg = ShaftDeg();
  s.last_error_code = d.last_error_code_;
  s.setpoints_accepted = d.setpoints_;
  s.boot_count = d.boot_count_;
  s.heartbeat_losses = d.heartbeat_losses_;
  s.held_up = d.held_up_;
  s.last_heartbeat_loss = std::chrono::nanoseconds(d.last_heartbeat_loss_);
  s.sim_time = std::chrono::nanoseconds(d.sim_);
  return s;
}

}  // namespace ngarig::sim
