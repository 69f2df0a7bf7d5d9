// fw::Turntable against the simulated CiA 402 drive (sim::SimDrive) on an in-process VirtualBus,
// with a ManualClock advanced 1 ms per idle: the contract suite (turntable_contract.h) plus the
// turntable's own checks (options, target rounding, signals). Deterministic and instant.
#include <gtest/gtest.h>
#include <spdlog/spdlog.h>

#include <csignal>
#include <cstdio>
#include <deque>
#include <map>
#include <random>

#include "ngarig/firmware_iface/turntable.h"
#include "ngarig/sim/sim_drive.h"
#include "ngarig/firmware_iface/virtual_bus.h"
#include "ngarig/test/support.h"
#include "ngarig/test/virtual_bus_checks.h"
#include "sim_faults_for.h"
#include "turntable_contract.h"

namespace ngarig::test {
namespace {

using namespace std::chrono_literals;

const PostTestCheck kNoLeakedBuses("virtual CAN buses", test::VirtualBusesStillOpen);

std::string UniqueChannel() {
  static int n = 0;
  return "turntable-sim-" + std::to_string(++n);
}

class SimRig final : public TurntableRig {
 public:
  explicit SimRig(sim::SimDriveOptions o, fw::VirtualBusFaults latency = {})
      : name_(UniqueChannel()),
        master_bus_(name_, BusOptions(latency)),
        drive_bus_(name_, BusOptions(latency)),
        sniffer_(name_),
        drive_(drive_bus_, clock_, std::move(o)) {
    sniffer_.SetErrorMask(0x1FFFFFFF);
    drive_.PowerOn();
    Drain();
  }
  fw::CanBus& bus() override { return master_bus_; }
  const fw::Clock& clock() override { return clock_; }
  std::function<void()> idle() override {
    return [this] { Tick(); };
  }
  void Advance(std::chrono::milliseconds d) override {
    for (int64_t i = 0; i < d.count(); ++i) Tick();
  }
  std::optional<double> TruePositionCounts() override { return drive_.PositionCounts(); }
  std::optional<bool> MotorHalted() override {
    const auto s = drive_.State();
    const bool powered = s == sim::Cia402State::kOperationEnabled || s == sim::Cia402State::kQuickStopActive ||
                         s == sim::Cia402State::kFaultReactionActive;
    return !powered && std::abs(drive_.VelocityCountsS()) < 1e-3;
  }
  std::vector<WireFrame> Wire() override {
    Drain();
    return wire_;
  }
  bool InjectBusOff(std::optional<std::chrono::milliseconds> d) override {
    master_bus_.SetChannelBusOff(true);
    release_at_ = d ? std::optional<std::chrono::nanoseconds>(clock_.Now() + *d) : std::nullopt;
    return true;
  }
  std::optional<uint16_t> DriveStatusword() override { return drive_.Statusword(); }
  std::optional<uint32_t> DriveHeartbeatLosses() override { return drive_.Snapshot().heartbeat_losses; }
  sim::SimDrive& drive() { return drive_; }
  fw::VirtualBus& drive_bus() { return drive_bus_; }
  fw::ManualClock& manual_clock() { return clock_; }

 private:
  fw::VirtualBusOptions BusOptions(const fw::VirtualBusFaults& f) {
    fw::VirtualBusOptions o;
    o.faults = f;
    o.clock = &clock_;  // the delays in the rig's simulated time
    return o;
  }
  void Drain() {
    while (auto f = sniffer_.Receive(std::chrono::nanoseconds(0))) wire_.push_back({clock_.Now(), *f});
  }
  void Tick() {
    Drain();  // what the master sent in this loop iteration, stamped before the clock moves on
    clock_.Advance(1ms);
    if (release_at_ && clock_.Now() >= *release_at_) {
      master_bus_.SetChannelBusOff(false);
      release_at_.reset();
    }
    drive_.Poll();
    Drain();
  }
  std::string name_;
  fw::ManualClock clock_;
  fw::VirtualBus master_bus_, drive_bus_, sniffer_;
  sim::SimDrive drive_;
  std::vector<WireFrame> wire_;
  std::optional<std::chrono::nanoseconds> release_at_;
};

sim::SimDriveOptions SimOptionsFor(DriveFault f, const std::string& profile = "default") {
  sim::SimDriveOptions o;  // node 1, 204800 counts per table turn (18 deg = 10240)
  o.faults = SimFaultsFor(f);
  o.profile = sim::ParseSimDriveProfile(profile);
  return o;
}

TurntableBackend SimBackend() {
  TurntableBackend b;
  b.name = "SimDriveOnVirtualBus";
  b.make = [](DriveFault f, const std::string& profile) -> std::unique_ptr<TurntableRig> {
    return std::make_unique<SimRig>(SimOptionsFor(f, profile));
  };
  b.options = fw::TurntableOptions{};
  b.simulated_time = true;
  return b;
}

INSTANTIATE_TEST_SUITE_P(Sim, TurntableContract, ::testing::Values(SimBackend()), TurntableBackendName);
INSTANTIATE_TEST_SUITE_P(Sim, TurntableFrozenMaster, ::testing::Values(SimBackend()), TurntableBackendName);

// ---- the turntable's own checks ----

TEST(TurntableOptions, DefaultsAreValidAndEveryFieldIsChecked) {
  fw::TurntableOptions o;
  EXPECT_NO_THROW(o.Check());
  EXPECT_EQ(o.CountsPerRev(), 204800);
  auto bad = [](auto mutate, const char* field) {
    fw::TurntableOptions x;
    mutate(x);
    try {
      x.Check();
      ADD_FAILURE() << field << " accepted";
    } catch (const fw::InputError& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  };
  bad([](auto& x) { x.node_id = 0; }, "node_id");
  bad([](auto& x) { x.node_id = 128; }, "node_id");
  bad([](auto& x) { x.gear_ratio = 0; }, "gear_ratio");
  bad([](auto& x) { x.gear_ratio = 49.9; }, "motor_counts_per_rev x gear_ratio");  // 204390.4 counts
  bad([](auto& x) { x.profile_velocity_deg_s = -1; }, "profile_velocity_deg_s");
  bad([](auto& x) { x.profile_acceleration_deg_s2 = 0; }, "profile_acceleration_deg_s2");
  bad([](auto& x) { x.position_window_deg = 0; }, "position_window_deg");
  bad([](auto& x) { x.window_time_ms = 70000; }, "window_time_ms");
  bad([](auto& x) { x.sdo_timeout = 0ms; }, "sdo_timeout");
  bad([](auto& x) { x.heartbeat_consumer_factor = 1.0; }, "heartbeat_consumer_factor");
  bad([](auto& x) { x.homing_method = 0; }, "homing_method");
  bad([](auto& x) { x.max_fault_resets = 11; }, "max_fault_resets");
}

// Targets come from the absolute angle: with 12288 counts per turn (18 deg = 614.4 counts),
// step k is round(614.4 k), and step 20 is exactly one turn — not 20 x 614 = 12280.
TEST(Turntable, TargetCountsNeverAccumulateRounding) {
  fw::VirtualBus bus(UniqueChannel());
  fw::ManualClock clock;
  fw::TurntableOptions o;
  o.motor_counts_per_rev = 4096;
  o.gear_ratio = 3;
  fw::Turntable tt(bus, clock, o, [&] { clock.Advance(1ms); });
  int64_t prev = 0;
  for (int k = 1; k <= 20; ++k) {
    const int32_t c = tt.TargetCounts(18.0 * k);
    EXPECT_EQ(c, std::llround(614.4 * k)) << k;
    EXPECT_TRUE(c - prev == 614 || c - prev == 615) << k;
    prev = c;
  }
  EXPECT_EQ(tt.TargetCounts(360), 12288);
  EXPECT_EQ(tt.TargetCounts(-18), -614);
  EXPECT_EQ(tt.TargetCounts(720), 2 * 12288);
  EXPECT_DOUBLE_EQ(tt.CountsToDeg(12288), 360.0);
  EXPECT_THROW(tt.TargetCounts(1e9), fw::InputError);
  EXPECT_THROW(tt.TargetCounts(std::nan("")), fw::InputError);
  EXPECT_THROW(tt.MoveToDeg(18), fw::DriveStateError) << "not connected";
}

// ngarig's process held up (SIGSTOP, a starved host) while one of the protocol's waits is open: the
// drive, simulated in the same process, is held up with it, so its answer is not there yet when the
// turntable's loop runs again. That gap is not the drive's silence: with the turntable's protocol
// time (held_up_after 100 ms, its real-time default) a 1.5 s hold-up at any point of a connect and
// two moves changes nothing; without it (0, off) the same hold-up ends many of those calls with a
// timeout, which is what a starved CI machine saw of the real-time scans. Run twice: with the
// default heartbeat consumer time (350 ms, the wait that is always open, so it trips first) and with
// one of 5 s, so that the SDO, set-point and state waits are what the hold-up lands in.
TEST(Turntable, TimeTheLoopWasHeldUpIsNotTheDrivesSilence) {
  sim::SimDriveOptions drive;
  drive.held_up_after = 20ms;  // the simulated drive's own consumers credit the hold-up too
  const spdlog::level::level_enum level = spdlog::get_level();
  spdlog::set_level(spdlog::level::off);  // 700 connects and halts
  struct Restore {
    spdlog::level::level_enum level;
    ~Restore() { spdlog::set_level(level); }
  } restore{level};
  for (const bool long_heartbeat : {false, true}) {
    SCOPED_TRACE(long_heartbeat ? "heartbeat consumer 5 s" : "default heartbeat consumer");
    fw::TurntableOptions opts;
    if (long_heartbeat) opts.heartbeat_consumer_margin = 5000ms;
    struct Run {
      std::string error;   // empty: every call succeeded and the table is at the target
      int64_t ticks = 0;      // idles so far (the halt at destruction counts on)
      int64_t connected = 0;  // idles when Connect() returned
      int64_t moved = 0;      // idles when the second move had settled
      uint32_t held_ups = 0;
    };
    auto run = [&](int64_t jump_at, std::chrono::nanoseconds held_up_after) {
      Run r;
      SimRig rig(drive);
      auto idle = [&] {
        if (++r.ticks == jump_at)
          rig.manual_clock().Advance(1500ms);  // both sides held up: the drive is not polled
        else
          rig.Advance(1ms);
      };
      fw::Turntable tt(rig.bus(), rig.clock(), opts, idle, held_up_after);
      try {
        tt.Connect();
        r.connected = r.ticks;
        tt.MoveToDegAndWait(18);
        tt.MoveToDegAndWait(36);
        r.moved = r.ticks;
        if (std::abs(tt.PositionDeg() - 36) > opts.position_window_deg)  // "target reached": within the window
          r.error = "ended off target: " + std::to_string(tt.PositionDeg()) + " deg";
      } catch (const std::exception& e) {
        r.error = e.what();
      }
      r.held_ups = tt.held_ups();
      return r;
    };
    const Run reference = run(-1, 100ms);
    ASSERT_EQ(reference.error, "");
    const int64_t total = reference.moved, connected = reference.connected;
    ASSERT_GT(total, 100);
    int positions = 0;
    std::map<std::string, int> failed_without;  // by the error's first words
    // Every idle of the connect (its SDO and state waits follow each other closely), then 60 points
    // through the two moves.
    for (int64_t at = 1; at < total; at += at < connected ? 1 : std::max<int64_t>(1, total / 60)) {
      ++positions;
      const Run with = run(at, 100ms);
      EXPECT_EQ(with.error, "") << "held up at idle " << at << " of " << total;
      EXPECT_GE(with.held_ups, 1u) << at;
      const std::string e = run(at, 0ns).error;
      if (!e.empty()) ++failed_without[e.substr(0, e.find_first_of("0123456789", 8))];
    }
    int failed = 0;
    std::printf("%s: held up 1.5 s at %d points of %lld idles (connected after %lld); without the rule:\n",
                long_heartbeat ? "heartbeat consumer 5 s" : "default heartbeat consumer", positions,
                static_cast<long long>(total), static_cast<long long>(connected));
    for (const auto& [what, n] : failed_without) {
      std::printf("  %3d x %s...\n", n, what.c_str());
      failed += n;
    }
    EXPECT_GT(failed, 0) << "no hold-up hit an open wait: the test does not test the rule";
    if (long_heartbeat) {
      EXPECT_GE(failed_without.size(), 2u) << "the hold-ups hit only one kind of wait";
    }
  }
}

TEST(Turntable, SigintStopsTheMotorAndInterruptsTheCall) {
  SimRig rig(sim::SimDriveOptions{});
  fw::Turntable tt(rig.bus(), rig.clock(), fw::TurntableOptions{}, rig.idle());
  tt.Connect();
  tt.MoveToDeg(180);
  {
    auto guard = fw::InstallStopOnSignal(tt);
    fw::StopOnSignal::Reset();
    std::raise(SIGINT);  // the handler only sets a flag
    EXPECT_EQ(fw::StopOnSignal::Received(), SIGINT);
    try {
      tt.WaitSettled();
      FAIL() << "not interrupted";
    } catch (const fw::InterruptedError& e) {
      EXPECT_NE(std::string(e.what()).find("SIGINT"), std::string::npos) << e.what();
    }
  }
  fw::StopOnSignal::Reset();
  EXPECT_EQ(tt.state(), fw::TurntableState::kStopped);
  rig.Advance(100ms);
  EXPECT_TRUE(*rig.MotorHalted());
  EXPECT_LT(rig.drive().PositionCounts(), tt.TargetCounts(180));
  tt.ClearStopRequest();
  tt.Connect();
  EXPECT_EQ(tt.state(), fw::TurntableState::kReady);
}

TEST(Turntable, ConnectWithoutResetWaitsForTheHeartbeat) {
  SimRig rig(sim::SimDriveOptions{});
  rig.Advance(500ms);  // the drive booted long ago: only heartbeats now
  fw::TurntableOptions o;
  o.reset_communication_on_connect = false;
  fw::Turntable tt(rig.bus(), rig.clock(), o, rig.idle());
  tt.Connect();
  EXPECT_EQ(tt.state(), fw::TurntableState::kReady);
  tt.MoveToDegAndWait(36);
  EXPECT_NEAR(tt.PositionDeg(), 36, o.position_window_deg);
}

// A move's wall of protocol: the time from MoveToDeg to settled is the drive's own profile plus
// a few ms of handshake (in simulated time: the loop advances 1 ms per idle).
TEST(Turntable, ProtocolOverheadPerMoveIsSmallInSimulatedTime) {
  SimRig rig(sim::SimDriveOptions{});
  fw::Turntable tt(rig.bus(), rig.clock(), fw::TurntableOptions{}, rig.idle());
  tt.Connect();
  tt.Home();
  const auto t0 = rig.manual_clock().Now();
  tt.MoveToDeg(18);
  const auto t_ack = rig.manual_clock().Now();
  tt.WaitSettled();
  const auto t1 = rig.manual_clock().Now();
  EXPECT_LE(t_ack - t0, 5ms) << "set-point handshake";
  // Triangle profile of 18 deg at 180 deg/s^2: 2 sqrt(18/180) = 632 ms; plus window time 10 ms,
  // servo settling and the TPDO path.
  EXPECT_GE(t1 - t0, 632ms);
  EXPECT_LE(t1 - t0, 632ms + 150ms);
}

// ---- ngarig's consumer of the drive's heartbeat (issue #22 defect 2) ----

// What the master receives, with the drive's heartbeats delayed by a random 0..`jitter` (in the
// rig's clock) and every `drop_every`-th one lost (never two in a row).
class HeartbeatTamperBus final : public fw::CanBus {
 public:
  HeartbeatTamperBus(fw::CanBus& inner, const fw::Clock& clock, uint32_t heartbeat_id, std::chrono::milliseconds jitter,
                     int drop_every, uint64_t seed)
      : inner_(inner), clock_(clock), id_(heartbeat_id), jitter_(jitter), drop_every_(drop_every), rng_(seed) {}
  std::string Name() const override { return inner_.Name(); }
  void Send(const fw::CanFrame& f) override { inner_.Send(f); }
  bool BusOff() const override { return inner_.BusOff(); }
  int dropped = 0;

 protected:
  std::optional<fw::CanFrame> ReceiveRaw(std::chrono::nanoseconds timeout, bool* filtered) override {
    *filtered = true;
    if (!held_.empty() && held_.front().first <= clock_.Now()) {
      auto f = held_.front().second;
      held_.pop_front();
      return f;
    }
    auto f = inner_.Receive(timeout);
    if (!f || f->error || f->id != id_ || f->dlc < 1 || f->data[0] == 0x00) return f;  // boot-ups pass
    if (drop_every_ > 0 && ++count_ % drop_every_ == 0) {
      ++dropped;
      return std::nullopt;
    }
    const auto late = std::chrono::milliseconds(std::uniform_int_distribution<int>(0, static_cast<int>(jitter_.count()))(rng_));
    const auto due = std::max(clock_.Now() + late, held_.empty() ? std::chrono::nanoseconds{0} : held_.back().first);
    held_.emplace_back(due, *f);
    return std::nullopt;
  }

 private:
  fw::CanBus& inner_;
  const fw::Clock& clock_;
  uint32_t id_;
  std::chrono::milliseconds jitter_;
  int drop_every_;
  std::mt19937_64 rng_;
  int count_ = 0;
  std::deque<std::pair<std::chrono::nanoseconds, fw::CanFrame>> held_;
};

// Connect, home and the 20 moves of a scan through `bus`; the moves done before a hardware error (E).
template <class E = fw::HardwareError>
int SweepThrough(fw::CanBus& bus, SimRig& rig, const fw::TurntableOptions& o) {
  fw::Turntable tt(bus, rig.clock(), o, rig.idle());
  int done = 0;
  try {
    tt.Connect();
    tt.Home();
    for (int k = 1; k <= 20; ++k) {
      tt.MoveToDegAndWait(18.0 * k);
      ++done;
    }
    EXPECT_NEAR(tt.PositionDeg(), 360, o.position_window_deg);
  } catch (const E& e) {
    std::printf("stopped after %d moves: %s\n", done, e.what());
  }
  return done;
}

int SweepWithJitteredHeartbeats(const fw::TurntableOptions& o, int* dropped) {
  SimRig rig(sim::SimDriveOptions{});
  HeartbeatTamperBus bus(rig.bus(), rig.clock(), 0x701, 90ms, 4, 22);
  const int done = SweepThrough<fw::HeartbeatTimeoutError>(bus, rig, o);
  *dropped = bus.dropped;
  return done;
}

TEST(TurntableHeartbeat, JitterAndSingleLossesDoNotAbortAScan) {
  fw::TurntableOptions o;
  EXPECT_EQ(fw::HeartbeatConsumerTime(o), 350ms) << "3 periods + 50 ms by default";
  int dropped = 0;
  EXPECT_EQ(SweepWithJitteredHeartbeats(o, &dropped), 20) << "the scan motion was aborted";
  EXPECT_GE(dropped, 30) << "one heartbeat in four lost";
}

// The tamper is strong enough to matter: the old 1.5 periods with no margin abort the same scan.
TEST(TurntableHeartbeat, TheOldConsumerTimeAbortsTheSameScan) {
  fw::TurntableOptions o;
  o.heartbeat_consumer_factor = 1.5;
  o.heartbeat_consumer_margin = 0ms;
  int dropped = 0;
  EXPECT_LT(SweepWithJitteredHeartbeats(o, &dropped), 20);
}

// A drive whose heartbeat really stops is still noticed within the consumer time.
// ---- the drive's consumer of ngarig's heartbeat (issue #22's fault matrix) ----

// What the master sends, with every `drop_every`-th frame of one identifier lost (never two in a row).
class DropSentBus final : public fw::CanBus {
 public:
  DropSentBus(fw::CanBus& inner, uint32_t id, int drop_every) : inner_(inner), id_(id), drop_every_(drop_every) {}
  std::string Name() const override { return inner_.Name(); }
  void Send(const fw::CanFrame& f) override {
    if (!f.error && f.id == id_ && ++count_ % drop_every_ == 0) {
      ++dropped;
      return;
    }
    inner_.Send(f);
  }
  bool BusOff() const override { return inner_.BusOff(); }
  int dropped = 0;

 protected:
  std::optional<fw::CanFrame> ReceiveRaw(std::chrono::nanoseconds timeout, bool* filtered) override {
    *filtered = true;
    return inner_.Receive(timeout);
  }

 private:
  fw::CanBus& inner_;
  uint32_t id_;
  int drop_every_;
  int count_ = 0;
};

int SweepLosingMasterHeartbeats(const fw::TurntableOptions& o, int* dropped, uint32_t* drive_losses) {
  SimRig rig(sim::SimDriveOptions{});
  DropSentBus bus(rig.bus(), 0x700u + static_cast<uint32_t>(o.master_node_id), 5);
  const int done = SweepThrough(bus, rig, o);
  *dropped = bus.dropped;
  *drive_losses = *rig.DriveHeartbeatLosses();
  return done;
}

TEST(TurntableSupervision, SingleLostHeartbeatsOfNgarigDoNotTripTheDrive) {
  fw::TurntableOptions o;
  int dropped = 0;
  uint32_t losses = 0;
  EXPECT_EQ(SweepLosingMasterHeartbeats(o, &dropped, &losses), 20) << "the drive's supervision aborted the scan";
  EXPECT_EQ(losses, 0u);
  EXPECT_GE(dropped, 40) << "one heartbeat in five lost";
}

// The loss is strong enough to matter: the earlier 1.5 x 100 ms trips the drive on the same losses.
TEST(TurntableSupervision, TheOldDriveConsumerTripsOnTheSameLosses) {
  fw::TurntableOptions o;
  o.master_heartbeat_period = 100ms;
  o.drive_consumer_factor = 1.5;
  int dropped = 0;
  uint32_t losses = 0;
  EXPECT_LT(SweepLosingMasterHeartbeats(o, &dropped, &losses), 20);
  EXPECT_GE(losses, 1u);
}

// ---- lost RPDOs: the set-point handshake (issue #22's fault matrix) ----

int SweepLosingRpdos(const fw::TurntableOptions& o, int drop_every, int* dropped) {
  SimRig rig(sim::SimDriveOptions{});
  DropSentBus bus(rig.bus(), 0x201, drop_every);
  const int done = SweepThrough(bus, rig, o);
  *dropped = bus.dropped;
  return done;
}

// PDOs are unconfirmed: a lost set-point edge (or its release) is sent again, so the move goes on.
TEST(TurntablePdo, LostSetPointFramesAreSentAgainAndTheScanGoesOn) {
  for (const int every : {3, 4, 7}) {
    SCOPED_TRACE("every " + std::to_string(every) + "th RPDO1 lost");
    fw::TurntableOptions o;
    int dropped = 0;
    EXPECT_EQ(SweepLosingRpdos(o, every, &dropped), 20);
    EXPECT_GE(dropped, 5);
  }
}

// Without the resend the same losses fail the scan ("did not acknowledge the set-point").
TEST(TurntablePdo, WithoutTheResendTheSameLossesFailTheScan) {
  fw::TurntableOptions o;
  o.pdo_resend_period = 0ms;
  int dropped = 0;
  EXPECT_LT(SweepLosingRpdos(o, 4, &dropped), 20);
}

// ---- a bus with latency (a USB or Ethernet adapter, a loaded host) ----

// The boot-up of the drive's power-on is still on its way when ngarig resets it, is taken for the
// answer, and the reset's own boot-up lands during the configuration: connect configures again
// instead of failing ("the drive rebooted"), which it did at any latency of 1 ms or more.
TEST(Turntable, ConnectsAndScansOverABusWithLatency) {
  for (const auto delay : {1ms, 5ms, 20ms}) {
    SCOPED_TRACE(std::to_string(delay.count()) + " ms each way");
    fw::VirtualBusFaults f;
    f.delay = delay;
    f.jitter = delay / 2;
    SimRig rig(sim::SimDriveOptions{}, f);
    fw::Turntable tt(rig.bus(), rig.clock(), fw::TurntableOptions{}, rig.idle());
    ASSERT_NO_THROW(tt.Connect());
    EXPECT_EQ(tt.state(), fw::TurntableState::kReady);
    tt.Home();
    for (int k = 1; k <= 3; ++k) tt.MoveToDegAndWait(18.0 * k);
    EXPECT_NEAR(tt.PositionDeg(), 54, tt.options().position_window_deg);
  }
}

// A drive that keeps rebooting while it is configured is still an error, not an endless loop.
TEST(Turntable, ADriveThatKeepsRebootingWhileConfiguredIsAnError) {
  sim::SimDriveOptions so;
  SimRig rig(so);
  fw::Turntable tt(rig.bus(), rig.clock(), fw::TurntableOptions{}, [&rig] {
    rig.idle()();
    static int n = 0;
    if (++n % 40 == 0) {  // a boot-up every 40 ms, as a drive resetting itself would send
      const std::vector<uint8_t> boot = {0x00};
      rig.drive_bus().Send(fw::CanFrame::Make(0x701, boot));
    }
  });
  EXPECT_THROW(tt.Connect(), fw::NodeRebootError);
}

TEST(TurntableHeartbeat, ALostDriveIsNoticedWithinTheConsumerTime) {
  sim::SimDriveOptions so;
  so.faults.heartbeat_stops_at = 3000ms;
  SimRig rig(so);
  fw::Turntable tt(rig.bus(), rig.clock(), fw::TurntableOptions{}, rig.idle());
  tt.Connect();
  tt.Home();
  std::chrono::nanoseconds noticed{0};
  try {
    for (int k = 1; k <= 20; ++k) tt.MoveToDegAndWait(18.0 * k);
  } catch (const fw::HeartbeatTimeoutError& e) {
    noticed = rig.clock().Now();
    EXPECT_NE(std::string(e.what()).find("350 ms"), std::string::npos) << e.what();
  }
  ASSERT_GT(noticed.count(), 0);
  // Noticed when the halt began: the first quick stop on the wire after the drive's last heartbeat.
  std::chrono::nanoseconds last{0}, halt{0};
  const auto w = rig.Wire();
  for (const auto& x : w)
    if (x.f.id == 0x701 && x.t < noticed) last = x.t;
  for (const auto& x : w)
    if (x.t > last && halt.count() == 0 && WritesControlword(x.f, 1, 0x0002)) halt = x.t;
  ASSERT_GT(halt.count(), 0);
  EXPECT_GE(halt - last, 350ms);
  EXPECT_LE(halt - last, 350ms + 2ms) << "noticed " << (halt - last).count() / 1e6 << " ms after the last";
}

}  // namespace
}  // namespace ngarig::test
