#include "ngarig/firmware_iface/virtual_bus.h"

#include <sys/eventfd.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <map>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "ngarig/firmware_iface/error.h"
#include "ngarig/util/units.h"

namespace ngarig::fw {

using std::chrono::nanoseconds;

class VirtualChannel {
 public:
  explicit VirtualChannel(std::string name) : name_(std::move(name)) {}
  const std::string& name() const { return name_; }

  void Join(VirtualBus* p) {
    std::lock_guard lk(mu_);
    members_.push_back(p);
  }
  void Leave(VirtualBus* p) {
    std::lock_guard lk(mu_);
    members_.erase(std::remove(members_.begin(), members_.end(), p), members_.end());
  }
  // Lock order: the channel's mutex, then a member's.
  void Broadcast(const VirtualBus* sender, const fw::CanFrame& f) {
    std::lock_guard lk(mu_);
    for (VirtualBus* m : members_)
      if (m != sender) m->Deliver(f);
  }
  void SetBusOff(bool bus_off) {
    std::lock_guard lk(mu_);
    for (VirtualBus* m : members_) m->SetChannelBusOffFromChannel(bus_off);
  }

 private:
  std::string name_;
  std::mutex mu_;
  std::vector<VirtualBus*> members_;
};

namespace {

constexpr auto kMaxDelay = std::chrono::seconds(60);

struct Registry {
  std::mutex mu;
  std::map<std::string, std::weak_ptr<VirtualChannel>> channels;
};

Registry& registry() {
  static Registry r;
  return r;
}

const fw::Clock& DefaultClock() {
  static const fw::SteadyClock clock;
  return clock;
}

std::shared_ptr<VirtualChannel> Acquire(const std::string& name) {
  auto& r = registry();
  std::lock_guard lk(r.mu);
  auto& slot = r.channels[name];
  if (auto ch = slot.lock()) return ch;
  // The deleter removes the registry entry when the last participant leaves.
  std::shared_ptr<VirtualChannel> ch(new VirtualChannel(name), [](VirtualChannel* c) {
    auto& reg = registry();
    {
      std::lock_guard lk2(reg.mu);
      auto it = reg.channels.find(c->name());
      if (it != reg.channels.end() && it->second.expired()) reg.channels.erase(it);
    }
    delete c;
  });
  slot = ch;
  return ch;
}

nanoseconds SystemNow() {
  return std::chrono::duration_cast<nanoseconds>(std::chrono::system_clock::now().time_since_epoch());
}

fw::CanFrame ErrorFrame(uint32_t cls) {
  fw::CanFrame f;
  f.error = true;
  f.id = cls;
  f.dlc = 8;  // CAN_ERR_DLC
  f.timestamp = SystemNow();
  return f;
}

void CheckRate(double v, const char* name) {
  if (!(v >= 0.0 && v <= 1.0))
    throw fw::InputError(std::string("virtual bus faults: ") + name + " must be in 0..1, got " + std::to_string(v));
}

void CheckDelay(nanoseconds v, const char* name) {
  if (v < nanoseconds{0} || v > kMaxDelay)
    throw fw::InputError(std::string("virtual bus faults: ") + name + " must be in 0..60000 ms, got " +
                         std::to_string(static_cast<double>(v.count()) / 1e6) + " ms");
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// VirtualBusFaults

void VirtualBusFaults::Check() const {
  CheckRate(drop_rate, "drop_rate");
  CheckRate(reorder_rate, "reorder_rate");
  CheckRate(corrupt_rate, "corrupt_rate");
  CheckDelay(delay, "delay_ms");
  CheckDelay(jitter, "jitter_ms");
}

VirtualBusFaults VirtualBusFaults::FromJson(const std::string& text) {
  using nlohmann::json;
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {
    throw fw::InputError(std::string("virtual bus faults: invalid JSON: ") + e.what());
  }
  if (!j.is_object()) throw fw::InputError("virtual bus faults: expected a JSON object, got " + std::string(j.type_name()));
  static const char* const kKeys = "drop_rate, delay_ms, jitter_ms, reorder_rate, corrupt_rate, bus_off, seed";
  VirtualBusFaults f;
  auto number = [](const json& v, const std::string& key) {
    if (!v.is_number()) throw fw::InputError("virtual bus faults: " + key + " must be a number, got " + v.type_name());
    return v.get<double>();
  };
  auto millis = [&](const json& v, const std::string& key) {
    const double ms = number(v, key);
    if (!(ms >= 0.0 && ms <= 60000.0))
      throw fw::InputError("virtual bus faults: " + key + " must be in 0..60000 ms, got " + std::to_string(ms));
    return util::FromMs(ms);
  };
  for (const auto& [key, v] : j.items()) {
    if (key == "drop_rate") {
      f.drop_rate = number(v, key);
    } else if (key == "reorder_rate") {
      f.reorder_rate = number(v, key);
    } else if (key == "corrupt_rate") {
      f.corrupt_rate = number(v, key);
    } else if (key == "delay_ms") {
      f.delay = millis(v, key);
    } else if (key == "jitter_ms") {
      f.jitter = millis(v, key);
    } else if (key == "bus_off") {
      if (!v.is_boolean()) throw fw::InputError("virtual bus faults: bus_off must be true or false, got " + std::string(v.type_name()));
      f.bus_off = v.get<bool>();
    } else if (key == "seed") {
      if (v.is_number_unsigned()) {
        f.seed = v.get<uint64_t>();
      } else if (v.is_number_integer() && v.get<int64_t>() >= 0) {
        f.seed = static_cast<uint64_t>(v.get<int64_t>());
      } else {
        throw fw::InputError("virtual bus faults: seed must be a non-negative integer, got " + v.dump());
      }
    } else {
      throw fw::InputError("virtual bus faults: unknown key '" + key + "' (known: " + kKeys + ")");
    }
  }
  f.Check();
  return f;
}

std::string VirtualBusFaults::ToJson() const {
  nlohmann::json j = {
      {"drop_rate", drop_rate},
      {"delay_ms", static_cast<double>(delay.count()) / 1e6},
      {"jitter_ms", static_cast<double>(jitter.count()) / 1e6},
      {"reorder_rate", reorder_rate},
      {"corrupt_rate", corrupt_rate},
      {"bus_off", bus_off},
      {"seed", seed},
  };
  return j.dump();
}

void VirtualBusOptions::Check() const {
  if (queue_capacity < 1 || queue_capacity > (1u << 20))
    throw fw::InputError("virtual bus: queue_capacity must be in 1..1048576, got " + std::to_string(queue_capacity));
  faults.Check();
}

// ---------------------------------------------------------------------------------------------
// VirtualBus

VirtualBus::VirtualBus(const std::string& channel, VirtualBusOptions options)
    : channel_name_(channel),
      queue_capacity_(options.queue_capacity),
      clock_(options.clock != nullptr ? options.clock : &DefaultClock()),
      faults_(options.faults),
      rng_(options.faults.seed) {
  options.Check();
  if (channel.empty()) throw fw::InputError("virtual bus: empty channel name");
  event_fd_ = ::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
  if (event_fd_ < 0) spdlog::warn("virtual bus {}: eventfd failed ({}); PollFd() will be -1", channel, std::strerror(errno));
  {
    std::lock_guard lk(mu_);
    if (faults_.bus_off) BusOffChangedLocked(false);
  }
  channel_ = Acquire(channel);
  channel_->Join(this);
}

VirtualBus::~VirtualBus() { Close(); }

void VirtualBus::Close() {
  std::shared_ptr<VirtualChannel> ch;
  {
    std::lock_guard lk(mu_);
    if (closed_) return;
    closed_ = true;  // from here Send/Receive throw and Deliver ignores frames
    ch = std::move(channel_);
  }
  ch->Leave(this);  // after this no Broadcast reaches us
  {
    std::lock_guard lk(mu_);
    queue_.clear();
    held_.reset();
    if (event_fd_ >= 0) ::close(event_fd_);
    event_fd_ = -1;
  }
  cv_.notify_all();
  ch.reset();  // the channel (and its registry entry) goes with its last participant
}

bool VirtualBus::closed() const {
  std::lock_guard lk(mu_);
  return closed_;
}

std::string VirtualBus::Name() const { return "virtual:" + channel_name_; }

int VirtualBus::PollFd() const {
  std::lock_guard lk(mu_);
  return event_fd_;
}

void VirtualBus::Send(const fw::CanFrame& frame) {
  if (frame.dlc > 8) throw fw::InputError("virtual bus: DLC above 8");
  std::shared_ptr<VirtualChannel> ch;
  {
    std::lock_guard lk(mu_);
    if (closed_)
      throw fw::CanOperationError("virtual bus: Send on closed bus " + Name(), "create a new VirtualBus", EBADF);
    if (BusOffLocked())
      throw fw::CanOperationError("virtual bus: bus-off on " + Name() + " (injected fault): not sending",
                                  "clear the fault (SetFaults with bus_off=false, or SetChannelBusOff(false))",
                                  ENETDOWN);
    ch = channel_;
  }
  fw::CanFrame f = frame;
  f.timestamp = SystemNow();
  ch->Broadcast(this, f);
}

double VirtualBus::UniformLocked() { return static_cast<double>(rng_() >> 11) * 0x1.0p-53; }

void VirtualBus::Deliver(const fw::CanFrame& frame) {
  {
    std::lock_guard lk(mu_);
    if (closed_) return;
    if (BusOffLocked()) {  // a bus-off controller receives nothing
      ++stats_.dropped;
      return;
    }
    const nanoseconds now = clock_->Now();
    Pending p{frame, now};
    if (!frame.error) {
      if (faults_.drop_rate > 0 && UniformLocked() < faults_.drop_rate) {
        ++stats_.dropped;
        return;
      }
      if (faults_.corrupt_rate > 0 && !frame.rtr && frame.dlc > 0 && UniformLocked() < faults_.corrupt_rate) {
        const uint64_t bit = rng_() % (uint64_t{frame.dlc} * 8);
        p.frame.data[bit / 8] ^= static_cast<uint8_t>(1u << (bit % 8));
        ++stats_.corrupted;
      }
      if (faults_.delay.count() > 0 || faults_.jitter.count() > 0) {
        nanoseconds d = faults_.delay;
        if (faults_.jitter.count() > 0) d += nanoseconds(static_cast<int64_t>(rng_() % (static_cast<uint64_t>(faults_.jitter.count()) + 1)));
        p.due = now + d;
        p.frame.timestamp += d;
        ++stats_.delayed;
      }
    }
    p.due = std::max(p.due, last_due_);  // frames never overtake each other
    last_due_ = p.due;
    if (held_ && held_->frame.id == p.frame.id && held_->frame.extended == p.frame.extended) {
      // Two frames with one identifier keep their order, as on CAN (one sender's queue; arbitration only
      // reorders different identifiers): release the held one, then this one.
      Pending first = *held_;
      held_.reset();
      PushLocked(first);
      PushLocked(p);
    } else if (held_) {
      // Swap: the new frame goes first. Timestamps stay in queue order (a frame's timestamp is
      // when it became receivable).
      Pending first = p, second = *held_;
      held_.reset();
      first.frame.timestamp = std::min(p.frame.timestamp, second.frame.timestamp);
      second.frame.timestamp = std::max(p.frame.timestamp, second.frame.timestamp);
      second.due = first.due;
      PushLocked(first);
      PushLocked(second);
      ++stats_.reordered;
    } else if (!frame.error && faults_.reorder_rate > 0 && UniformLocked() < faults_.reorder_rate) {
      if (queue_.size() >= queue_capacity_) {
        ++overruns_;
        return;
      }
      held_ = p;
      UpdatePollFdLocked();
    } else {
      PushLocked(p);
    }
  }
  cv_.notify_all();
}

void VirtualBus::PushLocked(Pending p) {
  if (queue_.size() + (held_ ? 1 : 0) >= queue_capacity_) {
    ++overruns_;
    return;
  }
  queue_.push_back(std::move(p));
  UpdatePollFdLocked();
}

void VirtualBus::UpdatePollFdLocked() {
  const bool want = !queue_.empty() || held_.has_value();
  if (want == signalled_ || event_fd_ < 0) return;
  if (want) {
    const uint64_t one = 1;
    [[maybe_unused]] const ssize_t n = ::write(event_fd_, &one, sizeof one);
  } else {
    uint64_t v = 0;
    [[maybe_unused]] const ssize_t n = ::read(event_fd_, &v, sizeof v);
  }
  signalled_ = want;
}

void VirtualBus::BusOffChangedLocked(bool was_bus_off) {
  const bool now_bus_off = BusOffLocked();
  if (now_bus_off == was_bus_off) return;
  if (now_bus_off) {
    // What the controller would do: pending frames are lost, the host gets the error frame.
    stats_.dropped += queue_.size() + (held_ ? 1 : 0);
    queue_.clear();
    held_.reset();
    last_due_ = nanoseconds{0};
  }
  const nanoseconds now = clock_->Now();
  last_due_ = std::max(now, last_due_);
  PushLocked(Pending{ErrorFrame(now_bus_off ? fw::CanErrorMask::kBusOff : fw::CanErrorMask::kRestarted), last_due_});
}

void VirtualBus::SetFaults(const VirtualBusFaults& faults) {
  faults.Check();
  {
    std::lock_guard lk(mu_);
    const bool was = BusOffLocked();
    faults_ = faults;
    rng_.seed(faults.seed);
    BusOffChangedLocked(was);
  }
  cv_.notify_all();
}

VirtualBusFaults VirtualBus::faults() const {
  std::lock_guard lk(mu_);
  return faults_;
}

void VirtualBus::SetChannelBusOff(bool bus_off) {
  std::shared_ptr<VirtualChannel> ch;
  {
    std::lock_guard lk(mu_);
    if (closed_) throw fw::CanOperationError("virtual bus: SetChannelBusOff on closed bus " + Name(), "", EBADF);
    ch = channel_;
  }
  ch->SetBusOff(bus_off);
}

void VirtualBus::SetChannelBusOffFromChannel(bool bus_off) {
  {
    std::lock_guard lk(mu_);
    const bool was = BusOffLocked();
    channel_bus_off_ = bus_off;
    BusOffChangedLocked(was);
  }
  cv_.notify_all();
}

bool VirtualBus::bus_off() const {
  std::lock_guard lk(mu_);
  return BusOffLocked();
}

VirtualBusFaultStats VirtualBus::fault_stats() const {
  std::lock_guard lk(mu_);
  return stats_;
}

std::optional<fw::CanFrame> VirtualBus::ReceiveRaw(nanoseconds timeout, bool* filtered) {
  *filtered = false;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  std::unique_lock lk(mu_);
  for (;;) {
    if (closed_)
      throw fw::CanOperationError("virtual bus: Receive on closed bus " + Name(), "create a new VirtualBus", EBADF);
    if (queue_.empty() && held_) {  // nothing came to swap with: release the held frame as it is
      Pending p = *held_;
      held_.reset();
      queue_.push_back(p);
    }
    if (!queue_.empty() && queue_.front().due <= clock_->Now()) {
      fw::CanFrame f = queue_.front().frame;
      queue_.pop_front();
      UpdatePollFdLocked();
      return f;
    }
    const auto left = deadline - std::chrono::steady_clock::now();
    if (left <= nanoseconds{0}) return std::nullopt;
    auto wait = std::chrono::duration_cast<nanoseconds>(left);
    if (!queue_.empty()) {
      // A frame is waiting for its due time. Re-check at least every millisecond so a clock
      // moved by another thread (a ManualClock) is noticed.
      wait = std::min({wait, queue_.front().due - clock_->Now(), nanoseconds(std::chrono::milliseconds(1))});
      wait = std::max(wait, nanoseconds{1000});
    }
    cv_.wait_for(lk, wait);
  }
}

size_t VirtualBus::overruns() const {
  std::lock_guard lk(mu_);
  return overruns_;
}

size_t VirtualBus::queued() const {
  std::lock_guard lk(mu_);
  return queue_.size() + (held_ ? 1 : 0);
}

std::vector<std::string> LiveVirtualChannels() {
  auto& r = registry();
  std::lock_guard lk(r.mu);
  std::vector<std::string> out;
  for (auto& [name, w] : r.channels)
    if (!w.expired()) out.push_back(name);
  return out;
}

}  // namespace ngarig::fw
