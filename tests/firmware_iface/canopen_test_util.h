#pragma once
// Helpers of the CANopen protocol tests: frames from hex text, a capturing send function.
#include <gtest/gtest.h>

#include <cstdint>
#include <sstream>
#include <string>
#include <vector>

#include "ngarig/firmware_iface/can_frame.h"

namespace ngarig::fw::testutil {

// "40 41 60 00 00 00 00 00" -> bytes.
inline std::vector<uint8_t> Hex(const std::string& s) {
  std::vector<uint8_t> out;
  std::istringstream in(s);
  std::string tok;
  while (in >> tok) out.push_back(static_cast<uint8_t>(std::stoul(tok, nullptr, 16)));
  return out;
}

inline CanFrame F(uint32_t id, const std::string& hex) {
  const auto b = Hex(hex);
  return CanFrame::Make(id, b);
}

inline std::string Bytes(const CanFrame& f) {
  std::string s;
  for (size_t i = 0; i < f.dlc; ++i) {
    char buf[4];
    std::snprintf(buf, sizeof buf, "%02X", f.data[i]);
    if (i) s += ' ';
    s += buf;
  }
  return s;
}

inline std::string Text(const CanFrame& f) {
  char buf[8];
  std::snprintf(buf, sizeof buf, "%03X", f.id);
  return std::string(buf) + " [" + std::to_string(f.dlc) + "] " + Bytes(f);
}

// Collects what a protocol object sends.
struct Wire {
  std::vector<CanFrame> sent;
  size_t read = 0;
  auto Fn() {
    return [this](const CanFrame& f) { sent.push_back(f); };
  }
  // The frames sent since the last call.
  std::vector<CanFrame> Take() {
    std::vector<CanFrame> out(sent.begin() + static_cast<std::ptrdiff_t>(read), sent.end());
    read = sent.size();
    return out;
  }
};

}  // namespace ngarig::fw::testutil
