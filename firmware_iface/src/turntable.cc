#include "ngarig/firmware_iface/turntable.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <cerrno>
#include <algorithm>
#include <cmath>
#include <csignal>
#include <limits>
#include <mutex>
#include <thread>

#include "ngarig/firmware_iface/canopen_error.h"
#include "ngarig/firmware_iface/error.h"
#include "ngarig/util/units.h"

namespace ngarig::fw {

using std::chrono::milliseconds;
using std::chrono::nanoseconds;

namespace {


// The signal flag (lock-free atomic int: async-signal-safe).
std::atomic<int> g_signal{0};
static_assert(std::atomic<int>::is_always_lock_free);

constexpr size_t kMaxFramesPerPump = 512;

// The abort of a failed transfer (nullptr when it was something else: a timeout, a bus error).
const SdoAbortError* AbortOf(const SdoResult& r, std::exception_ptr& keep) {
  keep = r.error;
  try {
    std::rethrow_exception(r.error);
  } catch (const SdoAbortError& e) {
    return &e;
  } catch (...) {
  }
  return nullptr;
}
bool IsAbort(const SdoResult& r) {
  std::exception_ptr keep;
  return !r.ok() && AbortOf(r, keep) != nullptr;
}
// A failure that is not an abort (timeout, bus error) propagates.
void ThrowUnlessAbort(const SdoResult& r) {
  if (r.ok()) return;
  std::exception_ptr keep;
  if (!AbortOf(r, keep)) std::rethrow_exception(r.error);
}
std::string AbortText(const SdoResult& r) {
  std::exception_ptr keep;
  const SdoAbortError* a = AbortOf(r, keep);
  return a ? fmt::format("0x{:08X} {}", a->code(), a->text()) : std::string("error");
}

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
  if (!(heartbeat_consumer_factor >= 1.1 && heartbeat_consumer_factor <= 20))
    fail("heartbeat_consumer_factor", "in [1.1, 20]", fmt::format("{}", heartbeat_consumer_factor));
  ms_in(heartbeat_consumer_margin, milliseconds(0), milliseconds(10000), "heartbeat_consumer_margin");
  if (heartbeat_period * heartbeat_consumer_factor + heartbeat_consumer_margin > std::chrono::seconds(65))
    fail("heartbeat_period x heartbeat_consumer_factor + heartbeat_consumer_margin", "at most 65 s", "more");
  if (sdo_retries < 0 || sdo_retries > 10) fail("sdo_retries", "in 0..10", std::to_string(sdo_retries));
  if (master_node_id < 1 || master_node_id > 127) fail("master_node_id", "in 1..127", std::to_string(master_node_id));
  if (master_node_id == node_id) fail("master_node_id", "different from node_id", std::to_string(master_node_id));
  ms_in(master_heartbeat_period, milliseconds(0), milliseconds(65535), "master_heartbeat_period");
  if (!(drive_consumer_factor >= 1.1 && drive_consumer_factor <= 10))
    fail("drive_consumer_factor", "in [1.1, 10]", fmt::format("{}", drive_consumer_factor));
  if (master_heartbeat_period * drive_consumer_factor > milliseconds(65535))
    fail("master_heartbeat_period x drive_consumer_factor", "at most 65535 ms (0x1016 holds 16-bit ms)",
         fmt::format("{} ms", static_cast<double>(master_heartbeat_period.count()) * drive_consumer_factor));
  if (abort_connection_option < 0 || abort_connection_option > 3)
    fail("abort_connection_option", "0 (no action), 1 (fault), 2 (disable voltage) or 3 (quick stop)",
         std::to_string(abort_connection_option));
  ms_in(boot_timeout, milliseconds(1), std::chrono::minutes(10), "boot_timeout");
  ms_in(state_timeout, milliseconds(1), std::chrono::seconds(60), "state_timeout");
  ms_in(stop_timeout, milliseconds(1), std::chrono::seconds(60), "stop_timeout");
  ms_in(sdo_poll_period, milliseconds(0), milliseconds(1000), "sdo_poll_period");
  ms_in(pdo_resend_period, milliseconds(0), milliseconds(10000), "pdo_resend_period");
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

nanoseconds HeartbeatConsumerTime(const TurntableOptions& o) {
  return std::chrono::duration_cast<nanoseconds>(o.heartbeat_period * o.heartbeat_consumer_factor) +
         nanoseconds(o.heartbeat_consumer_margin);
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
  if (passive)
    out += "drive status (passive: SDO reads only; nothing was written, no NMT command sent)\n";
  else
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
  if (!passive) {
    out += fmt::format("transport: {}\n", pdo_mode ? "PDO (RPDO1 controlword+target, TPDO1 statusword+position)"
                                                   : "SDO-only" + (fallback_reason.empty() ? std::string()
                                                                                           : " (" + fallback_reason + ")"));
    out += fmt::format("homed: {}{}\n", homed ? "yes" : "no", homed ? fmt::format(" (method {})", homing_method) : "");
  }
  if (device_type) out += fmt::format("device type (0x1000): 0x{:08X}\n", *device_type);
  if (last_emcy) out += fmt::format("last EMCY ({} in all): {}\n", emcy_count, last_emcy->Describe());
  if (!pdo_mapping.empty()) out += fmt::format("PDO mapping: {}\n", pdo_mapping);
  if (!supervision.empty()) out += fmt::format("supervision of ngarig: {}\n", supervision);
  for (const auto& w : warnings) out += fmt::format("warning: {}\n", w);
  for (const auto& [k, v] : objects) out += fmt::format("  {}: {}\n", k, v);
  if (!last_error.empty()) out += fmt::format("last error: {}\n", last_error);
  if (!last_stop.empty()) out += fmt::format("last stop: {}\n", last_stop);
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
  m.setpoint_ack_timeout = std::max<nanoseconds>(milliseconds(500), (2 + o.sdo_retries) * o.sdo_timeout);
  m.poll_period = o.sdo_poll_period;
  m.pdo_resend_interval = o.pdo_resend_period;
  m.use_pdo = o.use_pdo;
  m.max_fault_resets = o.max_fault_resets;
  m.use_drive_mapping = o.use_drive_pdo_mapping;
  m.halt_timeout = o.stop_timeout;
  m.quick_stop_timeout = std::min(o.state_timeout, o.stop_timeout);
  return m;
}
HeartbeatOptions HbOptions(const TurntableOptions& o) {
  HeartbeatOptions h;
  h.first_timeout = o.boot_timeout;
  h.consumer_time = HeartbeatConsumerTime(o);
  return h;
}
SdoOptions MakeSdoOptions(const TurntableOptions& o) {
  SdoOptions s;
  s.timeout = o.sdo_timeout;
  s.retries = o.sdo_retries;
  return s;
}
nanoseconds ProducerPeriod(const TurntableOptions& o) {
  return o.master_heartbeat_period.count() > 0 ? nanoseconds(o.master_heartbeat_period) : nanoseconds(milliseconds(100));
}
}  // namespace

Turntable::Turntable(CanBus& bus, const Clock& clock, TurntableOptions opts, std::function<void()> idle,
                     std::optional<nanoseconds> held_up_after)
    : bus_(bus),
      clock_(clock),
      opts_(Checked(opts)),
      idle_(std::move(idle)),
      time_(clock, held_up_after.value_or(idle_ ? nanoseconds{0} : nanoseconds(kRealTimeHeldUpAfter))),
      node_(static_cast<uint8_t>(opts_.node_id)),
      cpr_(opts_.CountsPerRev()),
      nmt_([this](const CanFrame& f) { Send(f); }),
      hb_(node_, HbOptions(opts_)),
      emcy_(node_),
      sdo_(node_, [this](const CanFrame& f) { Send(f); }, MakeSdoOptions(opts_)),
      master_(node_, sdo_, [this](const CanFrame& f) { Send(f); }, MasterOptions(opts_), &emcy_),
      producer_(static_cast<uint8_t>(opts_.master_node_id), ProducerPeriod(opts_), [this](const CanFrame& f) { Send(f); }) {
  bus_.SetErrorMask(bus_.error_mask() | CanErrorMask::kDefault);
}

Turntable::~Turntable() {
  Disconnect();
  {
    std::lock_guard lk(producer_mu_);
    hb_thread_stop_ = true;
  }
  hb_cv_.notify_all();
  if (hb_thread_.joinable()) hb_thread_.join();
}

void Turntable::Send(const CanFrame& f) {
  std::lock_guard lk(send_mu_);
  bus_.Send(f);
}

// ---- ngarig's heartbeat ----

void Turntable::StartMasterHeartbeat() {
  if (opts_.master_heartbeat_period.count() == 0) return;
  {
    std::lock_guard lk(producer_mu_);
    producer_.Start();
    hb_kick_ = true;
    silenced_ = false;
    if (!idle_ && !hb_thread_.joinable()) {
      hb_thread_stop_ = false;
      hb_thread_ = std::thread([this] { HeartbeatThread(); });
    }
  }
  hb_cv_.notify_all();
}

void Turntable::Service() {
  if (!idle_) return;
  std::lock_guard lk(producer_mu_);
  producer_.Step(clock_.Now());
}

void Turntable::StopMasterHeartbeat() {
  std::lock_guard lk(producer_mu_);
  producer_.Stop();
}

// Real time, at the edge: the heartbeat must go on between the turntable's calls (while the scan
// captures, for instance), so in real time a thread produces it. It only steps the producer.
void Turntable::HeartbeatThread() {
  std::unique_lock lk(producer_mu_);
  while (!hb_thread_stop_) {
    producer_.Step(clock_.Now());
    nanoseconds wait = std::chrono::seconds(1);
    if (producer_.running())  // at least 100 us: a send that failed (bus-off) is retried, not spun on
      wait = std::clamp<nanoseconds>(producer_.next_due() - clock_.Now(), std::chrono::microseconds(100), wait);
    hb_cv_.wait_for(lk, wait, [this] { return hb_thread_stop_ || hb_kick_; });
    hb_kick_ = false;
  }
}

int32_t Turntable::TargetCounts(double deg) const {
  if (!std::isfinite(deg)) throw InputError(fmt::format("turntable: target angle {} deg is not finite", deg));
  const double c = std::round(deg * static_cast<double>(cpr_) / 360.0);
  if (c < std::numeric_limits<int32_t>::min() || c > std::numeric_limits<int32_t>::max())
    throw InputError(fmt::format("turntable: target {} deg is outside the drive's 32-bit position range", deg));
  return static_cast<int32_t>(c);
}

double Turntable::CountsToDeg(int64_t counts) const { return static_cast<double>(counts) * 360.0 / static_cast<double>(cpr_); }
double Turntable::PositionDeg() const { return CountsToDeg(PositionCounts()); }
int32_t Turntable::PositionCounts() const {
  return static_cast<int32_t>(static_cast<int64_t>(master_.status().position) - zero_counts_);
}

TurntableStatus Turntable::Status() const {
  TurntableStatus s;
  s.state = state_;
  s.node = node_;
  s.nmt = hb_.state();
  s.heartbeat_alive = hb_.status() == HeartbeatConsumer::Status::kAlive;
  s.drive_status_valid = master_.status().valid;
  s.statusword = master_.status().statusword;
  s.drive_state = master_.status().state();
  s.position_counts = PositionCounts();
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
  s.last_stop = last_halt().started || !no_stop_reason_.empty() ? StopOutcome() : std::string();
  s.pdo_mapping = master_.pdo_mode() ? master_.mapping_source() : std::string();
  s.supervision = supervision_;
  s.warnings = master_.warnings();
  if (!homed_how_.empty()) s.warnings.push_back(homed_how_);
  return s;
}

std::string Turntable::StopOutcome() const {
  if (!no_stop_reason_.empty()) return no_stop_reason_;
  const HaltReport& r = last_halt();
  if (!r.started) return {};
  std::string out = r.Summary();
  if (silenced_ && !r.MotorStopped() && supervised_consumer_)
    out += fmt::format("; ngarig's heartbeat has been stopped, so the drive's own supervision (consumer {} ms, 0x6007 = "
                       "{}) should stop the motor",
                       supervised_consumer_->count(), opts_.abort_connection_option);
  return out;
}

// ---- the loop ----

void Turntable::Dispatch(const CanFrame& f) {
  if (f.error) {
    if (f.id & CanErrorMask::kBusOff) bus_off_ = true;
    if (f.id & CanErrorMask::kRestarted) bus_off_ = false;
    spdlog::warn("CAN error frame on {}: class 0x{:03X}", bus_.Name(), f.id);
    return;
  }
  if (hb_.OnFrame(f)) {
    drive_answered_ = true;
    return;
  }
  if (emcy_.OnFrame(f)) return;
  if (sdo_.OnFrame(f)) {
    drive_answered_ = true;
    return;
  }
  if (master_.OnFrame(f)) drive_answered_ = true;
}

void Turntable::Pump() {
  size_t n = 0;
  if (held_) {
    Dispatch(*held_);
    held_.reset();
    ++n;
  }
  try {
    while (n < kMaxFramesPerPump) {
      auto f = bus_.Receive(nanoseconds{0});
      if (!f) break;
      Dispatch(*f);
      ++n;
    }
  } catch (const std::exception& e) {
    if (!stopping_) throw;  // the halt goes on: its sends are retried
    spdlog::debug("turntable: receive failed while stopping: {}", e.what());
  }
  const nanoseconds now = time_.Now();
  if (idle_) {  // simulated time: ngarig's heartbeat is produced by the loop (no thread)
    std::lock_guard lk(producer_mu_);
    producer_.Step(clock_.Now());
  }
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
  try {
    held_ = bus_.Receive(milliseconds(1));
  } catch (const std::exception&) {
    if (!stopping_) throw;
    std::this_thread::sleep_for(milliseconds(1));
  }
}

void Turntable::CheckStopRequest() {
  if (watch_signals_.load() && g_signal.load() != 0) stop_requested_.store(true);
  if (!stop_requested_.load()) return;
  const int sig = g_signal.load();
  const bool moving = may_be_enabled_;
  if (moving) Stop();
  throw InterruptedError(fmt::format("turntable: interrupted by {}; {}",
                                     sig == SIGINT    ? "SIGINT (Ctrl-C)"
                                     : sig == SIGTERM ? "SIGTERM"
                                                      : "a stop request",
                                     moving ? StopOutcome() : std::string("the drive was not enabled")));
}

void Turntable::CheckHealth() {
  if (bus_off_)
    throw CanOperationError(fmt::format("CAN interface {} is bus-off", bus_.Name()),
                            "check the bus wiring, termination (120 ohm at both ends) and bitrate; the interface "
                            "restarts when the bus recovers");
  if (auto e = master_.TakeBackgroundError()) std::rethrow_exception(e);
  if (hb_.timed_out()) {
    if (hb_.heard() == 0 && drive_answered_)
      throw HeartbeatTimeoutError(
          fmt::format("node {}: the drive answers SDO but sent no heartbeat within {} ms (its producer heartbeat "
                      "time 0x1017 is 0{})",
                      node_, util::WholeMs(opts_.boot_timeout), heartbeat_refused_ ? " and it refuses a new value" : ""),
          "ngarig supervises the drive by its heartbeat: set the drive's 0x1017 (heartbeat producer time) with its "
          "configuration tool, or let ngarig reset it (no --no-reset)");
    if (hb_.heard() == 0)
      throw HeartbeatTimeoutError(
          fmt::format("node {}: the drive did not announce itself: no boot-up message and no heartbeat within {} ms",
                      node_, util::WholeMs(opts_.boot_timeout)),
          "check that the drive is powered, its node id (--node) and bitrate, and the CAN wiring and termination");
    throw HeartbeatTimeoutError(
        fmt::format("node {}: heartbeat lost: none for more than {} ms (producer period {} ms; last NMT state {})",
                    node_, util::WholeMs(hb_.options().consumer_time), opts_.heartbeat_period.count(),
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
  const nanoseconds deadline = time_.Now() + timeout;
  for (;;) {
    Pump();
    if (health) CheckHealth();
    if (done()) return;
    if (stoppable) CheckStopRequest();
    if (time_.Now() >= deadline)
      throw CanTimeoutError(fmt::format("node {}: {} did not finish within {} ms", node_, what, util::WholeMs(timeout)),
                            "the drive does not answer as expected; check it and the bus, then reconnect");
    Idle();
  }
}

void Turntable::RunMasterOp(const std::string& what, nanoseconds timeout) {
  RunUntil([&] { return !master_.busy(); }, timeout, what);
  if (master_.op_state() == Cia402Master::OpState::kFailed) std::rethrow_exception(master_.op_error());
}

nanoseconds Turntable::SdoBudget(int requests) const {
  return requests * (1 + opts_.sdo_retries) * nanoseconds(opts_.sdo_timeout) + opts_.state_timeout +
         std::chrono::seconds(1);
}

template <class F>
void Turntable::Guard(const std::string& what, F f) {
  try {
    f();
  } catch (const InterruptedError& e) {
    last_error_ = e.what();
    if (state_ != TurntableState::kFault) state_ = TurntableState::kStopped;
    throw;
  } catch (std::exception& e) {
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
    if (auto* hw = dynamic_cast<HardwareError*>(&e)) hw->set_stop_outcome(StopOutcome());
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
    // Steps 1-3 again when a boot-up arrives while configuring: one that was still on its way from before
    // the reset (a bus or an adapter with latency: the boot-up of the drive's power-on lands after the
    // reset and is taken for its answer, the reset's own boot-up comes during the configuration), or a
    // drive that reset once more. Nothing is enabled yet, so configuring again is safe; a third boot-up
    // in a row is a drive that keeps rebooting (NodeRebootError).
    constexpr int kConfigureAttempts = 3;
    for (int attempt = 1;; ++attempt) {
      try {
        state_ = TurntableState::kConnecting;
        last_error_.clear();
        homed_ = false;
        target_.reset();
        watch_boot_ups_ = false;
        expect_operational_ = false;
        bus_off_ = false;
        drive_answered_ = false;
        heartbeat_refused_ = false;
        no_stop_reason_.clear();
        zero_counts_ = 0;
        homed_how_.clear();
        modes_read_ = false;
        supported_modes_.reset();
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
                            node_, util::WholeMs(opts_.boot_timeout), hb_.heard()),
                "the drive does not reset on NMT reset communication; connect without the reset "
                "(reset_communication_on_connect = false, --no-reset)");
          }
        } else {
          // A heartbeat, or an SDO answer: a drive whose heartbeat is off (0x1017 = 0, a common factory
          // default) never sends one, but answers SDO; its heartbeat is set below.
          auto probe = std::make_shared<std::optional<SdoResult>>();
          auto ask = [this, probe] {
            probe->reset();
            sdo_.Upload(0x1017, 0, [probe](const SdoResult& r) { *probe = r; });
          };
          ask();
          RunUntil(
              [&] {
                if (hb_.heard() > 0) return true;
                if (probe->has_value() && !(*probe)->ok()) ask();  // no answer yet: ask again
                return probe->has_value() && (*probe)->ok();
              },
              nanoseconds(opts_.boot_timeout) + milliseconds(100), "waiting for a heartbeat or an SDO answer");
          sdo_.CancelAll();
          if (hb_.heard() == 0)
            spdlog::warn("node {}: no heartbeat, but the drive answers SDO (producer heartbeat time 0x1017 = {} ms); "
                         "setting it to {} ms",
                         node_, SdoValueU32((**probe).data).value_or(0), opts_.heartbeat_period.count());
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
                            heartbeat_refused_ = true;
                            spdlog::warn("node {}: the drive refuses heartbeat producer time {} ms ({}); relying on its "
                                         "own heartbeat",
                                         node_, opts_.heartbeat_period.count(), e.text());
                          }
                        });
          RunUntil([&] { return done; }, SdoBudget(1), "setting the heartbeat producer time (0x1017)");
        }
        // ngarig's own heartbeat, and the drive's supervision of it (0x1016, 0x6007).
        StartMasterHeartbeat();
        ConfigureSupervision();

        // 3. Pre-operational, PDO mapping, operational.
        nmt_.EnterPreOperational(node_);
        // From here on the drive holds configuration: a boot-up now is a reboot. (A boot-up that
        // was still on its way from before the reset lands before this point.)
        boot_ups_base_ = hb_.boot_ups();
        master_.ConfigurePdo();
        RunMasterOp("configuring the PDOs", SdoBudget(40));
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
                                          node_, util::WholeMs(opts_.boot_timeout),
                                          hb_.state() ? ToString(*hb_.state()) : std::string("nothing")),
                              "the drive refuses NMT start (an error in its error register, or it is not a CANopen "
                              "slave of this bus); check its display and EMCY messages");
        }
        expect_operational_ = true;
        break;
      } catch (const NodeRebootError& e) {
        if (attempt >= kConfigureAttempts) throw;
        spdlog::warn("node {}: a boot-up message arrived while configuring the drive (a delayed one, or the drive "
                     "reset again); configuring it again (attempt {} of {})",
                     node_, attempt + 1, kConfigureAttempts);
        (void)e;
        sdo_.CancelAll();
        watch_boot_ups_ = false;
      }
    }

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
    // Supported drive modes (0x6502, optional): bit 5 = homing mode.
    if (!modes_read_) {
      modes_read_ = true;
      const SdoResult r = SdoBlocking(false, 0x6502, 0, {}, "reading the supported drive modes (0x6502)");
      ThrowUnlessAbort(r);
      if (r.ok()) supported_modes_ = SdoValueU32(r.data);
    }
    auto current_is_zero = [&](const std::string& why) {
      master_.ReadStatus();  // the position now (PDO mode: a fresh SDO read too)
      RunMasterOp("reading the statusword and position", SdoBudget(2));
      zero_counts_ = master_.status().position;
      homed_ = true;
      homed_how_ = fmt::format("not homed: {}; the current position ({} counts) is zero", why, zero_counts_);
      target_ = 0;
      state_ = TurntableState::kReady;
      spdlog::warn("node {}: {}", node_, homed_how_);
    };
    if (supported_modes_ && !(*supported_modes_ & (1u << 5))) {
      current_is_zero(fmt::format("the drive supports no homing mode (0x6502 = 0x{:08X})", *supported_modes_));
      return;
    }
    state_ = TurntableState::kHoming;
    master_.Home(static_cast<int8_t>(opts_.homing_method), static_cast<int8_t>(opts_.homing_fallback_method),
                 opts_.homing_timeout);
    try {
      RunMasterOp("homing", nanoseconds(opts_.homing_timeout) + SdoBudget(10));
    } catch (const SdoAbortError& e) {
      // No 0x6502 to ask: a drive that refuses the homing mode itself has none.
      if (supported_modes_ || e.index() != cia402::kModesOfOperation || e.by_client()) throw;
      current_is_zero(fmt::format("the drive refuses homing mode (0x6060 = 6: {})", e.text()));
      return;
    }
    zero_counts_ = 0;
    homed_ = true;
    homed_how_.clear();
    target_ = master_.target();
    state_ = TurntableState::kReady;
    spdlog::info("node {}: homed (method {}), position {} counts", node_, master_.homing_method_used(),
                 master_.status().position);
  });
}

void Turntable::MoveToDeg(double deg) {
  const int32_t target = TargetCounts(deg);  // InputError before anything moves
  const int64_t drive_target = static_cast<int64_t>(target) + zero_counts_;
  if (drive_target < std::numeric_limits<int32_t>::min() || drive_target > std::numeric_limits<int32_t>::max())
    throw InputError(fmt::format("turntable: target {} deg is outside the drive's 32-bit position range", deg));
  CheckStopRequest();
  RequireReady("move");
  if (state_ == TurntableState::kMoving) WaitSettled();
  Guard(fmt::format("move to {} deg", deg), [&] {
    // Without the drive's position window (0x6067) "target reached" is its own: not checked here.
    const auto window = master_.drive_has_position_window()
                            ? static_cast<uint32_t>(std::max<long long>(
                                  1, std::llround(opts_.position_window_deg * static_cast<double>(cpr_) / 360.0)))
                            : std::numeric_limits<uint32_t>::max();
    target_ = target;
    master_.Move(static_cast<int32_t>(drive_target), window, opts_.settle_timeout);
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
    const nanoseconds deadline = time_.Now() + timeout;
    for (;;) {
      Pump();
      CheckHealth();
      if (!master_.busy()) break;
      CheckStopRequest();
      if (time_.Now() >= deadline)
        throw MotionTimeoutError(
            fmt::format("node {}: target {} counts not reached within {} ms: position actual {} counts, statusword {}",
                        node_, target_.value_or(0), util::WholeMs(timeout), PositionCounts(),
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

TurntableStatus Turntable::Inspect() {
  CheckStopRequest();
  TurntableStatus st;
  st.passive = true;
  st.node = node_;
  drive_answered_ = false;
  hb_.set_options(HbOptions(opts_));
  hb_.Arm();
  auto add = [&](const std::string& k, const std::string& v) { st.objects.emplace_back(k, v); };
  // A read that the drive aborts is reported ("not present"); a timeout ends the inspection.
  auto read = [&](uint16_t index, uint8_t sub, const std::string& name) -> std::optional<std::vector<uint8_t>> {
    auto res = std::make_shared<std::optional<SdoResult>>();
    sdo_.Upload(index, sub, [res](const SdoResult& r) { *res = r; });
    RunUntil([&] { return res->has_value(); }, SdoBudget(1), "reading " + name, false, true);
    const SdoResult& r = **res;
    if (r.ok()) return r.data;
    ThrowUnlessAbort(r);
    add(fmt::format("0x{:04X}:{:02X} {}", index, sub, name), "not present (" + AbortText(r) + ")");
    return std::nullopt;
  };
  auto u32 = [](const std::vector<uint8_t>& d) { return SdoValueU32(d).value_or(0); };
  try {
    if (auto d = read(0x1000, 0, "device type")) {
      st.device_type = SdoValueU32(*d, 4);
      add("0x1000 device type", fmt::format("0x{:08X}{}", u32(*d), (u32(*d) & 0xFFFF) == 402 ? " (CiA 402)" : ""));
    }
    if (auto d = read(0x1008, 0, "device name")) add("0x1008 device name", std::string(d->begin(), d->end()));
    std::optional<uint32_t> hb_ms;
    if (auto d = read(0x1017, 0, "producer heartbeat time")) {
      hb_ms = u32(*d);
      add("0x1017 producer heartbeat time", *hb_ms ? fmt::format("{} ms", *hb_ms) : std::string("0 (off)"));
    }
    if (auto d = read(0x6041, 0, "statusword")) {
      st.drive_status_valid = true;
      st.statusword = static_cast<uint16_t>(u32(*d));
      st.drive_state = DecodeStatusword(st.statusword);
    }
    if (auto d = read(0x6064, 0, "position actual")) {
      st.position_counts = static_cast<int32_t>(u32(*d));
      st.position_deg = CountsToDeg(st.position_counts);
    }
    if (auto d = read(0x6061, 0, "modes of operation display"))
      add("0x6061 mode of operation", std::to_string(static_cast<int8_t>(u32(*d))));
    if (auto d = read(0x6502, 0, "supported drive modes")) {
      const uint32_t m = u32(*d);
      add("0x6502 supported drive modes", fmt::format("0x{:08X} (profile position {}, homing {})", m,
                                                      (m & 1) ? "yes" : "no", (m & (1u << 5)) ? "yes" : "no"));
    }
    if (auto d = read(0x6007, 0, "abort connection option code"))
      add("0x6007 abort connection option code", std::to_string(static_cast<int16_t>(u32(*d))));
    if (auto d = read(0x1016, 0, "consumer heartbeat time")) {
      const uint32_t n = u32(*d);
      std::string entries;
      for (uint32_t k = 1; k <= std::min<uint32_t>(n, 16); ++k)
        if (auto e = read(0x1016, static_cast<uint8_t>(k), "consumer heartbeat time entry")) {
          const uint32_t v = u32(*e);
          entries += fmt::format("{}{}: node {} {} ms", entries.empty() ? "" : ", ", k, (v >> 16) & 0xFF, v & 0xFFFF);
        }
      add("0x1016 consumer heartbeat time", fmt::format("{} entr{}{}{}", n, n == 1 ? "y" : "ies",
                                                        entries.empty() ? "" : ": ", entries));
    }
    if (auto d = read(0x1029, 1, "error behaviour, communication error")) {
      const uint32_t v = u32(*d);
      add("0x1029:01 on a communication error", v == 0   ? "0 (pre-operational)"
                                                : v == 1 ? "1 (no state change)"
                                                : v == 2 ? "2 (stopped)"
                                                         : std::to_string(v));
    }
    for (bool rx : {true, false}) {
      PdoMappingReader r(sdo_, rx, 1);
      r.Start();
      RunUntil([&] { return r.done(); }, SdoBudget(12), "reading the PDO mapping", false, true);
      std::string text;
      if (!r.failed()) {
        text = r.layout().Describe();
      } else {
        try {
          std::rethrow_exception(r.error());
        } catch (const SdoAbortError& e) {
          text = std::string("cannot be read: ") + e.text();
        }
      }
      add(rx ? "RPDO1" : "TPDO1", text);
    }
    // The heartbeat says the NMT state (wait up to 1.5 periods for one, if the drive has one).
    auto heartbeat = [&] { return hb_.state() && *hb_.state() != NmtState::kBootUp; };
    if (!heartbeat() && hb_ms && *hb_ms > 0)
      try {
        RunUntil(heartbeat, milliseconds(std::min<int64_t>(*hb_ms * 3 / 2 + 20, 70000)), "waiting for a heartbeat",
                 false, true);
      } catch (const CanTimeoutError&) {
      }
  } catch (const InterruptedError&) {
    sdo_.CancelAll();
    throw;
  } catch (...) {
    sdo_.CancelAll();
    throw;  // a timeout: no answer; nothing was sent that needs undoing
  }
  st.nmt = hb_.state();
  st.heartbeat_alive = hb_.state() && *hb_.state() != NmtState::kBootUp;
  hb_.Disarm();
  st.state = state_;
  return st;
}

void Turntable::RunHalt() {
  // The master's halt ends itself (stop_timeout); this bound only guards against a clock that
  // does not move.
  const nanoseconds deadline = time_.Now() + nanoseconds(opts_.stop_timeout) + milliseconds(500);
  nanoseconds next_restart{0};
  bool said = false;
  while (master_.halting()) {
    try {
      Pump();
    } catch (const std::exception& e) {
      spdlog::debug("node {}: halt: {}", node_, e.what());
    }
    if (!master_.halting()) break;
    const nanoseconds now = time_.Now();
    if ((bus_off_ || bus_.BusOff()) && now >= next_restart) {
      next_restart = now + milliseconds(100);
      std::string why;
      if (bus_.TryRestart(&why)) {
        bus_off_ = false;
        spdlog::info("node {}: {} no longer bus-off; the stop goes on", node_, bus_.Name());
      } else if (!said) {
        said = true;
        spdlog::warn("node {}: {} is bus-off ({}); retrying the stop until it recovers, for up to {} ms", node_,
                     bus_.Name(), why, opts_.stop_timeout.count());
      }
    }
    if (now >= deadline) break;
    Idle();
  }
}

void Turntable::Stop() noexcept {
  if (stopping_) return;
  stopping_ = true;
  no_stop_reason_.clear();
  try {
    if (!drive_answered_ && !master_.status().valid) {
      // The drive never answered: nothing on the bus to stop (and waiting for its answers would
      // only delay the error report).
      no_stop_reason_ = fmt::format("no stop sent: no drive ever answered on node {}", node_);
      spdlog::warn("node {}: the drive never answered; no stop command sent", node_);
    } else {
      spdlog::info("node {}: stopping the motor (quick stop, then disable voltage)", node_);
      master_.Halt();
      RunHalt();
      const HaltReport& r = master_.halt_report();
      if (!r.MotorStopped() && supervised_consumer_ && opts_.master_heartbeat_period.count() > 0) {
        StopMasterHeartbeat();
        silenced_ = true;
        spdlog::error("node {}: {}; ngarig's heartbeat is stopped so that the drive's own supervision (consumer {} ms, "
                      "0x6007 = {}) stops the motor",
                      node_, r.Summary(), supervised_consumer_->count(), opts_.abort_connection_option);
      }
    }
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

// ---- supervision of ngarig by the drive ----

SdoResult Turntable::SdoBlocking(bool write, uint16_t index, uint8_t sub, std::vector<uint8_t> data,
                                 const std::string& what) {
  auto res = std::make_shared<std::optional<SdoResult>>();
  auto done = [res](const SdoResult& r) { *res = r; };
  if (write)
    sdo_.Download(index, sub, std::move(data), done);
  else
    sdo_.Upload(index, sub, done);
  RunUntil([&] { return res->has_value(); }, SdoBudget(1), what);
  return **res;
}


void Turntable::ConfigureSupervision() {
  supervised_consumer_.reset();
  if (opts_.master_heartbeat_period.count() == 0) {
    supervision_ = "none: ngarig produces no heartbeat (master_heartbeat_period_ms = 0)";
    return;
  }
  if (!opts_.drive_supervision) {
    supervision_ = "not configured (drive_supervision = false): the drive does not notice if ngarig dies";
    return;
  }
  const uint8_t master = static_cast<uint8_t>(opts_.master_node_id);
  const auto consumer_ms = static_cast<uint32_t>(std::clamp<long long>(
      std::llround(static_cast<double>(opts_.master_heartbeat_period.count()) * opts_.drive_consumer_factor), 1, 65535));
  const bool first = restore_.empty();  // keep the originals of the first connect (0x6007 survives a reset)

  const SdoResult n = SdoBlocking(false, 0x1016, 0, {}, "reading the drive's heartbeat consumer (0x1016:00)");
  ThrowUnlessAbort(n);
  if (!n.ok()) {
    supervision_ = "none: the drive has no heartbeat consumer (0x1016: " + AbortText(n) +
                   "); it does not notice if ngarig dies";
    spdlog::warn("node {}: {}", node_, supervision_);
    return;
  }
  const uint32_t entries = SdoValueU32(n.data).value_or(0);
  uint8_t slot = 0, free_slot = 0;
  uint32_t original = 0;
  for (uint32_t k = 1; k <= std::min<uint32_t>(entries, 127); ++k) {
    const SdoResult e = SdoBlocking(false, 0x1016, static_cast<uint8_t>(k), {}, "reading 0x1016 entries");
    ThrowUnlessAbort(e);
    if (!e.ok()) continue;
    const uint32_t v = SdoValueU32(e.data, 4).value_or(0);
    const uint32_t id = (v >> 16) & 0xFF, t = v & 0xFFFF;
    if (id == master) {  // left by an earlier ngarig (killed before it restored it): ours to reuse
      slot = static_cast<uint8_t>(k);
      original = 0;
      break;
    }
    if (free_slot == 0 && (id == 0 || id > 127 || t == 0)) {
      free_slot = static_cast<uint8_t>(k);
      original = v;
    }
  }
  if (slot == 0) slot = free_slot;
  if (slot == 0) {
    supervision_ = fmt::format("none: all {} entries of the drive's heartbeat consumer (0x1016) are in use", entries);
    spdlog::warn("node {}: {}", node_, supervision_);
    return;
  }
  const uint32_t value = (static_cast<uint32_t>(master) << 16) | consumer_ms;
  const SdoResult w = SdoBlocking(true, 0x1016, slot, SdoBytesU32(value), "configuring the drive's heartbeat consumer");
  ThrowUnlessAbort(w);
  if (!w.ok()) {
    supervision_ = fmt::format("none: the drive refuses 0x1016:{:02X} = 0x{:08X} ({})", slot, value, AbortText(w));
    spdlog::warn("node {}: {}", node_, supervision_);
    return;
  }
  if (first) restore_.push_back({0x1016, slot, SdoBytesU32(original), fmt::format("0x1016:{:02X}", slot)});
  supervised_consumer_ = milliseconds(consumer_ms);
  supervision_ = fmt::format("the drive's heartbeat consumer 0x1016:{:02X} watches ngarig's heartbeat (0x{:03X}, every "
                             "{} ms) with {} ms",
                             slot, cob::Heartbeat(master), opts_.master_heartbeat_period.count(), consumer_ms);

  const SdoResult a = SdoBlocking(false, 0x6007, 0, {}, "reading the abort connection option code (0x6007)");
  ThrowUnlessAbort(a);
  if (!a.ok()) {
    supervision_ += "; the drive has no abort connection option code (0x6007: " + AbortText(a) +
                    "): on losing ngarig it reacts as its maker chose";
    spdlog::warn("node {}: {}", node_, supervision_);
    return;
  }
  const SdoResult aw = SdoBlocking(true, 0x6007, 0, SdoBytesU16(static_cast<uint16_t>(opts_.abort_connection_option)),
                                   "setting the abort connection option code (0x6007)");
  ThrowUnlessAbort(aw);
  static constexpr const char* kAction[] = {"no action", "fault", "disable voltage", "quick stop"};
  if (!aw.ok()) {
    supervision_ += fmt::format("; the drive refuses 0x6007 = {} ({}), it keeps {}", opts_.abort_connection_option,
                                AbortText(aw), static_cast<int16_t>(SdoValueU32(a.data).value_or(0)));
    spdlog::warn("node {}: {}", node_, supervision_);
    return;
  }
  if (first) restore_.push_back({0x6007, 0, a.data, "0x6007"});
  supervision_ += fmt::format("; on a loss its abort connection option 0x6007 = {} ({})", opts_.abort_connection_option,
                              kAction[opts_.abort_connection_option]);
  spdlog::info("node {}: supervision: {}", node_, supervision_);
}

void Turntable::RestoreSupervision() {
  if (restore_.empty()) return;
  if (silenced_) {
    spdlog::warn("node {}: the drive's supervision objects are not restored: the stop was not confirmed, the drive's "
                 "own supervision is to stop it",
                 node_);
    return;
  }
  for (const Restore& r : restore_) {
    auto res = std::make_shared<std::optional<SdoResult>>();
    sdo_.Download(r.index, r.sub, r.value, [res](const SdoResult& x) { *res = x; });
    try {
      RunUntil([&] { return res->has_value(); }, SdoBudget(1), "restoring " + r.what, false, false);
    } catch (const std::exception& e) {
      sdo_.CancelAll();
      spdlog::warn("node {}: restoring {}: {}", node_, r.what, e.what());
      return;  // the drive does not answer: the rest would fail too
    }
    if (!(*res)->ok()) {
      spdlog::warn("node {}: restoring {} failed: {}", node_, r.what, AbortText(**res));
      if (!IsAbort(**res)) return;
    } else {
      spdlog::debug("node {}: {} restored", node_, r.what);
    }
  }
  restore_.clear();
  supervised_consumer_.reset();
}

void Turntable::Disconnect() noexcept {
  try {
    if (may_be_enabled_) Stop();
    if (drive_answered_) RestoreSupervision();
  } catch (const std::exception& e) {
    spdlog::warn("node {}: disconnect: {}", node_, e.what());
  } catch (...) {
  }
  if (!silenced_) StopMasterHeartbeat();
  // After an unconfirmed stop the heartbeat stays off (it is already) so the drive stops itself.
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
