#include "ngarig/sim/virtual_bus.h"

#include <algorithm>
#include <chrono>
#include <map>

#include "ngarig/firmware_iface/error.h"

namespace ngarig::sim {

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
  void Broadcast(const VirtualBus* sender, const fw::CanFrame& f) {
    std::lock_guard lk(mu_);
    for (VirtualBus* m : members_)
      if (m != sender) m->Deliver(f);
  }

 private:
  std::string name_;
  std::mutex mu_;
  std::vector<VirtualBus*> members_;
};

namespace {

struct Registry {
  std::mutex mu;
  std::map<std::string, std::weak_ptr<VirtualChannel>> channels;
};

Registry& registry() {
  static Registry r;
  return r;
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

}  // namespace

void VirtualBusOptions::Check() const {
  if (queue_capacity < 1 || queue_capacity > (1u << 20))
    throw fw::InputError("virtual bus: queue_capacity must be in 1..1048576, got " + std::to_string(queue_capacity));
}

VirtualBus::VirtualBus(const std::string& channel, VirtualBusOptions options) : options_(options) {
  options_.Check();
  if (channel.empty()) throw fw::InputError("virtual bus: empty channel name");
  channel_ = Acquire(channel);
  channel_->Join(this);
}

VirtualBus::~VirtualBus() { channel_->Leave(this); }

std::string VirtualBus::Name() const { return "virtual:" + channel_->name(); }

void VirtualBus::Send(const fw::CanFrame& frame) {
  if (frame.dlc > 8) throw fw::InputError("virtual bus: DLC above 8");
  fw::CanFrame f = frame;
  f.timestamp = std::chrono::duration_cast<std::chrono::nanoseconds>(
      std::chrono::system_clock::now().time_since_epoch());
  channel_->Broadcast(this, f);
}

void VirtualBus::Deliver(const fw::CanFrame& frame) {
  {
    std::lock_guard lk(mu_);
    if (queue_.size() >= options_.queue_capacity) {
      ++overruns_;
      return;
    }
    queue_.push_back(frame);
  }
  cv_.notify_one();
}

std::optional<fw::CanFrame> VirtualBus::ReceiveRaw(std::chrono::nanoseconds timeout, bool* filtered) {
  *filtered = false;
  std::unique_lock lk(mu_);
  if (!cv_.wait_for(lk, timeout, [&] { return !queue_.empty(); })) return std::nullopt;
  fw::CanFrame f = queue_.front();
  queue_.pop_front();
  return f;
}

size_t VirtualBus::overruns() const {
  std::lock_guard lk(mu_);
  return overruns_;
}

size_t VirtualBus::queued() const {
  std::lock_guard lk(mu_);
  return queue_.size();
}

std::vector<std::string> LiveVirtualChannels() {
  auto& r = registry();
  std::lock_guard lk(r.mu);
  std::vector<std::string> out;
  for (auto& [name, w] : r.channels)
    if (!w.expired()) out.push_back(name);
  return out;
}

}  // namespace ngarig::sim
