#pragma once
// A classic CAN 2.0 frame (11- or 29-bit id, up to 8 data bytes) and its text forms:
// candump's log format `(1700000000.123456) can0 123#DEADBEEF` and its default screen
// format `  can0  123   [4]  DE AD BE EF`.
#include <array>
#include <chrono>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>

namespace ngarig::fw {

struct CanFrame {
  static constexpr uint32_t kMaxStandardId = 0x7FF;
  static constexpr uint32_t kMaxExtendedId = 0x1FFFFFFF;

  uint32_t id = 0;          // identifier without flag bits; for error frames the CAN_ERR_* class bits
  bool extended = false;    // 29-bit identifier
  bool rtr = false;         // remote transmission request
  bool error = false;       // error frame (SocketCAN CAN_ERR_FLAG)
  uint8_t dlc = 0;          // 0..8
  std::array<uint8_t, 8> data{};
  // Time the frame was received (or sent), since the Unix epoch; 0 when unknown.
  std::chrono::nanoseconds timestamp{0};

  static CanFrame Make(uint32_t id, std::span<const uint8_t> payload, bool extended = false);
  std::span<const uint8_t> payload() const { return {data.data(), dlc}; }
  bool operator==(const CanFrame& o) const;  // compares id, flags, dlc, payload (not the timestamp)
};

// `123#DEADBEEF`, `12345678#00`, `123#R`, error frames as `20000004#...` (candump's CAN_ERR_FLAG form).
std::string FormatFrameText(const CanFrame& frame);
// One line of `candump -l` output: `(sec.usec) iface ID#DATA`.
std::string FormatCandumpLogLine(const CanFrame& frame, std::string_view iface);

struct CandumpRecord {
  CanFrame frame;
  std::string iface;
  bool has_timestamp = false;
};

// Parses one line of `candump -l` log format or of candump's default screen format
// (with or without `-t a` timestamps). Returns nullopt for blank lines and comments (#...).
// Throws InputError with the reason for anything else it cannot read.
std::optional<CandumpRecord> ParseCandumpLine(std::string_view line);

}  // namespace ngarig::fw
