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

}  // namespace ngarig::fw
