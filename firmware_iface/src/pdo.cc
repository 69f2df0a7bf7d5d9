#include "ngarig/firmware_iface/pdo.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "ngarig/firmware_iface/canopen_error.h"
#include "ngarig/firmware_iface/error.h"

namespace ngarig::fw {

namespace {
void CheckK(int k) {
  if (k < 1 || k > 4) throw InputError(fmt::format("PDO number must be 1..4 (predefined connection set), got {}", k));
}
void CheckEntries(const std::vector<PdoEntry>& entries) {
  if (entries.empty() || entries.size() > 8) throw InputError("PDO mapping: 1..8 entries");
  unsigned bits = 0;
  for (const auto& e : entries) {
    if (e.bits != 8 && e.bits != 16 && e.bits != 32) throw InputError("PDO mapping: entries are 8, 16 or 32 bits");
    bits += e.bits;
  }
  if (bits > 64) throw InputError("PDO mapping: more than 64 bits");
}
}  // namespace

uint32_t DefaultTpdoCobId(int k, uint8_t node) {
  CheckK(k);
  return 0x180u + 0x100u * static_cast<uint32_t>(k - 1) + node;
}
uint32_t DefaultRpdoCobId(int k, uint8_t node) {
  CheckK(k);
  return 0x200u + 0x100u * static_cast<uint32_t>(k - 1) + node;
}

namespace {
std::vector<SdoWrite> MappingWrites(const std::string& name, uint16_t comm, uint16_t map, uint32_t cob_id,
                                    const std::vector<PdoEntry>& entries, uint8_t transmission_type, bool tpdo,
                                    uint16_t inhibit_100us, uint16_t event_timer_ms) {
  CheckEntries(entries);
  std::vector<SdoWrite> w;
  w.push_back({comm, 1, SdoBytesU32(cob_id | 0x80000000u), false, name + " COB-ID: disable (bit 31)"});
  w.push_back({comm, 2, SdoBytesU8(transmission_type), false, name + " transmission type"});
  if (tpdo) {
    w.push_back({comm, 3, SdoBytesU16(inhibit_100us), true, name + " inhibit time"});
    w.push_back({comm, 5, SdoBytesU16(event_timer_ms), true, name + " event timer"});
  }
  w.push_back({map, 0, SdoBytesU8(0), false, name + " mapping: clear"});
  for (size_t i = 0; i < entries.size(); ++i)
    w.push_back({map, static_cast<uint8_t>(i + 1), SdoBytesU32(entries[i].Encode()), false,
                 fmt::format("{} mapping entry {}: 0x{:08X}", name, i + 1, entries[i].Encode())});
  w.push_back({map, 0, SdoBytesU8(static_cast<uint8_t>(entries.size())), false, name + " mapping: entry count"});
  w.push_back({comm, 1, SdoBytesU32(cob_id), false, name + " COB-ID: enable"});
  return w;
}
}  // namespace

std::vector<SdoWrite> RpdoMappingWrites(uint8_t node, int k, const std::vector<PdoEntry>& entries,
                                        uint8_t transmission_type) {
  CheckK(k);
  return MappingWrites(fmt::format("RPDO{}", k), static_cast<uint16_t>(0x1400 + k - 1),
                       static_cast<uint16_t>(0x1600 + k - 1), DefaultRpdoCobId(k, node), entries, transmission_type,
                       false, 0, 0);
}

std::vector<SdoWrite> TpdoMappingWrites(uint8_t node, int k, const std::vector<PdoEntry>& entries,
                                        uint8_t transmission_type, uint16_t inhibit_100us, uint16_t event_timer_ms) {
  CheckK(k);
  return MappingWrites(fmt::format("TPDO{}", k), static_cast<uint16_t>(0x1800 + k - 1),
                       static_cast<uint16_t>(0x1A00 + k - 1), DefaultTpdoCobId(k, node), entries, transmission_type,
                       true, inhibit_100us, event_timer_ms);
}

SdoWriteSequence::SdoWriteSequence(SdoClient& sdo, std::vector<SdoWrite> writes)
    : sdo_(sdo), writes_(std::move(writes)) {}

SdoWriteSequence::~SdoWriteSequence() = default;

void SdoWriteSequence::Start() {
  if (started_) return;
  started_ = true;
  Issue();
}

std::optional<SdoWrite> SdoWriteSequence::failed_write() const {
  if (!error_ || next_ >= writes_.size()) return std::nullopt;
  return writes_[next_];
}

void SdoWriteSequence::Issue() {
  if (next_ >= writes_.size()) {
    done_ = true;
    return;
  }
  const SdoWrite& w = writes_[next_];
  sdo_.Download(w.index, w.sub, w.data, [this, alive = std::weak_ptr<int>(alive_)](const SdoResult& r) {
    if (alive.expired()) return;
    const SdoWrite& cur = writes_[next_];
    if (!r.ok()) {
      bool skip = false;
      if (cur.optional) {
        try {
          std::rethrow_exception(r.error);
        } catch (const SdoAbortError& e) {
          skip = true;
          warnings_.push_back(fmt::format("{}: {} (skipped)", cur.what, e.what()));
          spdlog::warn("{}: drive aborted ({}); optional, skipped", cur.what, e.text());
        } catch (...) {
        }
      }
      if (!skip) {
        error_ = r.error;
        done_ = true;
        return;
      }
    }
    ++next_;
    Issue();
  });
}

int PdoLayout::Offset(uint16_t index, uint8_t sub) const {
  int bits = 0;
  for (const PdoEntry& e : entries) {
    if (e.index == index && e.sub == sub) return bits % 8 == 0 ? bits / 8 : -1;
    bits += e.bits;
  }
  return -1;
}

size_t PdoLayout::Bytes() const {
  size_t bits = 0;
  for (const PdoEntry& e : entries) bits += e.bits;
  return (bits + 7) / 8;
}

std::string PdoLayout::Describe() const {
  std::string out = fmt::format("COB-ID 0x{:08X}{}, type {}:", cob_id, valid() ? "" : " (disabled)",
                                static_cast<int>(transmission_type));
  if (entries.empty()) out += " nothing mapped";
  for (size_t i = 0; i < entries.size(); ++i)
    out += fmt::format("{} 0x{:04X}:{:02X} ({} bit)", i ? "," : "", entries[i].index, entries[i].sub,
                       static_cast<int>(entries[i].bits));
  return out;
}

PdoMappingReader::PdoMappingReader(SdoClient& sdo, bool receive, int k)
    : sdo_(sdo),
      comm_(static_cast<uint16_t>((receive ? 0x1400 : 0x1800) + k - 1)),
      map_(static_cast<uint16_t>((receive ? 0x1600 : 0x1A00) + k - 1)) {
  CheckK(k);
}

void PdoMappingReader::Read(uint16_t index, uint8_t sub, std::function<void(const SdoResult&)> then) {
  sdo_.Upload(index, sub, [this, alive = std::weak_ptr<int>(alive_), then = std::move(then)](const SdoResult& r) {
    if (alive.expired()) return;
    then(r);
  });
}

void PdoMappingReader::Start() {
  if (started_) return;
  started_ = true;
  Read(comm_, 1, [this](const SdoResult& r) {
    auto v = r.ok() ? SdoValueU32(r.data, 4) : std::nullopt;
    if (!v) {
      error_ = r.ok() ? std::make_exception_ptr(SdoAbortError(sdo_.node(), comm_, 1, sdo_abort::kTypeLength, true))
                      : r.error;
      done_ = true;
      return;
    }
    layout_.cob_id = *v;
    Read(comm_, 2, [this](const SdoResult& r2) {
      auto t = r2.ok() ? SdoValueU32(r2.data, 1) : std::nullopt;
      layout_.transmission_type = t ? static_cast<uint8_t>(*t) : 255;
      Read(map_, 0, [this](const SdoResult& r3) {
        auto n = r3.ok() ? SdoValueU32(r3.data, 1) : std::nullopt;
        if (!n || *n > 64) {
          error_ = r3.ok() ? std::make_exception_ptr(SdoAbortError(sdo_.node(), map_, 0, sdo_abort::kTypeLength, true))
                           : r3.error;
          done_ = true;
          return;
        }
        MapEntry(1, static_cast<uint8_t>(*n));
      });
    });
  });
}

void PdoMappingReader::MapEntry(uint8_t i, uint8_t n) {
  if (i > n) {
    done_ = true;
    return;
  }
  Read(map_, i, [this, i, n](const SdoResult& r) {
    auto v = r.ok() ? SdoValueU32(r.data, 4) : std::nullopt;
    if (!v) {
      error_ = r.ok() ? std::make_exception_ptr(SdoAbortError(sdo_.node(), map_, i, sdo_abort::kTypeLength, true))
                      : r.error;
      done_ = true;
      return;
    }
    layout_.entries.push_back(
        PdoEntry{static_cast<uint16_t>(*v >> 16), static_cast<uint8_t>(*v >> 8), static_cast<uint8_t>(*v)});
    MapEntry(static_cast<uint8_t>(i + 1), n);
  });
}

}  // namespace ngarig::fw
