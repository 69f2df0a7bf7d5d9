#include "ngarig/firmware_iface/turntable.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <cerrno>
#include <cmath>
#include <csignal>
#include <limits>
#include <mutex>
#include <thread>

#include "ngarig/firmware_iface/canopen_error.h"
#include "ngarig/firmware_iface/error.h"

namespace ngarig::fw {

using std::chrono::milliseconds;
using std::chrono::nanoseconds;

namespace {

int64_t Ms(nanoseconds d) { return std::chrono::duration_cast<milliseconds>(d).count(); }

// The signal flag (lock-free atomic int: async-signal-safe).
std::atomic<int> g_signal{0};
static_assert(std::atomic<int>::is_always_lock_free);

constexpr size_t kMaxFramesPerPump = 512;

}  // namespace

// ---- options ----

void TurntableOptions::Check() const {
  auto fail = [](const std::string& field, const std::string& range, const std::string& got) {
    throw InputError(fmt::format("turntable options: {} must be {}, got {}", field, range, got));
  };
  auto ms_in = [&](milliseconds v, milliseconds lo, milliseconds hi, const char* field) {
    if (v < lo || v > hi) fail(field, fmt::format("in {}..{} ms", lo.count(), hi.count()), fmt::format("{} ms", v.count()));
  };
  auto pos_in = [&](double v, double hi, const char* field) {
    if (!(v > 0 && v <= hi)) fail(field, fmt::format("in (0, {}]", hi), fmt::format("{}", v));
  };
  if (node_id < 1 || node_id > 127) fail("node_id", "in 1..127", std::to_string(node_id));
  if (motor_counts_per_rev < 1 || motor_counts_per_rev > (1u << 24))
    fail("motor_counts_per_rev", "in 1..16777216", std::to_string(motor_counts_per_rev));
  pos_in(gear_ratio, 10000, "gear_ratio");
  const double total = motor_counts_per_rev * gear_ratio;
  if (std::abs(total - std::round(total)) > 1e-6 || std::round(total) < 1)
    fail("motor_counts_per_rev x gear_ratio", "a whole number of counts per table revolution",
         fmt::format("{}", total));
  if (std::round(total) > (1LL << 30)) fail("motor_counts_per_rev x gear_ratio", "at most 2^30", fmt::format("{}", total));
  pos_in(profile_velocity_deg_s, 3600, "profile_velocity_deg_s");
  pos_in(profile_acceleration_deg_s2, 36000, "profile_acceleration_deg_s2");
  pos_in(profile_deceleration_deg_s2, 36000, "profile_deceleration_deg_s2");
  pos_in(position_window_deg, 10, "position_window_deg");
  if (window_time_ms > 65535) fail("window_time_ms", "in 0..65535", std::to_string(window_time_ms));
  ms_in(settle_timeout, milliseconds(1), std::chrono::minutes(10), "settle_timeout");
  ms_in(homing_timeout, milliseconds(1), std::chrono::minutes(10), "homing_timeout");
  ms_in(sdo_timeout, milliseconds(1), std::chrono::seconds(60), "sdo_timeout");
  ms_in(heartbeat_period, milliseconds(1), milliseconds(65535), "heartbeat_period");
  if (!(heartbeat_consumer_factor >= 1.1 && heartbeat_consumer_factor <= 10))
    fail("heartbeat_consumer_factor", "in [1.1, 10]", fmt::format("{}", heartbeat_consumer_factor));
  ms_in(boot_timeout, milliseconds(1), std::chrono::minutes(10), "boot_timeout");
  ms_in(state_timeout, milliseconds(1), std::chrono::seconds(60), "state_timeout");
  ms_in(stop_timeout, milliseconds(1), std::chrono::seconds(60), "stop_timeout");
  ms_in(sdo_poll_period, milliseconds(0), milliseconds(1000), "sdo_poll_period");
  if (homing_method < -128 || homing_method > 127 || homing_method == 0)
    fail("homing_method", "a CiA 402 homing method (-128..127, not 0)", std::to_string(homing_method));
  if (homing_fallback_method < -128 || homing_fallback_method > 127)
    fail("homing_fallback_method", "-128..127 (0 = none)", std::to_string(homing_fallback_method));
  if (max_fault_resets < 0 || max_fault_resets > 10)
    fail("max_fault_resets", "in 0..10", std::to_string(max_fault_resets));
  // The derived drive values must fit their objects.
  const double cpr = std::round(total);
  auto fits_u32 = [&](double deg, const char* field) {
    if (deg * cpr / 360.0 >= 4294967295.0) fail(field, "small enough to fit the drive's 32-bit object", fmt::format("{}", deg));
  };
  fits_u32(profile_velocity_deg_s, "profile_velocity_deg_s");
  fits_u32(profile_acceleration_deg_s2, "profile_acceleration_deg_s2");
  fits_u32(profile_deceleration_deg_s2, "profile_deceleration_deg_s2");
}

int64_t TurntableOptions::CountsPerRev() const {
  return static_cast<int64_t>(std::llround(static_cast<double>(motor_counts_per_rev) * gear_ratio));
}

std::string ToString(TurntableState s) {
  switch (s) {
    case TurntableState::kDisconnected: return "disconnected";
    case TurntableState::kConnecting: return "connecting";
    case TurntableState::kReady: return "ready";
    case TurntableState::kMoving: return "moving";
    case TurntableState::kHoming: return "homing";
    case TurntableState::kStopped: return "stopped";
    case TurntableState::kFault: return "fault";
  }
  return "unknown";
}

std::string TurntableStatus::Describe() const {
  std::string out;
  out += fmt::format("turntable: {}\n", ToString(state));
  out += fmt::format("node: {}  NMT: {}  heartbeat: {}\n", node, nmt ? ToString(*nmt) : std::string("unknown"),
                     heartbeat_alive ? "alive" : "not alive");
  if (drive_status_valid)
    out += fmt::format("drive: {}  statusword {}\n", ToString(drive_state), DescribeStatusword(statusword));
  else
    out += "drive: no statusword yet\n";
  out += fmt::format("position: {:.4f} deg ({} counts)", position_deg, position_counts);
  if (target_counts) out += fmt::format("  target: {} counts", *target_counts);
  out += "\n";
  out += fmt::format("transport: {}\n", pdo_mode ? "PDO (RPDO1 controlword+target, TPDO1 statusword+position)"
                                                 : "SDO-only" + (fallback_reason.empty() ? std::string()
                                                                                         : " (" + fallback_reason + ")"));
  out += fmt::format("homed: {}{}\n", homed ? "yes" : "no", homed ? fmt::format(" (method {})", homing_method) : "");
  if (device_type) out += fmt::format("device type (0x1000): 0x{:08X}\n", *device_type);
  if (last_emcy) out += fmt::format("last EMCY ({} in all): {}\n", emcy_count, last_emcy->Describe());
  if (!last_error.empty()) out += fmt::format("last error: {}\n", last_error);
  return out;
}

// ---- turntable ----

namespace {
const TurntableOptions& Checked(const TurntableOptions& o) {
  o.Check();
  return o;
}
Cia402Options MasterOptions(const TurntableOptions& o) {
  Cia402Options m;
  m.state_timeout = o.state_timeout;
  m.setpoint_ack_timeout = std::max<nanoseconds>(milliseconds(500), 2 * o.sdo_timeout);
  m.poll_period = o.sdo_poll_period;
  m.use_pdo = o.use_pdo;
  m.max_fault_resets = o.max_fault_resets;
  return m;
}
HeartbeatOptions HbOptions(const TurntableOptions& o) {
  HeartbeatOptions h;
  h.first_timeout = o.boot_timeout;
  h.consumer_time = std::chrono::duration_cast<nanoseconds>(o.heartbeat_period * o.heartbeat_consumer_factor);
  return h;
}
SdoOptions MakeSdoOptions(const TurntableOptions& o) {
  SdoOptions s;
  s.timeout = o.sdo_timeout;
  return s;
}
}  // namespace

Turntable::Turntable(CanBus& bus, const Clock& clock, TurntableOptions opts, std::function<void()> idle)
    : bus_(bus),
      clock_(clock),
      opts_(Checked(opts)),
      idle_(std::move(idle)),
      node_(static_cast<uint8_t>(opts_.node_id)),
      cpr_(opts_.CountsPerRev()),
      nmt_([this](const CanFrame& f) { Send(f); }),
      hb_(node_, HbOptions(opts_)),
      emcy_(node_),
      sdo_(node_, [this](const CanFrame& f) { Send(f); }, MakeSdoOptions(opts_)),
      master_(node_, sdo_, [this](const CanFrame& f) { Send(f); }, MasterOptions(opts_), &emcy_) {
  bus_.SetErrorMask(bus_.error_mask() | CanErrorMask::kDefault);
}

Turntable::~Turntable() {
  if (may_be_enabled_) Stop();
}

void Turntable::Send(const CanFrame& f) { bus_.Send(f); }

int32_t Turntable::TargetCounts(double deg) const {
  if (!std::isfinite(deg)) throw InputError(fmt::format("turntable: target angle {} deg is not finite", deg));
  const double c = std::round(deg * static_cast<double>(cpr_) / 360.0);
  if (c < std::numeric_limits<int32_t>::min() || c > std::numeric_limits<int32_t>::max())
    throw InputError(fmt::format("turntable: target {} deg is outside the drive's 32-bit position range", deg));
  return static_cast<int32_t>(c);
}

double Turntable::CountsToDeg(int64_t counts) const { return static_cast<double>(counts) * 360.0 / static_cast<double>(cpr_); }
double Turntable::PositionDeg() const { return CountsToDeg(master_.status().position); }
int32_t Turntable::PositionCounts() const { return master_.status().position; }

TurntableStatus Turntable::Status() const {
  TurntableStatus s;
  s.state = state_;
  s.node = node_;
  s.nmt = hb_.state();
  s.heartbeat_alive = hb_.status() == HeartbeatConsumer::Status::kAlive;
  s.drive_status_valid = master_.status().valid;
  s.statusword = master_.status().statusword;
  s.drive_state = master_.status().state();
  s.position_counts = master_.status().position;
  s.position_deg = PositionDeg();
  s.target_counts = target_;
  s.pdo_mode = master_.pdo_mode();
  s.fallback_reason = master_.fallback_reason();
  s.homed = homed_;
  s.homing_method = master_.homing_method_used();
  s.device_type = device_type_;
  s.last_emcy = emcy_.last();
  s.emcy_count = emcy_.count();
  s.last_error = last_error_;
  return s;
}

// ---- the loop ----

void Turntable::Dispatch(const CanFrame& f) {
  if (f.error) {
    if (f.id & CanErrorMask::kBusOff) bus_off_ = true;
    if (f.id & CanErrorMask::kRestarted) bus_off_ = false;
    spdlog::warn("CAN error frame on {}: class 0x{:03X}", bus_.Name(), f.id);
    return;
  }
  if (hb_.OnFrame(f)) return;
  if (emcy_.OnFrame(f)) return;
  if (sdo_.OnFrame(f)) return;
  master_.OnFrame(f);
}

void Turntable::Pump() {
  size_t n = 0;
  if (held_) {
    Dispatch(*held_);
    held_.reset();
    ++n;
  }
  while (n < kMaxFramesPerPump) {
    auto f = bus_.Receive(nanoseconds{0});
    if (!f) break;
    Dispatch(*f);
    ++n;
  }
  const nanoseconds now = clock_.Now();
  hb_.Step(now);
  emcy_.Step(now);
  master_.Step(now);  // before the SDO client: requests queued now go out in this iteration
  sdo_.Step(now);
  if (emcy_.count() != emcy_seen_) {
    emcy_seen_ = emcy_.count();
    if (auto r = emcy_.last()) {
      if (r->code == 0)
        spdlog::info("node {}: EMCY error reset", node_);
      else
        spdlog::warn("node {}: {}", node_, r->Describe());
    }
  }
}

void Turntable::Idle() {
  if (idle_) {
    idle_();
    return;
  }
  // Real time: wait up to 1 ms for the next frame (it is dispatched by the next Pump).
  held_ = bus_.Receive(milliseconds(1));
}

void Turntable::CheckStopRequest() {
  if (watch_signals_.load() && g_signal.load() != 0) stop_requested_.store(true);
  if (!stop_requested_.load()) return;
  const int sig = g_signal.load();
  Stop();
  throw InterruptedError(fmt::format("turntable: interrupted by {}; the motor was stopped (quick stop, then "
                                     "disable voltage)",
                                     sig == SIGINT    ? "SIGINT (Ctrl-C)"
                                     : sig == SIGTERM ? "SIGTERM"
                                                      : "a stop request"));
}

void Turntable::CheckHealth() {
  if (bus_off_)
    throw CanOperationError(fmt::format("CAN interface {} is bus-off", bus_.Name()),
                            "check the bus wiring, termination (120 ohm at both ends) and bitrate; the interface "
                            "restarts when the bus recovers");
  if (auto e = master_.TakeBackgroundError()) std::rethrow_exception(e);
  if (hb_.timed_out()) {
    if (hb_.heard() == 0)
      throw HeartbeatTimeoutError(
          fmt::format("node {}: the drive did not announce itself: no boot-up message and no heartbeat within {} ms",
                      node_, Ms(opts_.boot_timeout)),
          "check that the drive is powered, its node id (--node) and bitrate, and the CAN wiring and termination");
    throw HeartbeatTimeoutError(
        fmt::format("node {}: heartbeat lost: none for more than {} ms (producer period {} ms; last NMT state {})",
                    node_, Ms(hb_.options().consumer_time), opts_.heartbeat_period.count(),
                    hb_.state() ? ToString(*hb_.state()) : std::string("unknown")),
        "the drive stopped talking (power, cable, reset); check it, then reconnect");
  }
  if (watch_boot_ups_ && hb_.boot_ups() > boot_ups_base_)
    throw NodeRebootError(fmt::format("node {}: the drive rebooted (boot-up message received while configured); it "
                                      "lost its configuration and position reference",
                                      node_),
                          "check the drive's supply (brown-out) and its watchdog, then reconnect and home again");
  if (expect_operational_ && hb_.state() && *hb_.state() != NmtState::kOperational)
    throw NmtStateError(fmt::format("node {}: the drive left NMT operational (heartbeat says {})", node_,
                                    ToString(*hb_.state())),
                        "another NMT master on the bus, or the drive's own error behaviour (0x1029); reconnect");
}

template <class Done>
void Turntable::RunUntil(Done done, nanoseconds timeout, const std::string& what, bool health, bool stoppable) {
  const nanoseconds deadline = clock_.Now() + timeout;
  for (;;) {
    Pump();
    if (health) CheckHealth();
    if (done()) return;
    if (stoppable) CheckStopRequest();
    if (clock_.Now() >= deadline)
      throw CanTimeoutError(fmt::format("node {}: {} did not finish within {} ms", node_, what, Ms(timeout)),
                            "the drive does not answer as expected; check it and the bus, then reconnect");
    Idle();
  }
}

void Turntable::RunMasterOp(const std::string& what, nanoseconds timeout) {
  RunUntil([&] { return !master_.busy(); }, timeout, what);
  if (master_.op_state() == Cia402Master::OpState::kFailed) std::rethrow_exception(master_.op_error());
}

nanoseconds Turntable::SdoBudget(int requests) const {
  return requests * nanoseconds(opts_.sdo_timeout) + opts_.state_timeout + std::chrono::seconds(1);
}

template <class F>
void Turntable::Guard(const std::string& what, F f) {
  try {
    f();
  } catch (const InterruptedError& e) {
    last_error_ = e.what();
    if (state_ != TurntableState::kFault) state_ = TurntableState::kStopped;
    throw;
  } catch (const std::exception& e) {
    last_error_ = fmt::format("{}: {}", what, e.what());
    spdlog::error("turntable: {} failed: {}; stopping the motor", what, e.what());
    state_ = TurntableState::kFault;
    // Requests of the failed call (their callbacks refer to its stack) must not outlive it.
    sdo_.CancelAll();
    // A rebooted drive (or one out of NMT operational) no longer processes PDOs: stop it by SDO.
    if (dynamic_cast<const NodeRebootError*>(&e) || dynamic_cast<const NmtStateError*>(&e)) {
      master_.Reset();
      expect_operational_ = false;
    }
    Stop();
    state_ = TurntableState::kFault;
    throw;
  }
}

void Turntable::RequireReady(const std::string& what) const {
  if (state_ == TurntableState::kReady || state_ == TurntableState::kMoving) return;
  throw DriveStateError(fmt::format("turntable: cannot {}: the turntable is {}{}", what, ToString(state_),
                                    last_error_.empty() ? std::string() : " (" + last_error_ + ")"),
                        state_ == TurntableState::kDisconnected ? "Connect() first"
                                                                : "Connect() again to re-enable the drive",
                        master_.status().statusword);
}

// ---- operations ----

void Turntable::Connect(bool enable) {
  CheckStopRequest();
  Guard("connect", [&] {
    state_ = TurntableState::kConnecting;
    last_error_.clear();
    homed_ = false;
    target_.reset();
    watch_boot_ups_ = false;
    expect_operational_ = false;
    bus_off_ = false;
    master_.Reset();
    emcy_.Clear();
    hb_.set_options(HbOptions(opts_));
    hb_.Arm();

    // 1. The drive's first life sign.
    if (opts_.reset_communication_on_connect) {
      Pump();  // what was already queued (an old boot-up) is not the answer to this reset
      const uint32_t before = hb_.boot_ups();
      spdlog::info("node {}: NMT reset communication, waiting for the boot-up", node_);
      nmt_.ResetCommunication(node_);
      try {
        RunUntil([&] { return hb_.boot_ups() > before; }, nanoseconds(opts_.boot_timeout) + milliseconds(100),
                 "waiting for the boot-up message");
      } catch (const HeartbeatTimeoutError&) {
        throw;
      } catch (const CanTimeoutError&) {
        throw HeartbeatTimeoutError(
            fmt::format("node {}: no boot-up message within {} ms after NMT reset communication ({} heartbeat(s) "
                        "heard)",
                        node_, Ms(opts_.boot_timeout), hb_.heard()),
            "the drive does not reset on NMT reset communication; connect without the reset "
            "(reset_communication_on_connect = false, --no-reset)");
      }
    } else {
      RunUntil([&] { return hb_.heard() > 0; }, nanoseconds(opts_.boot_timeout) + milliseconds(100),
               "waiting for a heartbeat");
    }
    boot_ups_base_ = hb_.boot_ups();
    watch_boot_ups_ = true;
    spdlog::debug("node {}: alive (NMT {})", node_, hb_.state() ? ToString(*hb_.state()) : "?");

    // 2. Device type (optional) and heartbeat producer time.
    {
      bool done = false;
      sdo_.Upload(0x1000, 0, [&](const SdoResult& r) {
        done = true;
        if (r.ok()) {
          device_type_ = SdoValueU32(r.data, 4);
          if (device_type_ && (*device_type_ & 0xFFFF) != 402)
            spdlog::warn("node {}: device type 0x{:08X} is not a CiA 402 drive", node_, *device_type_);
        } else {
          try {
            std::rethrow_exception(r.error);
          } catch (const SdoAbortError& e) {
            spdlog::debug("node {}: no device type: {}", node_, e.text());
          }
        }
      });
      RunUntil([&] { return done; }, SdoBudget(1), "reading the device type (0x1000)");
    }
    {
      bool done = false;
      sdo_.Download(0x1017, 0, SdoBytesU16(static_cast<uint16_t>(opts_.heartbeat_period.count())),
                    [&](const SdoResult& r) {
                      done = true;
                      if (r.ok()) return;
                      try {
                        std::rethrow_exception(r.error);
                      } catch (const SdoAbortError& e) {
                        spdlog::warn("node {}: the drive refuses heartbeat producer time {} ms ({}); relying on its "
                                     "own heartbeat",
                                     node_, opts_.heartbeat_period.count(), e.text());
                      }
                    });
      RunUntil([&] { return done; }, SdoBudget(1), "setting the heartbeat producer time (0x1017)");
    }

    // 3. Pre-operational, PDO mapping, operational.
    nmt_.EnterPreOperational(node_);
    // From here on the drive holds configuration: a boot-up now is a reboot. (A boot-up that
    // was still on its way from before the reset lands before this point.)
    boot_ups_base_ = hb_.boot_ups();
    master_.ConfigurePdo();
    RunMasterOp("configuring the PDOs", SdoBudget(20));
    nmt_.Start(node_);
    try {
      RunUntil(
          [&] { return hb_.state() == NmtState::kOperational && hb_.status() == HeartbeatConsumer::Status::kAlive; },
          nanoseconds(opts_.boot_timeout), "waiting for NMT operational");
    } catch (const HeartbeatTimeoutError&) {
      throw;
    } catch (const CanTimeoutError&) {
      throw NmtStateError(fmt::format("node {}: the drive did not enter NMT operational within {} ms of NMT start "
                                      "(its heartbeat says {})",
                                      node_, Ms(opts_.boot_timeout),
                                      hb_.state() ? ToString(*hb_.state()) : std::string("nothing")),
                          "the drive refuses NMT start (an error in its error register, or it is not a CANopen "
                          "slave of this bus); check its display and EMCY messages");
    }
    expect_operational_ = true;

    // 4. Status, profile position mode, enable.
    master_.ReadStatus();
    RunMasterOp("reading the statusword and position", SdoBudget(2));
    spdlog::info("node {}: {} at {} counts; {}", node_, DescribeStatusword(master_.status().statusword),
                 master_.status().position, master_.pdo_mode() ? "PDO mode" : "SDO-only mode");
    if (!enable) {
      state_ = TurntableState::kStopped;
      return;
    }
    ProfileParams p;
    const double k = static_cast<double>(cpr_) / 360.0;
    p.velocity = static_cast<uint32_t>(std::llround(std::max(1.0, opts_.profile_velocity_deg_s * k)));
    p.acceleration = static_cast<uint32_t>(std::llround(std::max(1.0, opts_.profile_acceleration_deg_s2 * k)));
    p.deceleration = static_cast<uint32_t>(std::llround(std::max(1.0, opts_.profile_deceleration_deg_s2 * k)));
    p.window = static_cast<uint32_t>(std::max<long long>(1, std::llround(opts_.position_window_deg * k)));
    p.window_time_ms = static_cast<uint16_t>(opts_.window_time_ms);
    master_.ConfigureProfilePosition(p);
    RunMasterOp("configuring profile position mode", SdoBudget(8));
    may_be_enabled_ = true;
    master_.Enable();
    RunMasterOp("enabling the drive", 8 * nanoseconds(opts_.state_timeout) + SdoBudget(4));
    state_ = TurntableState::kReady;
    spdlog::info("node {}: enabled, position {:.4f} deg", node_, PositionDeg());
  });
}

void Turntable::Home() {
  CheckStopRequest();
  RequireReady("home");
  WaitSettled();
  Guard("homing", [&] {
    state_ = TurntableState::kHoming;
    master_.Home(static_cast<int8_t>(opts_.homing_method), static_cast<int8_t>(opts_.homing_fallback_method),
                 opts_.homing_timeout);
    RunMasterOp("homing", nanoseconds(opts_.homing_timeout) + SdoBudget(10));
    homed_ = true;
    target_ = master_.target();
    state_ = TurntableState::kReady;
    spdlog::info("node {}: homed (method {}), position {} counts", node_, master_.homing_method_used(),
                 master_.status().position);
  });
}

void Turntable::MoveToDeg(double deg) {
  const int32_t target = TargetCounts(deg);  // InputError before anything moves
  CheckStopRequest();
  RequireReady("move");
  if (state_ == TurntableState::kMoving) WaitSettled();
  Guard(fmt::format("move to {} deg", deg), [&] {
    const auto window = static_cast<uint32_t>(
        std::max<long long>(1, std::llround(opts_.position_window_deg * static_cast<double>(cpr_) / 360.0)));
    target_ = target;
    master_.Move(target, window, opts_.settle_timeout);
    state_ = TurntableState::kMoving;
    RunUntil([&] { return master_.setpoint_acknowledged() || !master_.busy(); },
             MasterOptions(opts_).setpoint_ack_timeout * 3 + SdoBudget(6), "the set-point handshake");
    if (master_.op_state() == Cia402Master::OpState::kFailed) std::rethrow_exception(master_.op_error());
    if (!master_.busy()) state_ = TurntableState::kReady;
  });
}

void Turntable::WaitSettled() { WaitSettled(opts_.settle_timeout + milliseconds(500)); }

void Turntable::WaitSettled(nanoseconds timeout) {
  if (state_ != TurntableState::kMoving) {
    CheckStopRequest();
    return;
  }
  Guard("waiting for the move to settle", [&] {
    const nanoseconds deadline = clock_.Now() + timeout;
    for (;;) {
      Pump();
      CheckHealth();
      if (!master_.busy()) break;
      CheckStopRequest();
      if (clock_.Now() >= deadline)
        throw MotionTimeoutError(
            fmt::format("node {}: target {} counts not reached within {} ms: position actual {} counts, statusword {}",
                        node_, target_.value_or(0), Ms(timeout), master_.status().position,
                        DescribeStatusword(master_.status().statusword)),
            "the table stalled or is obstructed; check it, or raise the settle timeout");
      Idle();
    }
    if (master_.op_state() == Cia402Master::OpState::kFailed) std::rethrow_exception(master_.op_error());
    state_ = TurntableState::kReady;
  });
}

void Turntable::MoveToDegAndWait(double deg) {
  MoveToDeg(deg);
  WaitSettled();
}

void Turntable::Refresh() {
  CheckStopRequest();
  if (state_ == TurntableState::kMoving || state_ == TurntableState::kConnecting ||
      state_ == TurntableState::kHoming || !master_.transport_ready())
    return;
  if (master_.busy()) return;
  Guard("reading the drive's status", [&] {
    master_.ReadStatus();
    RunMasterOp("reading the statusword and position", SdoBudget(2));
  });
}

void Turntable::Stop() noexcept {
  if (stopping_) return;
  stopping_ = true;
  try {
    if (hb_.heard() == 0 && !master_.status().valid) {
      // The drive never answered: nothing can be stopped over the bus (and waiting for its
      // answers would only delay the error report).
      spdlog::warn("node {}: the drive never answered; no stop command sent", node_);
      throw std::runtime_error("no answer from the drive");
    }
    spdlog::info("node {}: stopping the motor (quick stop, then disable voltage)", node_);
    master_.Halt();
    RunUntil([&] { return !master_.busy(); }, opts_.stop_timeout, "stopping the motor", false, false);
    if (master_.op_state() == Cia402Master::OpState::kFailed) {
      try {
        std::rethrow_exception(master_.op_error());
      } catch (const std::exception& e) {
        spdlog::error("{}", e.what());
      }
    }
  } catch (const std::runtime_error& e) {
    if (hb_.heard() != 0 || master_.status().valid)
      spdlog::error("node {}: stopping the motor: {} — the drive did not confirm the stop; cut its power if the "
                    "table still moves",
                    node_, e.what());
  } catch (const std::exception& e) {
    spdlog::error("node {}: stopping the motor: {} — the drive did not confirm the stop; cut its power if the table "
                  "still moves",
                  node_, e.what());
  } catch (...) {
    spdlog::error("node {}: stopping the motor failed", node_);
  }
  may_be_enabled_ = false;
  expect_operational_ = false;
  if (state_ != TurntableState::kFault) state_ = TurntableState::kStopped;
  stopping_ = false;
}

// ---- signals ----

namespace {

std::mutex g_sig_mu;
int g_installs = 0;
struct sigaction g_old_int, g_old_term;

extern "C" void NgarigStopSignalHandler(int sig) { g_signal.store(sig); }

}  // namespace

StopOnSignal::StopOnSignal(Turntable& t) : t_(t) {
  std::lock_guard lk(g_sig_mu);
  if (g_installs++ == 0) {
    struct sigaction sa {};
    sa.sa_handler = NgarigStopSignalHandler;
    sigemptyset(&sa.sa_mask);
    sa.sa_flags = SA_RESETHAND;  // a second signal gets the default action (kills the process)
    if (sigaction(SIGINT, &sa, &g_old_int) != 0 || sigaction(SIGTERM, &sa, &g_old_term) != 0)
      throw HardwareError("turntable: cannot install the SIGINT/SIGTERM handler", "", errno);
  }
  t_.set_watch_signals(true);
}

StopOnSignal::~StopOnSignal() {
  t_.set_watch_signals(false);
  std::lock_guard lk(g_sig_mu);
  if (--g_installs == 0) {
    sigaction(SIGINT, &g_old_int, nullptr);
    sigaction(SIGTERM, &g_old_term, nullptr);
  }
}

int StopOnSignal::Received() noexcept { return g_signal.load(); }
void StopOnSignal::Reset() noexcept { g_signal.store(0); }

std::unique_ptr<StopOnSignal> InstallStopOnSignal(Turntable& t) { return std::make_unique<StopOnSignal>(t); }

}  // namespace ngarig::fw
