// The simulated drive's object dictionary: entries, typed reads and writes with the CiA 301
// abort codes, and the PDO communication / mapping rules (CiA 301 7.5.2.35-7.5.2.38).
#include <cmath>
#include <limits>

#include "sim_drive_impl.h"

namespace ngarig::sim {
namespace {

constexpr uint32_t Key(uint16_t index, uint8_t sub) { return (static_cast<uint32_t>(index) << 8) | sub; }

int64_t TypeMin(OdType t) {
  switch (t) {
    case OdType::kI8: return std::numeric_limits<int8_t>::min();
    case OdType::kI16: return std::numeric_limits<int16_t>::min();
    case OdType::kI32: return std::numeric_limits<int32_t>::min();
    default: return 0;
  }
}
int64_t TypeMax(OdType t) {
  switch (t) {
    case OdType::kU8: return 0xFF;
    case OdType::kI8: return std::numeric_limits<int8_t>::max();
    case OdType::kU16: return 0xFFFF;
    case OdType::kI16: return std::numeric_limits<int16_t>::max();
    case OdType::kU32: return 0xFFFFFFFFll;
    case OdType::kI32: return std::numeric_limits<int32_t>::max();
    case OdType::kString: return 0;
  }
  return 0;
}

// CAN ids a PDO may not use (CiA 301 table "restricted CAN-IDs").
bool RestrictedCanId(uint32_t id) {
  return id == 0 || (id >= 0x001 && id <= 0x07F) || (id >= 0x101 && id <= 0x180) || (id >= 0x581 && id <= 0x5FF) ||
         (id >= 0x601 && id <= 0x67F) || (id >= 0x6E0 && id <= 0x6FF) || (id >= 0x701 && id <= 0x77F) ||
         (id >= 0x780 && id <= 0x7FF);
}

int32_t RoundCounts(double x) { return static_cast<int32_t>(static_cast<int64_t>(std::llround(x))); }

}  // namespace

size_t OdTypeSize(OdType t) {
  switch (t) {
    case OdType::kU8:
    case OdType::kI8: return 1;
    case OdType::kU16:
    case OdType::kI16: return 2;
    case OdType::kU32:
    case OdType::kI32: return 4;
    case OdType::kString: return 0;
  }
  return 0;
}

bool OdTypeSigned(OdType t) { return t == OdType::kI8 || t == OdType::kI16 || t == OdType::kI32; }

void SimDrive::Impl::BuildDictionary(bool comm_only) {
  if (comm_only)
    od_.erase(od_.begin(), od_.lower_bound(Key(0x2000, 0)));
  else
    od_.clear();

  auto add = [&](uint16_t index, uint8_t sub, OdType type, OdAccess access, int64_t value) -> OdEntry* {
    if (comm_only && index >= 0x2000) return nullptr;
    OdEntry e;
    e.type = type;
    e.access = access;
    e.value = value;
    e.min = TypeMin(type);
    e.max = TypeMax(type);
    return &(od_[Key(index, sub)] = std::move(e));
  };
  auto add_string = [&](uint16_t index, const std::string& text) {
    if (OdEntry* e = add(index, 0, OdType::kString, OdAccess::kConst, 0)) e->text = text;
  };
  auto ms = [](std::chrono::milliseconds d) { return static_cast<int64_t>(d.count()); };

  // ---- communication profile area (CiA 301)
  add(0x1000, 0, OdType::kU32, OdAccess::kConst, 0x00020192);  // device type: CiA 402, servo (bit 17)
  if (OdEntry* e = add(0x1001, 0, OdType::kU8, OdAccess::kRo, 0)) {
    e->get = [this] { return static_cast<int64_t>(ErrorRegister()); };
    e->tx_map = true;
  }
  if (OdEntry* e = add(0x1003, 0, OdType::kU8, OdAccess::kRw, 0)) {  // pre-defined error field
    e->get = [this] { return static_cast<int64_t>(history_.size()); };
    e->check = [](int64_t v) { return v == 0 ? 0u : abort_code::kValue; };  // only 0 (clear) may be written
    e->on_write = [this](int64_t) { history_.clear(); };
  }
  for (uint8_t i = 1; i <= 8; ++i) {
    if (OdEntry* e = add(0x1003, i, OdType::kU32, OdAccess::kRo, 0)) {
      e->get = [this, i] { return i <= history_.size() ? static_cast<int64_t>(history_[i - 1]) : 0; };
      e->can_read = [this, i] { return i <= history_.size() ? 0u : abort_code::kNoData; };
    }
  }
  add_string(0x1008, opt_.device_name);
  add_string(0x1009, "sim-1");
  add_string(0x100A, "ngarig-sim 1.0");
  add(0x1014, 0, OdType::kU32, OdAccess::kRo, 0x80 + node_);
  const SimDriveProfile profile = opt_.profile;
  const bool supervision = profile != SimDriveProfile::kNoSupervision;
  const bool fixed_pdo = profile == SimDriveProfile::kFixedPdo;
  const OdAccess pdo_access = fixed_pdo ? OdAccess::kRo : OdAccess::kRw;
  if (supervision) {
    // Consumer heartbeat time (CiA 301): node id in bits 16..23, time in ms in bits 0..15; 0 = unused.
    add(0x1016, 0, OdType::kU8, OdAccess::kConst, 4);
    for (uint8_t k = 1; k <= 4; ++k)
      if (OdEntry* e = add(0x1016, k, OdType::kU32, OdAccess::kRw, 0)) {
        e->check = [this, k](int64_t v64) -> uint32_t {
          const auto v = static_cast<uint32_t>(v64);
          if (v & 0xFF000000u) return abort_code::kValue;  // reserved bits
          const uint32_t id = (v >> 16) & 0xFF;
          if (id == 0 || id > 127 || (v & 0xFFFF) == 0) return 0;  // an unused entry
          for (uint8_t j = 1; j <= 4; ++j) {  // one entry per node (CiA 301)
            if (j == k) continue;
            const auto o = static_cast<uint32_t>(Value(0x1016, j));
            if (((o >> 16) & 0xFF) == id && (o & 0xFFFF) != 0) return abort_code::kIncompatible;
          }
          return 0;
        };
        e->on_write = [this, k](int64_t) { consumers_[k] = Consumer{}; };
      }
  }
  if (OdEntry* e = add(0x1017, 0, OdType::kU16, OdAccess::kRw,
                       profile == SimDriveProfile::kHeartbeatOff ? 0 : ms(opt_.heartbeat_period)))
    e->on_write = [this](int64_t) { RestartHeartbeat(); };
  add(0x1018, 0, OdType::kU8, OdAccess::kConst, 4);
  add(0x1018, 1, OdType::kU32, OdAccess::kRo, 0x4E475247);  // vendor id "NGRG" (not a CiA-assigned id)
  add(0x1018, 2, OdType::kU32, OdAccess::kRo, 0x00000402);  // product code
  add(0x1018, 3, OdType::kU32, OdAccess::kRo, 0x00010000);  // revision 1.0
  add(0x1018, 4, OdType::kU32, OdAccess::kRo, 0x00000001);  // serial number
  if (supervision) {
    // Error behaviour: sub 1 = communication error (heartbeat loss): 0 pre-operational (from
    // operational), 1 no state change, 2 stopped.
    add(0x1029, 0, OdType::kU8, OdAccess::kConst, 1);
    if (OdEntry* e = add(0x1029, 1, OdType::kU8, OdAccess::kRw, 0))
      e->check = [](int64_t v) { return v <= 2 ? 0u : abort_code::kValue; };
  }

  // RPDO1 communication + mapping.
  add(0x1400, 0, OdType::kU8, OdAccess::kConst, 2);
  if (OdEntry* e = add(0x1400, 1, OdType::kU32, pdo_access, 0x200 + node_))
    e->check = [this](int64_t v) { return CheckPdoCobId(0x1400, v); };
  if (OdEntry* e = add(0x1400, 2, OdType::kU8, pdo_access, 0xFF))
    e->check = [](int64_t v) { return (v == 0xFE || v == 0xFF) ? 0u : abort_code::kValue; };
  if (OdEntry* e = add(0x1600, 0, OdType::kU8, pdo_access, 2))
    e->check = [this](int64_t v) { return CheckMappingCount(0x1600, v); };
  const uint32_t rx_default[8] = {0x60400010, 0x607A0020, 0, 0, 0, 0, 0, 0};
  for (uint8_t i = 1; i <= 8; ++i)
    if (OdEntry* e = add(0x1600, i, OdType::kU32, pdo_access, rx_default[i - 1]))
      e->check = [this](int64_t v) { return CheckMappingEntry(0x1600, v); };

  // TPDO1 communication + mapping (sub 4 is reserved and does not exist).
  add(0x1800, 0, OdType::kU8, OdAccess::kConst, 5);
  if (OdEntry* e = add(0x1800, 1, OdType::kU32, pdo_access, 0x180 + node_)) {
    e->check = [this](int64_t v) { return CheckPdoCobId(0x1800, v); };
    e->on_write = [this](int64_t) { tpdo_last_time_ = -1; };  // a (re)created PDO starts afresh
  }
  if (OdEntry* e = add(0x1800, 2, OdType::kU8, pdo_access, 0xFF))
    e->check = [](int64_t v) { return (v == 0xFE || v == 0xFF) ? 0u : abort_code::kValue; };
  if (OdEntry* e = add(0x1800, 3, OdType::kU16, pdo_access, opt_.tpdo_inhibit.count() / 100))
    e->check = [this](int64_t) { return PdoValid(0x1800) ? abort_code::kDeviceState : 0u; };
  add(0x1800, 5, OdType::kU16, pdo_access, ms(opt_.tpdo_event_timer));
  // The fixed-PDO profile's TPDO1 carries the mode display between statusword and position (as
  // some drives ship it): a master must decode by the mapping, not by a fixed layout.
  const uint32_t tx_default[8] = {0x60410010, fixed_pdo ? 0x60610008u : 0x60640020u, fixed_pdo ? 0x60640020u : 0u,
                                  0, 0, 0, 0, 0};
  if (OdEntry* e = add(0x1A00, 0, OdType::kU8, pdo_access, fixed_pdo ? 3 : 2))
    e->check = [this](int64_t v) { return CheckMappingCount(0x1A00, v); };
  for (uint8_t i = 1; i <= 8; ++i)
    if (OdEntry* e = add(0x1A00, i, OdType::kU32, pdo_access, tx_default[i - 1]))
      e->check = [this](int64_t v) { return CheckMappingEntry(0x1A00, v); };

  // ---- manufacturer area: simulator controls
  if (OdEntry* e = add(0x2000, 0, OdType::kU16, OdAccess::kWo, 0)) {  // raise a fault with this EMCY code now
    e->min = 1;
    e->on_write = [this](int64_t v) { RaiseFault(static_cast<uint16_t>(v), "raised through object 0x2000"); };
  }

  // ---- device profile area (CiA 402)
  if (OdEntry* e = add(0x6040, 0, OdType::kU16, OdAccess::kRw, 0)) {
    e->rx_map = true;
    e->on_write = [this](int64_t v) { HandleControlword(static_cast<uint16_t>(v)); };
  }
  if (OdEntry* e = add(0x6041, 0, OdType::kU16, OdAccess::kRo, 0)) {
    e->get = [this] { return static_cast<int64_t>(Statusword()); };
    e->tx_map = true;
  }
  const bool homing = profile != SimDriveProfile::kNoHoming;
  if (supervision)  // abort connection option code (CiA 402): 0 none, 1 fault, 2 disable voltage, 3 quick stop
    if (OdEntry* e = add(0x6007, 0, OdType::kI16, OdAccess::kRw, 1))
      e->check = [](int64_t v) { return v <= 3 ? 0u : abort_code::kValue; };
  if (OdEntry* e = add(0x6060, 0, OdType::kI8, OdAccess::kRw, 0)) {
    e->rx_map = true;
    e->check = [homing](int64_t v) { return (v == 0 || v == 1 || (homing && v == 6)) ? 0u : abort_code::kValue; };
    e->on_write = [this](int64_t v) { SetMode(static_cast<int8_t>(v)); };
  }
  if (OdEntry* e = add(0x6061, 0, OdType::kI8, OdAccess::kRo, 0)) {
    e->get = [this] { return static_cast<int64_t>(mode_); };
    e->tx_map = true;
  }
  if (OdEntry* e = add(0x6062, 0, OdType::kI32, OdAccess::kRo, 0)) {
    e->get = [this] { return static_cast<int64_t>(RoundCounts(pd_)); };
    e->tx_map = true;
  }
  if (OdEntry* e = add(0x6064, 0, OdType::kI32, OdAccess::kRo, 0)) {
    e->get = [this] { return static_cast<int64_t>(RoundCounts(x_)); };
    e->tx_map = true;
  }
  add(0x6065, 0, OdType::kU32, OdAccess::kRw, std::llround(opt_.following_error_window_counts));
  add(0x6066, 0, OdType::kU16, OdAccess::kRw, ms(opt_.following_error_timeout));
  const bool optional_pp = profile != SimDriveProfile::kNoOptionalPpObjects;
  if (optional_pp) {
    add(0x6067, 0, OdType::kU32, OdAccess::kRw, opt_.position_window_counts);
    add(0x6068, 0, OdType::kU16, OdAccess::kRw, ms(opt_.position_window_time));
  }
  if (OdEntry* e = add(0x606C, 0, OdType::kI32, OdAccess::kRo, 0)) {
    e->get = [this] { return static_cast<int64_t>(RoundCounts(v_)); };
    e->tx_map = true;
  }
  if (OdEntry* e = add(0x607A, 0, OdType::kI32, OdAccess::kRw, 0)) e->rx_map = true;
  add(0x607C, 0, OdType::kI32, OdAccess::kRw, 0);  // home offset
  if (OdEntry* e = add(0x607F, 0, OdType::kU32, OdAccess::kRw, std::llround(opt_.max_velocity_counts_s))) {
    e->min = 1;
    e->max = static_cast<int64_t>(std::floor(opt_.max_velocity_counts_s));
  }
  for (auto [index, value] : {std::pair<uint16_t, uint32_t>{0x6081, opt_.profile_velocity_counts_s},
                              {0x6083, opt_.profile_accel_counts_s2},
                              {0x6084, opt_.profile_decel_counts_s2},
                              {0x6085, opt_.quick_stop_decel_counts_s2}}) {
    if (index == 0x6084 && !optional_pp) continue;
    if (OdEntry* e = add(index, 0, OdType::kU32, OdAccess::kRw, value)) {
      e->min = 1;
      e->rx_map = index != 0x6085;
    }
  }
  if (homing)
    if (OdEntry* e = add(0x6098, 0, OdType::kI8, OdAccess::kRw, 35))
      e->check = [](int64_t v) { return (v == 35 || v == 37) ? 0u : abort_code::kValue; };
  if (OdEntry* e = add(0x60F4, 0, OdType::kI32, OdAccess::kRo, 0)) {
    e->get = [this] { return static_cast<int64_t>(RoundCounts(pd_ - x_)); };
    e->tx_map = true;
  }
  // supported drive modes: pp (bit 0), homing (bit 5)
  add(0x6502, 0, OdType::kU32, OdAccess::kRo, homing ? 0x21 : 0x01);
}

OdEntry* SimDrive::Impl::Find(uint16_t index, uint8_t sub) {
  auto it = od_.find(Key(index, sub));
  return it == od_.end() ? nullptr : &it->second;
}
const OdEntry* SimDrive::Impl::Find(uint16_t index, uint8_t sub) const {
  auto it = od_.find(Key(index, sub));
  return it == od_.end() ? nullptr : &it->second;
}
bool SimDrive::Impl::HasIndex(uint16_t index) const {
  auto it = od_.lower_bound(Key(index, 0));
  return it != od_.end() && (it->first >> 8) == index;
}
int64_t SimDrive::Impl::EntryValue(const OdEntry& e) const { return e.get ? e.get() : e.value; }
int64_t SimDrive::Impl::Value(uint16_t index, uint8_t sub) const {
  const OdEntry* e = Find(index, sub);
  return e ? EntryValue(*e) : 0;
}

uint32_t SimDrive::Impl::FixedSize(uint16_t index, uint8_t sub) const {
  const OdEntry* e = Find(index, sub);
  return e ? static_cast<uint32_t>(OdTypeSize(e->type)) : 0;
}

uint32_t SimDrive::Impl::Read(uint16_t index, uint8_t sub, std::vector<uint8_t>* out) const {
  if (!HasIndex(index)) return abort_code::kNoObject;
  const OdEntry* e = Find(index, sub);
  if (!e) return abort_code::kNoSub;
  if (e->access == OdAccess::kWo) return abort_code::kWriteOnly;
  if (e->can_read)
    if (uint32_t c = e->can_read()) return c;
  out->clear();
  if (e->type == OdType::kString) {
    out->assign(e->text.begin(), e->text.end());
    return 0;
  }
  const uint64_t v = static_cast<uint64_t>(EntryValue(*e));
  for (size_t i = 0; i < OdTypeSize(e->type); ++i) out->push_back(static_cast<uint8_t>(v >> (8 * i)));
  return 0;
}

uint32_t SimDrive::Impl::Write(uint16_t index, uint8_t sub, const uint8_t* data, size_t n) {
  if (!HasIndex(index)) return abort_code::kNoObject;
  OdEntry* e = Find(index, sub);
  if (!e) return abort_code::kNoSub;
  if (e->access == OdAccess::kRo || e->access == OdAccess::kConst) return abort_code::kReadOnly;
  const size_t size = OdTypeSize(e->type);
  if (e->type == OdType::kString) return abort_code::kReadOnly;  // no writable strings
  if (n > size) return abort_code::kLengthHigh;
  if (n < size) return abort_code::kLengthLow;
  uint64_t u = 0;
  for (size_t i = 0; i < size; ++i) u |= static_cast<uint64_t>(data[i]) << (8 * i);
  int64_t v = static_cast<int64_t>(u);
  if (OdTypeSigned(e->type)) {
    const int shift = static_cast<int>(64 - 8 * size);
    v = static_cast<int64_t>(u << shift) >> shift;  // sign-extend
  }
  return WriteValue(*e, v);
}

uint32_t SimDrive::Impl::WriteValue(OdEntry& e, int64_t v) {
  if (v > e.max) return abort_code::kValueHigh;
  if (v < e.min) return abort_code::kValueLow;
  if (e.check)
    if (uint32_t c = e.check(v)) return c;
  e.value = v;
  if (e.on_write) e.on_write(v);
  return 0;
}

bool SimDrive::Impl::PdoValid(uint16_t comm_index) const { return (Value(comm_index, 1) & 0x80000000) == 0; }

uint32_t SimDrive::Impl::CheckPdoCobId(uint16_t comm_index, int64_t v64) const {
  const uint32_t v = static_cast<uint32_t>(v64);
  const uint32_t current = static_cast<uint32_t>(Value(comm_index, 1));
  if (v & 0x20000000) return abort_code::kValue;      // 29-bit ids are not supported
  if (v & 0x1FFFF800) return abort_code::kValue;      // bits 11..28 must be 0 for an 11-bit id
  if (RestrictedCanId(v & 0x7FF)) return abort_code::kValue;
  // While the PDO exists (bit 31 = 0) only bit 31 may change (CiA 301: destroy it first).
  if ((current & 0x80000000) == 0 && ((v ^ current) & 0x7FFFFFFF) != 0) return abort_code::kValue;
  return 0;
}

uint32_t SimDrive::Impl::ValidateMapping(bool rx, uint32_t entry, size_t* bits) const {
  const uint16_t index = static_cast<uint16_t>(entry >> 16);
  const uint8_t sub = static_cast<uint8_t>(entry >> 8);
  const uint8_t len = static_cast<uint8_t>(entry);
  if (!HasIndex(index)) return abort_code::kNoObject;
  const OdEntry* e = Find(index, sub);
  if (!e) return abort_code::kNoSub;
  if (rx ? !e->rx_map : !e->tx_map) return abort_code::kNotMappable;
  if (len != 8 * OdTypeSize(e->type)) return abort_code::kNotMappable;  // whole objects only
  *bits = len;
  return 0;
}

uint32_t SimDrive::Impl::CheckMappingCount(uint16_t map_index, int64_t v) const {
  const uint16_t comm_index = static_cast<uint16_t>(map_index - 0x200);
  if (PdoValid(comm_index)) return abort_code::kDeviceState;  // destroy the PDO first (COB-ID bit 31)
  if (v > 8) return abort_code::kValueHigh;
  size_t total = 0;
  for (int i = 1; i <= v; ++i) {
    size_t bits = 0;
    if (uint32_t c = ValidateMapping(map_index == 0x1600, static_cast<uint32_t>(Value(map_index, static_cast<uint8_t>(i))), &bits))
      return c;
    total += bits;
  }
  if (total > 64) return abort_code::kPdoLength;
  return 0;
}

uint32_t SimDrive::Impl::CheckMappingEntry(uint16_t map_index, int64_t v) const {
  const uint16_t comm_index = static_cast<uint16_t>(map_index - 0x200);
  if (PdoValid(comm_index)) return abort_code::kDeviceState;
  if (Value(map_index, 0) != 0) return abort_code::kUnsupported;  // disable the mapping first (sub 0 = 0)
  if (v == 0) return 0;                                           // an empty entry
  size_t bits = 0;
  return ValidateMapping(map_index == 0x1600, static_cast<uint32_t>(v), &bits);
}

}  // namespace ngarig::sim
