#pragma once
// The time source of every protocol object. State machines never read the system clock
// themselves: they are handed a Clock, so tests drive them with a ManualClock and are
// deterministic and instant. Real time (SteadyClock) is used only at the edges (the CLI).
#include <atomic>
#include <chrono>

namespace ngarig::fw {

class Clock {
 public:
  virtual ~Clock() = default;
  // Monotonic time since an arbitrary origin.
  virtual std::chrono::nanoseconds Now() const = 0;
};

class SteadyClock final : public Clock {
 public:
  std::chrono::nanoseconds Now() const override {
    return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch());
  }
};

// A clock that moves only when told to (tests, simulation).
class ManualClock final : public Clock {
 public:
  explicit ManualClock(std::chrono::nanoseconds start = std::chrono::nanoseconds{0}) : now_(start.count()) {}
  std::chrono::nanoseconds Now() const override { return std::chrono::nanoseconds(now_.load()); }
  void Advance(std::chrono::nanoseconds d) { now_ += d.count(); }
  void Set(std::chrono::nanoseconds t) { now_ = t.count(); }

 private:
  std::atomic<int64_t> now_;
};

}  // namespace ngarig::fw
