#include "ngarig/firmware_iface/canopen_decode.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>

#include "ngarig/firmware_iface/canopen.h"
#include "ngarig/firmware_iface/canopen_error.h"
#include "ngarig/firmware_iface/cia402.h"

namespace ngarig::fw {
namespace {

using namespace cia402;  // the object indices

uint32_t Le(const CanFrame& f, int from, int bytes) {
  uint32_t v = 0;
  for (int k = bytes - 1; k >= 0; --k) v = (v << 8) | f.data[static_cast<std::size_t>(from + k)];
  return v;
}

std::string ControlwordText(uint32_t cw) {
  std::string s;
  switch (cw & 0x8F) {
    case 0x06: s = "shutdown"; break;
    case 0x07: s = "switch on"; break;
    case 0x0F: s = "enable operation"; break;
    case 0x00: s = "disable voltage"; break;
    case 0x02: case 0x03: case 0x0B: s = "quick stop"; break;
    default: s = (cw & 0x80) ? "fault reset" : "command 0x" + fmt::format("{:02x}", cw & 0x8F);
  }
  if (cw & (1u << 4)) s += ", new set-point";
  if (cw & (1u << 5)) s += ", change immediately";
  if (cw & (1u << 6)) s += ", relative";
  if (cw & (1u << 8)) s += ", halt";
  return s;
}

std::string ModeText(int32_t m) {
  switch (m) {
    case 1: return "profile position";
    case 3: return "profile velocity";
    case 4: return "profile torque";
    case 6: return "homing";
    case 7: return "interpolated position";
    case 8: return "cyclic sync position";
    default: return "mode " + std::to_string(m);
  }
}

// A value of object `index` of `bytes` bytes (0: unknown size, take 4).
std::string ValueText(uint16_t index, uint8_t sub, uint32_t v, int bytes) {
  const std::string hex = fmt::format("0x{:0{}x}", v, std::max(2, 2 * (bytes ? bytes : 4)));
  switch (index) {
    case kControlword: return hex + " (" + ControlwordText(v) + ")";
    case kStatusword: return DescribeStatusword(static_cast<uint16_t>(v));  // "0x0737 (Operation enabled; ...)"
    case kModesOfOperation:
    case kModesOfOperationDisplay: return std::to_string(static_cast<int8_t>(v)) + " (" + ModeText(static_cast<int8_t>(v)) + ")";
    case kTargetPosition:
    case kPositionActual: return std::to_string(static_cast<int32_t>(v)) + " counts";
    case 0x1017: return std::to_string(v) + " ms";
    case 0x1016:
      if (sub == 0) return std::to_string(v) + " entries";
      return fmt::format("node {} within {} ms", (v >> 16) & 0x7F, v & 0xFFFF);
    case 0x1001: return hex + " (" + ErrorRegisterText(static_cast<uint8_t>(v)) + ")";
    default: break;
  }
  if ((index >= 0x1600 && index <= 0x17FF) || (index >= 0x1A00 && index <= 0x1BFF)) {
    if (sub == 0) return std::to_string(v) + " mapped";
    const uint16_t oi = static_cast<uint16_t>(v >> 16);
    const std::string n = CanopenObjectName(oi);
    return fmt::format("0x{:04x}:{:02x} {} bits{}", oi, (v >> 8) & 0xFF, v & 0xFF, n.empty() ? "" : " (" + n + ")");
  }
  return hex + (bytes >= 2 ? " = " + std::to_string(v) : "");
}

std::string Mux(uint16_t index, uint8_t sub) {
  const std::string n = CanopenObjectName(index);
  return fmt::format("0x{:04x}:{:02x}{}", index, sub, n.empty() ? "" : " " + n);
}

struct Mapping {
  std::array<uint32_t, 8> entries{};
  int count = -1;  // -1: not seen in the log
};

}  // namespace

std::string CanopenObjectName(uint16_t index) {
  using namespace cia402;
  switch (index) {
    case 0x1000: return "device type";
    case 0x1001: return "error register";
    case 0x1003: return "pre-defined error field";
    case 0x1005: return "COB-ID SYNC";
    case 0x1008: return "device name";
    case 0x1010: return "store parameters";
    case 0x1014: return "COB-ID EMCY";
    case 0x1016: return "consumer heartbeat time";
    case 0x1017: return "producer heartbeat time";
    case 0x1018: return "identity";
    case 0x1029: return "error behaviour";
    case 0x6007: return "abort connection option";
    case kControlword: return "controlword";
    case kStatusword: return "statusword";
    case kQuickStopOptionCode: return "quick stop option code";
    case kModesOfOperation: return "modes of operation";
    case kModesOfOperationDisplay: return "modes of operation display";
    case kPositionActual: return "position actual value";
    case kPositionWindow: return "position window";
    case kPositionWindowTime: return "position window time";
    case kTargetPosition: return "target position";
    case kProfileVelocity: return "profile velocity";
    case kProfileAcceleration: return "profile acceleration";
    case kProfileDeceleration: return "profile deceleration";
    case kHomingMethod: return "homing method";
    case 0x6502: return "supported drive modes";
    default: break;
  }
  if (index >= 0x1400 && index <= 0x15FF) return fmt::format("RPDO{} communication", index - 0x1400 + 1);
  if (index >= 0x1600 && index <= 0x17FF) return fmt::format("RPDO{} mapping", index - 0x1600 + 1);
  if (index >= 0x1800 && index <= 0x19FF) return fmt::format("TPDO{} communication", index - 0x1800 + 1);
  if (index >= 0x1A00 && index <= 0x1BFF) return fmt::format("TPDO{} mapping", index - 0x1A00 + 1);
  return {};
}

CanopenTimeline DecodeCanopenLog(const std::vector<CandumpRecord>& records) {
  CanopenTimeline t;
  // PDO mappings as the log configures (or reads) them: [node][0 = RPDO, 1 = TPDO][pdo 0..3].
  std::map<int, std::array<std::array<Mapping, 4>, 2>> maps;
  auto learn = [&](int node, uint16_t index, uint8_t sub, uint32_t v) {
    const bool rx = index >= 0x1600 && index <= 0x1603, tx = index >= 0x1A00 && index <= 0x1A03;
    if (!rx && !tx) return;
    Mapping& m = maps[node][tx ? 1 : 0][static_cast<std::size_t>(index & 0x3)];
    if (sub == 0) {
      m.count = static_cast<int>(v & 0xFF);
    } else if (sub <= 8) {
      m.entries[static_cast<std::size_t>(sub - 1)] = v;
      if (m.count < static_cast<int>(sub)) m.count = std::max(m.count, static_cast<int>(sub));
    }
  };
  std::map<int, std::vector<double>> hb_times;
  const double t0 = records.empty() ? 0.0 : records.front().frame.timestamp.count() * 1e-9;
  for (const CandumpRecord& r : records) {
    const CanFrame& f = r.frame;
    DecodedFrame d;
    d.t_s = f.timestamp.count() * 1e-9 - t0;
    d.cob_id = f.id;
    const uint32_t fn = f.id & 0x780;
    const int node = static_cast<int>(f.id & 0x7F);
    if (f.extended || f.rtr || f.error) {
      d.kind = "other";
      d.text = f.error ? "error frame" : f.rtr ? "remote request" : "29-bit frame";
    } else if (f.id == 0x000) {
      d.kind = "NMT";
      const uint8_t cmd = f.dlc > 0 ? f.data[0] : 0;
      const int target = f.dlc > 1 ? f.data[1] : 0;
      const char* what = cmd == 0x01 ? "start" : cmd == 0x02 ? "stop" : cmd == 0x80 ? "enter pre-operational"
                         : cmd == 0x81 ? "reset node" : cmd == 0x82 ? "reset communication" : "unknown command";
      d.text = fmt::format("{} {}", what, target ? "node " + std::to_string(target) : std::string("all nodes"));
      d.node = target;
    } else if (f.id == 0x080) {
      d.kind = "SYNC";
    } else if (fn == 0x080 && node) {
      d.kind = "EMCY";
      d.node = node;
      const uint16_t code = static_cast<uint16_t>(Le(f, 0, 2));
      d.text = fmt::format("0x{:04x} {} (error register 0x{:02x}: {})", code, EmcyCodeName(code), f.dlc > 2 ? f.data[2] : 0,
                           ErrorRegisterText(f.dlc > 2 ? f.data[2] : 0));
      ++t.emcy;
    } else if (fn == 0x700 && node) {
      d.kind = "heartbeat";
      d.node = node;
      const uint8_t s = f.dlc ? f.data[0] & 0x7F : 0xFF;
      d.text = s == 0 ? "boot-up" : s == 4 ? "stopped" : s == 5 ? "operational" : s == 0x7F ? "pre-operational"
                                                                              : fmt::format("state 0x{:02x}", s);
      ++t.heartbeats[node];
      hb_times[node].push_back(f.timestamp.count() * 1e-9);
    } else if ((fn == 0x600 || fn == 0x580) && node) {
      const bool request = fn == 0x600;
      d.kind = request ? "SDO request" : "SDO response";
      d.node = node;
      const uint8_t b0 = f.dlc ? f.data[0] : 0;
      const int cs = b0 >> 5;
      const uint16_t index = static_cast<uint16_t>(Le(f, 1, 2));
      const uint8_t sub = f.data[3];
      const bool expedited = b0 & 0x02, sized = b0 & 0x01;
      const int bytes = expedited ? (sized ? 4 - ((b0 >> 2) & 3) : 4) : 0;
      if (cs == 4) {
        const uint32_t code = Le(f, 4, 4);
        d.text = fmt::format("abort {}: 0x{:08x} {}", Mux(index, sub), code, SdoAbortText(code));
        ++t.sdo_aborts;
      } else if (request && cs == 1) {
        const uint32_t v = expedited ? Le(f, 4, bytes) : Le(f, 4, 4);
        d.text = expedited ? fmt::format("write {} = {}", Mux(index, sub), ValueText(index, sub, v, bytes))
                           : fmt::format("write {} ({} bytes, segmented)", Mux(index, sub), v);
        if (expedited) learn(node, index, sub, v);
      } else if (request && cs == 2) {
        d.text = "read " + Mux(index, sub);
      } else if (!request && cs == 3) {
        d.text = "written " + Mux(index, sub);
      } else if (!request && cs == 2) {
        const uint32_t v = Le(f, 4, expedited ? bytes : 4);
        d.text = expedited ? fmt::format("{} = {}", Mux(index, sub), ValueText(index, sub, v, bytes))
                           : fmt::format("{}: {} bytes follow (segmented)", Mux(index, sub), v);
        if (expedited) learn(node, index, sub, v);
      } else {
        d.text = fmt::format("segment or block transfer (command 0x{:02x})", b0);
      }
    } else if (node && fn >= 0x180 && fn <= 0x500) {
      const bool tx = fn == 0x180 || fn == 0x280 || fn == 0x380 || fn == 0x480;
      const int pdo = tx ? static_cast<int>((fn - 0x180) >> 8) : static_cast<int>((fn - 0x200) >> 8);
      d.kind = fmt::format("{}PDO{}", tx ? "T" : "R", pdo + 1);
      d.node = node;
      const Mapping& m = maps[node][tx ? 1 : 0][static_cast<std::size_t>(pdo)];
      std::string text;
      int at = 0;
      bool ok = m.count > 0;
      for (int k = 0; ok && k < m.count; ++k) {
        const uint32_t e = m.entries[static_cast<std::size_t>(k)];
        const int nbytes = static_cast<int>((e & 0xFF) / 8);
        if (nbytes < 1 || nbytes > 4 || at + nbytes > f.dlc) {
          ok = false;
          break;
        }
        const uint16_t oi = static_cast<uint16_t>(e >> 16);
        const std::string name = CanopenObjectName(oi);
        text += fmt::format("{}{} = {}", text.empty() ? "" : ", ", name.empty() ? fmt::format("0x{:04x}", oi) : name,
                            ValueText(oi, static_cast<uint8_t>(e >> 8), Le(f, at, nbytes), nbytes));
        at += nbytes;
      }
      if (!ok) {
        text = "data";
        for (int k = 0; k < f.dlc; ++k) text += fmt::format(" {:02x}", f.data[static_cast<std::size_t>(k)]);
        text += " (mapping not in the log)";
      }
      d.text = text;
    } else {
      d.kind = "other";
      d.node = node;
      d.text = fmt::format("COB-ID 0x{:03x}, {} bytes", f.id, f.dlc);
    }
    t.frames.push_back(std::move(d));
  }
  for (auto& [node, times] : hb_times) {
    if (times.size() < 3) continue;
    std::vector<double> iv;
    for (std::size_t k = 1; k < times.size(); ++k) iv.push_back(1e3 * (times[k] - times[k - 1]));
    std::vector<double> sorted = iv;
    std::nth_element(sorted.begin(), sorted.begin() + static_cast<long>(sorted.size() / 2), sorted.end());
    const double median = sorted[sorted.size() / 2];
    t.median_period_ms[node] = median;
    for (std::size_t k = 0; k < iv.size(); ++k)
      if (iv[k] > 1.5 * median) t.gaps.push_back({node, times[k + 1] - t0, iv[k], median});
  }
  return t;
}

std::string FormatCanopenTimeline(const CanopenTimeline& t, int node, bool frames) {
  std::string s;
  for (const auto& d : t.frames) {
    if (!frames) break;
    if (node > 0 && d.node != 0 && d.node != node) continue;
    s += fmt::format("{:+12.6f} s  {:<8} {:<13} {}\n", d.t_s, d.node ? "node " + std::to_string(d.node) : "", d.kind, d.text);
  }
  s += fmt::format("\n{} frames, {} EMCY, {} SDO aborts\n", t.frames.size(), t.emcy, t.sdo_aborts);
  for (const auto& [n, count] : t.heartbeats) {
    if (node > 0 && n != node) continue;
    const auto med = t.median_period_ms.find(n);
    s += fmt::format("node {}: {} heartbeats{}\n", n, count,
                     med == t.median_period_ms.end() ? "" : fmt::format(", median period {:.1f} ms", med->second));
  }
  for (const auto& g : t.gaps) {
    if (node > 0 && g.node != node) continue;
    s += fmt::format("heartbeat gap: node {} at {:+.6f} s: {:.1f} ms (median {:.1f} ms)\n", g.node, g.at_s, g.gap_ms, g.median_ms);
  }
  return s;
}

}  // namespace ngarig::fw
