// libFuzzer target: the candump line parser must never crash, hang or read out of bounds;
// anything it accepts must format back to a line it parses to the same frame.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "ngarig/firmware_iface/can_frame.h"
#include "ngarig/firmware_iface/error.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view line(reinterpret_cast<const char*>(data), size);
  try {
    auto rec = ngarig::fw::ParseCandumpLine(line);
    if (!rec) return 0;
    const std::string again = ngarig::fw::FormatCandumpLogLine(rec->frame, rec->iface);
    auto rec2 = ngarig::fw::ParseCandumpLine(again);
    if (!rec2 || !(rec2->frame == rec->frame)) std::abort();
  } catch (const ngarig::fw::InputError&) {
  }
  return 0;
}
