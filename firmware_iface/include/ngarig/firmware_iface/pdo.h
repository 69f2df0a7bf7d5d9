#pragma once
// PDO configuration by the CiA 301 procedure, as a list of SDO writes run in order:
//   1. disable the PDO: COB-ID (0x1400+k / 0x1800+k sub 1) with bit 31 set
//   2. transmission type (sub 2; 255 = asynchronous / event-driven), for TPDOs inhibit time
//      (sub 3, 100 us units) and event timer (sub 5, ms) — those two are optional (a drive
//      without them aborts and the sequence goes on)
//   3. clear the mapping (0x1600+k / 0x1A00+k sub 0 = 0)
//   4. write the entries (sub 1.. = index << 16 | sub << 8 | bits, e.g. 0x60400010)
//   5. set the number of entries (sub 0 = n)
//   6. enable the PDO: COB-ID without bit 31
#include <cstdint>
#include <exception>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "ngarig/firmware_iface/sdo_client.h"

namespace ngarig::fw {

struct PdoEntry {
  uint16_t index = 0;
  uint8_t sub = 0;
  uint8_t bits = 0;  // 8, 16 or 32
  uint32_t Encode() const { return (static_cast<uint32_t>(index) << 16) | (static_cast<uint32_t>(sub) << 8) | bits; }
};

struct SdoWrite {
  uint16_t index = 0;
  uint8_t sub = 0;
  std::vector<uint8_t> data;
  bool optional = false;  // an abort of this write is logged and skipped
  std::string what;       // "RPDO1 COB-ID (disable)"
};

// Default COB-ID of PDO k (1..4) for node n: TPDOk 0x180 + 0x100 (k-1) + n, RPDOk 0x200 + ...
uint32_t DefaultTpdoCobId(int k, uint8_t node);
uint32_t DefaultRpdoCobId(int k, uint8_t node);

// The writes that map RPDO k (master -> drive) to `entries`.
std::vector<SdoWrite> RpdoMappingWrites(uint8_t node, int k, const std::vector<PdoEntry>& entries,
                                        uint8_t transmission_type = 255);
// The writes that map TPDO k (drive -> master) to `entries`.
std::vector<SdoWrite> TpdoMappingWrites(uint8_t node, int k, const std::vector<PdoEntry>& entries,
                                        uint8_t transmission_type = 255, uint16_t inhibit_100us = 10,
                                        uint16_t event_timer_ms = 50);

// Runs a list of SDO writes one after another through an SdoClient (non-blocking: Start() queues
// the first; each completion queues the next). Stops at the first abort of a non-optional write
// (or at any timeout) with that error.
class SdoWriteSequence {
 public:
  SdoWriteSequence(SdoClient& sdo, std::vector<SdoWrite> writes);
  ~SdoWriteSequence();
  SdoWriteSequence(const SdoWriteSequence&) = delete;
  SdoWriteSequence& operator=(const SdoWriteSequence&) = delete;
  void Start();
  bool started() const { return started_; }
  bool done() const { return done_; }
  bool failed() const { return static_cast<bool>(error_); }
  std::exception_ptr error() const { return error_; }
  // The write that failed (when failed()).
  std::optional<SdoWrite> failed_write() const;
  // Aborted optional writes, as text.
  const std::vector<std::string>& warnings() const { return warnings_; }
  size_t completed_writes() const { return next_; }

 private:
  void Issue();
  SdoClient& sdo_;
  std::vector<SdoWrite> writes_;
  size_t next_ = 0;
  bool started_ = false;
  bool done_ = false;
  std::exception_ptr error_;
  std::vector<std::string> warnings_;
  // Callbacks still queued in the SDO client hold a weak reference: they do nothing once the
  // sequence is gone.
  std::shared_ptr<int> alive_ = std::make_shared<int>(0);
};

// A PDO as the drive has it: communication parameters and mapping.
struct PdoLayout {
  uint32_t cob_id = 0;           // sub 1 as read (bit 31 set: the PDO does not exist / is disabled)
  uint8_t transmission_type = 255;
  std::vector<PdoEntry> entries;
  bool valid() const { return (cob_id & 0x80000000u) == 0 && (cob_id & 0x20000000u) == 0; }
  uint32_t can_id() const { return cob_id & 0x7FFu; }
  // Byte offset of index:sub in the frame (whole bytes only), or -1 when it is not mapped.
  int Offset(uint16_t index, uint8_t sub) const;
  size_t Bytes() const;  // the frame's length (bits / 8)
  std::string Describe() const;  // "0x181, type 255: 0x6041:00 (16 bit), 0x6064:00 (32 bit)"
};

// Reads PDO k's communication parameters (sub 1 COB-ID, sub 2 transmission type) and mapping
// (sub 0 = n, then subs 1..n) by SDO, one read after another (non-blocking like
// SdoWriteSequence). A missing transmission type is taken as 255.
class PdoMappingReader {
 public:
  PdoMappingReader(SdoClient& sdo, bool receive, int k);
  void Start();
  bool started() const { return started_; }
  bool done() const { return done_; }
  bool failed() const { return static_cast<bool>(error_); }
  std::exception_ptr error() const { return error_; }
  const PdoLayout& layout() const { return layout_; }

 private:
  void Read(uint16_t index, uint8_t sub, std::function<void(const SdoResult&)> then);
  void MapEntry(uint8_t i, uint8_t n);
  SdoClient& sdo_;
  uint16_t comm_, map_;
  bool started_ = false, done_ = false;
  std::exception_ptr error_;
  PdoLayout layout_;
  std::shared_ptr<int> alive_ = std::make_shared<int>(0);
};

}  // namespace ngarig::fw
