// libFuzzer target: a whole candump text (many lines, log and screen formats mixed, CRLF,
// comments) must never crash, hang or read out of bounds in ParseCandumpLog; it either throws
// InputError with "SOURCE:LINE:" or returns records that format back to lines parsing to the
// same frames, and a log written from them reads back to the same records.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <string_view>

#include "ngarig/firmware_iface/candump_log.h"
#include "ngarig/firmware_iface/error.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  std::vector<ngarig::fw::CandumpRecord> recs;
  try {
    recs = ngarig::fw::ParseCandumpLog(text, "fuzz");
  } catch (const ngarig::fw::InputError& e) {
    if (std::string_view(e.what()).substr(0, 5) != "fuzz:") std::abort();  // the line number is missing
    return 0;
  }
  std::string again;
  for (const auto& r : recs) {
    if (r.frame.dlc > 8) std::abort();
    again += ngarig::fw::FormatCandumpLogLine(r.frame, r.iface);
    again += '\n';
  }
  const auto recs2 = ngarig::fw::ParseCandumpLog(again, "reformatted");  // must not throw
  if (recs2.size() != recs.size()) std::abort();
  for (size_t i = 0; i < recs.size(); ++i) {
    if (!(recs2[i].frame == recs[i].frame) || recs2[i].iface != recs[i].iface) std::abort();
    // The log format keeps microseconds.
    if (recs[i].has_timestamp && recs2[i].frame.timestamp.count() / 1000 != recs[i].frame.timestamp.count() / 1000)
      std::abort();
  }
  return 0;
}
