#include "ngarig/firmware_iface/can_bus.h"

#include <algorithm>

namespace ngarig::fw {

void CanBus::SetFilters(std::vector<CanFilter> filters) {
  filters_ = std::move(filters);
  native_filters_ = ApplyFilters(filters_);
}

void CanBus::SetErrorMask(uint32_t can_err_mask) {
  error_mask_ = can_err_mask;
  native_error_mask_ = ApplyErrorMask(error_mask_);
}

bool CanBus::Accept(const CanFrame& f) const {
  if (f.error) return native_error_mask_ || (f.id & error_mask_) != 0;
  if (native_filters_ || filters_.empty()) return true;
  return std::any_of(filters_.begin(), filters_.end(), [&](const CanFilter& flt) { return flt.Matches(f); });
}

std::optional<CanFrame> CanBus::Receive(std::chrono::nanoseconds timeout) {
  // Real time is used here on purpose: Receive is the blocking edge API. Protocol objects
  // never call it; they are fed frames and an injectable Clock.
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  std::chrono::nanoseconds left = timeout;
  for (;;) {
    bool filtered = false;
    auto f = ReceiveRaw(std::max(left, std::chrono::nanoseconds{0}), &filtered);
    if (!f) return std::nullopt;
    if (filtered || Accept(*f)) return f;
    // A rejected frame does not end the wait: with the time left (or none: poll once more)
    // look at the next one, so Receive(0) still finds an accepted frame queued behind
    // rejected ones. ReceiveRaw(0) returns nullopt once nothing is waiting.
    left = std::chrono::duration_cast<std::chrono::nanoseconds>(deadline - std::chrono::steady_clock::now());
  }
}

}  // namespace ngarig::fw
