#pragma once
// CiA 301 SDO client (expedited and segmented upload/download) for one server node.
//
// Non-blocking: requests are queued and run one at a time. A queued request is sent at the next
// Step(); responses arrive through OnFrame(), which sends the next segment at once; timeouts are
// checked in Step(now). Each request ends exactly once, by calling its callback with the data
// (uploads) or with an error:
//   - SdoAbortError: the drive aborted (all CiA 301 abort codes decoded into text), or this client
//     aborted because the drive broke the protocol (toggle bit 0x05030000, command specifier
//     0x05040001, size mismatch 0x06070010);
//   - SdoTimeoutError: no response within Options::timeout, `retries` + 1 times; after each
//     silent attempt the client sends abort 0x05040000 and (while retries remain) starts the
//     same request again from its initiate frame. Every object ngarig writes is idempotent (the
//     same value written twice has the effect of one write), so a write is retried too.
//   - CanOperationError: the request frame could not be sent (bus-off, interface down); the
//     error of the bus is passed on, nothing is thrown out of Step()/OnFrame().
#include <chrono>
#include <cstdint>
#include <deque>
#include <exception>
#include <functional>
#include <optional>
#include <vector>

#include "ngarig/firmware_iface/canopen.h"

namespace ngarig::fw {

// SDO abort codes of CiA 301 (v4.2, table 22).
namespace sdo_abort {
constexpr uint32_t kToggleBit = 0x05030000;
constexpr uint32_t kTimeout = 0x05040000;
constexpr uint32_t kCommandSpecifier = 0x05040001;
constexpr uint32_t kBlockSize = 0x05040002;
constexpr uint32_t kSequenceNumber = 0x05040003;
constexpr uint32_t kCrc = 0x05040004;
constexpr uint32_t kOutOfMemory = 0x05040005;
constexpr uint32_t kUnsupportedAccess = 0x06010000;
constexpr uint32_t kWriteOnly = 0x06010001;
constexpr uint32_t kReadOnly = 0x06010002;
constexpr uint32_t kNoObject = 0x06020000;
constexpr uint32_t kCannotMap = 0x06040041;
constexpr uint32_t kPdoLength = 0x06040042;
constexpr uint32_t kParameterIncompatible = 0x06040043;
constexpr uint32_t kInternalIncompatible = 0x06040047;
constexpr uint32_t kHardware = 0x06060000;
constexpr uint32_t kTypeLength = 0x06070010;
constexpr uint32_t kTypeLengthHigh = 0x06070012;
constexpr uint32_t kTypeLengthLow = 0x06070013;
constexpr uint32_t kNoSubindex = 0x06090011;
constexpr uint32_t kInvalidValue = 0x06090030;
constexpr uint32_t kValueTooHigh = 0x06090031;
constexpr uint32_t kValueTooLow = 0x06090032;
constexpr uint32_t kMaxBelowMin = 0x06090036;
constexpr uint32_t kResourceNotAvailable = 0x060A0023;
constexpr uint32_t kGeneral = 0x08000000;
constexpr uint32_t kCannotStore = 0x08000020;
constexpr uint32_t kLocalControl = 0x08000021;
constexpr uint32_t kDeviceState = 0x08000022;
constexpr uint32_t kNoDictionary = 0x08000023;
constexpr uint32_t kNoData = 0x08000024;
// Every code above, in order (for tests and documentation).
const std::vector<uint32_t>& AllCodes();
}  // namespace sdo_abort

struct SdoOptions {
  std::chrono::nanoseconds timeout = std::chrono::milliseconds(300);  // per response; default 300 ms
  int retries = 1;                 // attempts after a timed-out one, 0..10; default 1
  size_t max_upload_bytes = 4096;  // larger segmented uploads are aborted (0x05040005 out of memory)
  size_t max_queue = 256;          // queued requests before Upload/Download throw
  void Check() const;
};

struct SdoResult {
  std::vector<uint8_t> data;  // uploaded bytes (empty for downloads)
  std::exception_ptr error;   // set when the transfer failed (SdoAbortError, SdoTimeoutError)
  bool ok() const { return !error; }
};
using SdoCallback = std::function<void(const SdoResult&)>;

class SdoClient {
 public:
  SdoClient(uint8_t node, SendFn send, SdoOptions options = {});

  // Queue an upload (read) of index:sub; the callback gets the bytes the server sent.
  void Upload(uint16_t index, uint8_t sub, SdoCallback done);
  // Queue a download (write) of `data` (1..4 bytes: expedited; more: segmented).
  void Download(uint16_t index, uint8_t sub, std::vector<uint8_t> data, SdoCallback done);

  // Takes SDO responses (0x580+n); returns true when the frame was this client's.
  bool OnFrame(const CanFrame& f);
  void Step(std::chrono::nanoseconds now);

  // Drops every queued request and the one in flight (sending abort `code` for it) without
  // calling their callbacks. For emergency stops that must not wait behind a queue.
  void CancelAll(uint32_t code = sdo_abort::kGeneral);

  bool idle() const { return !active_ && queue_.empty(); }
  size_t pending() const { return queue_.size() + (active_ ? 1 : 0); }
  uint8_t node() const { return node_; }
  const SdoOptions& options() const { return options_; }
  void set_timeout(std::chrono::nanoseconds t);
  // Timed-out attempts retried so far (for diagnostics).
  uint64_t retried() const { return retried_; }
  // Completed transfers (for statistics).
  uint64_t completed() const { return completed_; }

 private:
  struct Request {
    bool download = false;
    uint16_t index = 0;
    uint8_t sub = 0;
    std::vector<uint8_t> data;  // download payload or upload accumulator
    SdoCallback done;
    int attempt = 0;  // 0 = the first
  };
  enum class Phase { kInitiate, kSegment };

  void Start(std::chrono::nanoseconds now);
  void Initiate(std::chrono::nanoseconds now);  // (re)sends the active request's first frame
  // False (and the active request finished with the bus's error) when the frame could not be sent.
  bool SendRequestFrame(const uint8_t (&b)[8]);
  void SendAbort(uint16_t index, uint8_t sub, uint32_t code);
  void SendDownloadSegment();
  void SendUploadSegmentRequest();
  void Finish(std::exception_ptr error);
  void FailByClient(uint32_t code);
  void Rearm();

  uint8_t node_;
  SendFn send_;
  SdoOptions options_;
  std::deque<Request> queue_;
  std::optional<Request> active_;
  Phase phase_ = Phase::kInitiate;
  bool toggle_ = false;
  size_t offset_ = 0;                // download: bytes sent so far
  std::optional<size_t> expected_;   // upload: size announced by the server
  std::chrono::nanoseconds last_now_{0};
  std::chrono::nanoseconds deadline_{0};
  bool have_now_ = false;
  uint64_t completed_ = 0;
  uint64_t retried_ = 0;
};

// Value helpers for the common object types (little endian).
std::vector<uint8_t> SdoBytesU8(uint8_t v);
std::vector<uint8_t> SdoBytesU16(uint16_t v);
std::vector<uint8_t> SdoBytesU32(uint32_t v);
std::vector<uint8_t> SdoBytesI8(int8_t v);
std::vector<uint8_t> SdoBytesI32(int32_t v);
// An unsigned little-endian value of 1..4 bytes; nullopt when the size is not `expected_size`
// (0 accepts any of 1..4).
std::optional<uint32_t> SdoValueU32(const std::vector<uint8_t>& data, size_t expected_size = 0);

}  // namespace ngarig::fw
