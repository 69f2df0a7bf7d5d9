#pragma once
// Exponential back-off within a total time budget: the delays are initial, 2·initial, 4·initial, …
// until their sum reaches the budget (the last one is trimmed so the sum is exactly the budget).
// Pure arithmetic, no clock: the caller sleeps. Used by SocketCanBus::Send when the kernel's
// transmit queue is full (ENOBUFS / EAGAIN).
#include <algorithm>
#include <chrono>
#include <optional>

namespace ngarig::fw {

class Backoff {
 public:
  // `initial` > 0; `budget` >= 0 (0: no retry at all).
  Backoff(std::chrono::nanoseconds initial, std::chrono::nanoseconds budget)
      : next_(initial), budget_(budget) {}

  // The next delay to wait before retrying, or nullopt when the budget is spent.
  std::optional<std::chrono::nanoseconds> Next() {
    const auto left = budget_ - spent_;
    if (left <= std::chrono::nanoseconds{0} || next_ <= std::chrono::nanoseconds{0}) return std::nullopt;
    const auto d = std::min(next_, left);
    spent_ += d;
    next_ = next_ > budget_ ? budget_ : next_ * 2;  // no overflow: capped at the budget
    ++retries_;
    return d;
  }
  std::chrono::nanoseconds spent() const { return spent_; }
  int retries() const { return retries_; }

 private:
  std::chrono::nanoseconds next_;
  std::chrono::nanoseconds budget_;
  std::chrono::nanoseconds spent_{0};
  int retries_ = 0;
};

}  // namespace ngarig::fw
