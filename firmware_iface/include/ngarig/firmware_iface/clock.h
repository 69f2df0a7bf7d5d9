#pragma once
// The time source of every protocol object. State machines never read the system clock
// themselves: they are handed a Clock, so tests drive them with a ManualClock and are
// deterministic and instant. Real time (SteadyClock) is used only at the edges (the CLI).
#include <atomic>
#include <chrono>
#include <cstdint>
#include <optional>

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

// The time its reader was running: the base clock, less what each gap of more than
// `held_up_after` between two readings exceeds it by. For a protocol loop that reads the clock every
// millisecond or so and dispatches the frames that came meanwhile before it reads it: a longer gap
// means the loop itself was held up (its process paused or starved of CPU), not that the other
// side went quiet, so it does not count against a deadline. A live peer's answers were queued
// meanwhile and are heard first; a dead one is still found out, one timeout after the loop runs
// again. Time moves on by at least `held_up_after` per reading, so a loop that is always late still
// reaches its deadlines (at most gap / held_up_after times later). 0 = off: the base clock as it is.
// One reader thread.
class RunningTimeClock final : public Clock {
 public:
  RunningTimeClock(const Clock& base, std::chrono::nanoseconds held_up_after)
      : base_(base), held_up_after_(held_up_after) {}
  std::chrono::nanoseconds Now() const override {
    const std::chrono::nanoseconds now = base_.Now();
    if (held_up_after_.count() > 0 && last_ && now - *last_ > held_up_after_) {
      left_out_ += now - *last_ - held_up_after_;
      ++held_ups_;
    }
    last_ = now;
    return now - left_out_;
  }
  std::chrono::nanoseconds left_out() const { return left_out_; }  // in all
  uint32_t held_ups() const { return held_ups_; }                  // readings that found a gap

 private:
  const Clock& base_;
  std::chrono::nanoseconds held_up_after_;
  mutable std::optional<std::chrono::nanoseconds> last_;
  mutable std::chrono::nanoseconds left_out_{0};
  mutable uint32_t held_ups_ = 0;
};

}  // namespace ngarig::fw
