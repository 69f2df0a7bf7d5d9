#include "ngarig/firmware_iface/can_frame.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cstdio>
#include <vector>

#include "ngarig/firmware_iface/error.h"

namespace ngarig::fw {
namespace {

constexpr uint32_t kErrFlag = 0x20000000U;  // CAN_ERR_FLAG in <linux/can.h>

std::string_view Trim(std::string_view s) {
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.front()))) s.remove_prefix(1);
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.remove_suffix(1);
  return s;
}

std::vector<std::string_view> SplitWs(std::string_view s) {
  std::vector<std::string_view> out;
  size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && std::isspace(static_cast<unsigned char>(s[i]))) ++i;
    size_t j = i;
    while (j < s.size() && !std::isspace(static_cast<unsigned char>(s[j]))) ++j;
    if (j > i) out.push_back(s.substr(i, j - i));
    i = j;
  }
  return out;
}

[[noreturn]] void Bad(std::string_view line, const std::string& why) {
  throw InputError("cannot read CAN frame text '" + std::string(line.substr(0, 120)) + "': " + why);
}

uint32_t ParseHex(std::string_view tok, std::string_view line, const char* what) {
  if (tok.empty() || tok.size() > 8) Bad(line, std::string("bad ") + what + " '" + std::string(tok) + "'");
  uint32_t v = 0;
  auto [p, ec] = std::from_chars(tok.data(), tok.data() + tok.size(), v, 16);
  if (ec != std::errc() || p != tok.data() + tok.size())
    Bad(line, std::string("bad ") + what + " '" + std::string(tok) + "' (hex expected)");
  return v;
}

int HexNibble(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

// Sets id/extended/error from an id token: 3 hex digits = standard, 8 = extended (candump's rule).
void SetId(CanFrame& f, std::string_view tok, std::string_view line) {
  const uint32_t raw = ParseHex(tok, line, "CAN id");
  if (tok.size() == 8) {
    f.error = (raw & kErrFlag) != 0;
    f.extended = !f.error;
    f.id = raw & CanFrame::kMaxExtendedId;
  } else if (tok.size() == 3) {
    if (raw > CanFrame::kMaxStandardId) Bad(line, "standard id above 0x7FF");
    f.id = raw;
  } else {
    Bad(line, "CAN id must have 3 (standard) or 8 (extended) hex digits, got '" + std::string(tok) + "'");
  }
}

std::chrono::nanoseconds ParseTimestamp(std::string_view tok, std::string_view line) {
  // "(1700000000.123456)"
  if (tok.size() < 3 || tok.front() != '(' || tok.back() != ')') Bad(line, "bad timestamp");
  tok = tok.substr(1, tok.size() - 2);
  const auto dot = tok.find('.');
  if (dot == std::string_view::npos) Bad(line, "timestamp without '.'");
  int64_t sec = 0;
  int64_t frac = 0;
  auto s = tok.substr(0, dot);
  auto u = tok.substr(dot + 1);
  if (u.empty() || u.size() > 9) Bad(line, "bad timestamp fraction");
  auto r1 = std::from_chars(s.data(), s.data() + s.size(), sec);
  auto r2 = std::from_chars(u.data(), u.data() + u.size(), frac);
  if (r1.ec != std::errc() || r1.ptr != s.data() + s.size() || r2.ec != std::errc() ||
      r2.ptr != u.data() + u.size() || sec < 0)
    Bad(line, "bad timestamp");
  // Nanoseconds since the epoch in an int64 reach to 2262-04-11 (9223372036 s).
  if (sec > 9223372035) Bad(line, "timestamp out of range (after the year 2262)");
  for (size_t i = u.size(); i < 9; ++i) frac *= 10;
  return std::chrono::seconds(sec) + std::chrono::nanoseconds(frac);
}

}  // namespace

CanFrame CanFrame::Make(uint32_t id, std::span<const uint8_t> payload, bool extended) {
  if (payload.size() > 8) throw InputError("CAN frame payload of " + std::to_string(payload.size()) + " bytes (max 8)");
  if (id > (extended ? kMaxExtendedId : kMaxStandardId))
    throw InputError("CAN id 0x" + std::to_string(id) + " out of range for a " + (extended ? "29" : "11") + "-bit id");
  CanFrame f;
  f.id = id;
  f.extended = extended;
  f.dlc = static_cast<uint8_t>(payload.size());
  std::copy(payload.begin(), payload.end(), f.data.begin());
  return f;
}

bool CanFrame::operator==(const CanFrame& o) const {
  return id == o.id && extended == o.extended && rtr == o.rtr && error == o.error && dlc == o.dlc &&
         std::equal(data.begin(), data.begin() + dlc, o.data.begin());
}

std::string FormatFrameText(const CanFrame& f) {
  char buf[64];
  int n;
  if (f.error)
    n = std::snprintf(buf, sizeof buf, "%08X#", f.id | kErrFlag);
  else if (f.extended)
    n = std::snprintf(buf, sizeof buf, "%08X#", f.id);
  else
    n = std::snprintf(buf, sizeof buf, "%03X#", f.id);
  std::string out(buf, static_cast<size_t>(n));
  if (f.rtr) {
    out += 'R';
    if (f.dlc) out += static_cast<char>('0' + f.dlc);
    return out;
  }
  static const char* kHex = "0123456789ABCDEF";
  for (uint8_t i = 0; i < f.dlc && i < 8; ++i) {
    out += kHex[f.data[i] >> 4];
    out += kHex[f.data[i] & 0xF];
  }
  return out;
}

std::string FormatCandumpLogLine(const CanFrame& f, std::string_view iface) {
  const auto ns = f.timestamp.count();
  char buf[48];
  std::snprintf(buf, sizeof buf, "(%lld.%06lld) ", static_cast<long long>(ns / 1000000000LL),
                static_cast<long long>((ns % 1000000000LL) / 1000LL));
  return std::string(buf) + std::string(iface) + " " + FormatFrameText(f);
}

std::optional<CandumpRecord> ParseCandumpLine(std::string_view line) {
  const std::string_view t = Trim(line);
  if (t.empty() || t.front() == '#') return std::nullopt;
  if (std::all_of(t.begin(), t.end(), [](char c) { return c == '.'; })) return std::nullopt;  // "..." elision
  auto tok = SplitWs(t);
  CandumpRecord rec;
  size_t i = 0;
  if (tok[0].front() == '(') {
    rec.frame.timestamp = ParseTimestamp(tok[0], line);
    rec.has_timestamp = true;
    ++i;
  }
  if (i >= tok.size()) Bad(line, "no interface name");
  rec.iface = std::string(tok[i++]);
  if (rec.iface.size() > 15) Bad(line, "interface name longer than 15 characters");
  if (i >= tok.size()) Bad(line, "no frame after the interface name");

  const auto hash = tok[i].find('#');
  if (hash != std::string_view::npos) {
    // Log format: ID#DATA, ID#R[len]. (CAN FD's ID##F... is not supported: classic CAN only.)
    if (i + 1 != tok.size()) Bad(line, "trailing text after ID#DATA");
    const auto id_tok = tok[i].substr(0, hash);
    auto data = tok[i].substr(hash + 1);
    SetId(rec.frame, id_tok, line);
    if (!data.empty() && data.front() == '#') Bad(line, "CAN FD frames (##) are not supported");
    if (!data.empty() && (data.front() == 'R' || data.front() == 'r')) {
      rec.frame.rtr = true;
      if (data.size() == 2 && data[1] >= '0' && data[1] <= '8') rec.frame.dlc = static_cast<uint8_t>(data[1] - '0');
      else if (data.size() != 1) Bad(line, "bad RTR length");
      return rec;
    }
    std::string hex;
    for (char c : data)
      if (c != '.') hex += c;  // candump accepts '.' separators between bytes
    if (hex.size() % 2 != 0) Bad(line, "odd number of hex digits in the data");
    if (hex.size() > 16) Bad(line, "more than 8 data bytes");
    for (size_t k = 0; k < hex.size(); k += 2) {
      const int hi = HexNibble(hex[k]);
      const int lo = HexNibble(hex[k + 1]);
      if (hi < 0 || lo < 0) Bad(line, "non-hex data");
      rec.frame.data[k / 2] = static_cast<uint8_t>(hi << 4 | lo);
    }
    rec.frame.dlc = static_cast<uint8_t>(hex.size() / 2);
    return rec;
  }

  // Screen format: [TX|RX - -] ID [DLC] B0 B1 ...  (candump -x adds direction and flags)
  if (tok[i] == "TX" || tok[i] == "RX") {
    i += 1;
    while (i < tok.size() && tok[i].size() == 1 && !std::isxdigit(static_cast<unsigned char>(tok[i][0]))) ++i;
  }
  if (i + 1 >= tok.size()) Bad(line, "expected 'ID [DLC] data'");
  SetId(rec.frame, tok[i++], line);
  auto dlc_tok = tok[i++];
  if (dlc_tok.size() != 3 || dlc_tok[0] != '[' || dlc_tok[2] != ']' || dlc_tok[1] < '0' || dlc_tok[1] > '8')
    Bad(line, "bad DLC field '" + std::string(dlc_tok) + "' (expected [0]..[8])");
  rec.frame.dlc = static_cast<uint8_t>(dlc_tok[1] - '0');
  if (i < tok.size() && tok[i] == "remote") {
    rec.frame.rtr = true;
    return rec;
  }
  size_t nbytes = 0;
  for (; i < tok.size(); ++i) {
    if (tok[i].front() == '\'') break;  // candump -a ASCII column
    if (tok[i].size() != 2 || HexNibble(tok[i][0]) < 0 || HexNibble(tok[i][1]) < 0)
      Bad(line, "bad data byte '" + std::string(tok[i]) + "'");
    if (nbytes >= 8) Bad(line, "more than 8 data bytes");
    rec.frame.data[nbytes++] = static_cast<uint8_t>(HexNibble(tok[i][0]) << 4 | HexNibble(tok[i][1]));
  }
  if (nbytes != rec.frame.dlc)
    Bad(line, "DLC says " + std::to_string(rec.frame.dlc) + " bytes but " + std::to_string(nbytes) + " given");
  return rec;
}

}  // namespace ngarig::fw
