#pragma once
// The wall-clock time as ISO 8601 UTC to the second ("2026-12-24T04:33:00Z"), as session.json,
// calibration.json and the rendered sessions record it. Real time, for records only: protocol and scan
// logic take their time from an injectable clock (fw::Clock).
#include <chrono>
#include <ctime>
#include <string>

namespace ngarig::util {

inline std::string UtcNowIso8601() {
  const std::time_t t = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

}  // namespace ngarig::util
