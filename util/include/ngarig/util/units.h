// Units and clock helpers shared by every module (issue #17: one degree constant, one milliseconds helper,
// instead of a kDeg and an Ms() in each file; one of the Ms() meant ms -> ns).
#pragma once

#include <chrono>
#include <cmath>
#include <cstdint>
#include <numbers>

namespace ngarig::util {

inline constexpr double kRadPerDeg = std::numbers::pi / 180.0;  // angle_rad = angle_deg * kRadPerDeg
inline constexpr double kDegPerRad = 180.0 / std::numbers::pi;  // angle_deg = angle_rad * kDegPerRad

// A duration in whole milliseconds (truncated towards zero), for logs, messages and CANopen objects.
inline int64_t WholeMs(std::chrono::nanoseconds d) {
  return std::chrono::duration_cast<std::chrono::milliseconds>(d).count();
}

// Milliseconds given as a number (an option's `_ms` field) as a duration, rounded to the nearest ns.
inline std::chrono::nanoseconds FromMs(double ms) {
  return std::chrono::nanoseconds(static_cast<int64_t>(std::llround(ms * 1e6)));
}

}  // namespace ngarig::util
