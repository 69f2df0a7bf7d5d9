#include "ngarig/firmware_iface/sdo_client.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <utility>

#include "ngarig/firmware_iface/canopen_error.h"
#include "ngarig/firmware_iface/error.h"
#include "ngarig/util/units.h"

namespace ngarig::fw {

// Command specifiers (CiA 301 7.2.4.3): client ccs / server scs in bits 7..5 of byte 0.
namespace {
constexpr uint8_t kCcsDownloadSegment = 0;
constexpr uint8_t kCcsInitiateDownload = 1;
constexpr uint8_t kCcsInitiateUpload = 2;
constexpr uint8_t kCcsUploadSegment = 3;
constexpr uint8_t kCsAbort = 4;
constexpr uint8_t kScsUploadSegment = 0;
constexpr uint8_t kScsDownloadSegment = 1;
constexpr uint8_t kScsInitiateUpload = 2;
constexpr uint8_t kScsInitiateDownload = 3;

}  // namespace

void SdoOptions::Check() const {
  if (timeout < std::chrono::milliseconds(1) || timeout > std::chrono::seconds(60))
    throw InputError(fmt::format("SDO options: timeout must be in 1 ms..60 s, got {} ms", util::WholeMs(timeout)));
  if (max_upload_bytes < 4 || max_upload_bytes > (1u << 24))
    throw InputError("SDO options: max_upload_bytes must be in 4..16777216");
  if (max_queue < 1) throw InputError("SDO options: max_queue must be at least 1");
  if (retries < 0 || retries > 10) throw InputError(fmt::format("SDO options: retries must be in 0..10, got {}", retries));
}

SdoClient::SdoClient(uint8_t node, SendFn send, SdoOptions options)
    : node_(node), send_(std::move(send)), options_(options) {
  CheckNodeId(node, "SDO client");
  options_.Check();
  if (!send_) throw InputError("SDO client: no send function");
}

void SdoClient::set_timeout(std::chrono::nanoseconds t) {
  SdoOptions o = options_;
  o.timeout = t;
  o.Check();
  options_ = o;
}

void SdoClient::Upload(uint16_t index, uint8_t sub, SdoCallback done) {
  if (queue_.size() >= options_.max_queue) throw InputError("SDO client: request queue full");
  Request r;
  r.download = false;
  r.index = index;
  r.sub = sub;
  r.done = std::move(done);
  queue_.push_back(std::move(r));
}

void SdoClient::Download(uint16_t index, uint8_t sub, std::vector<uint8_t> data, SdoCallback done) {
  if (data.empty()) throw InputError(fmt::format("SDO download of 0x{:04X}:{:02X}: no data", index, sub));
  if (data.size() > 0xFFFFFFu) throw InputError("SDO download: too much data");
  if (queue_.size() >= options_.max_queue) throw InputError("SDO client: request queue full");
  Request r;
  r.download = true;
  r.index = index;
  r.sub = sub;
  r.data = std::move(data);
  r.done = std::move(done);
  queue_.push_back(std::move(r));
}

void SdoClient::CancelAll(uint32_t code) {
  queue_.clear();
  if (active_) {
    SendAbort(active_->index, active_->sub, code);
    active_.reset();
  }
}

bool SdoClient::SendRequestFrame(const uint8_t (&b)[8]) {
  try {
    send_(CanFrame::Make(cob::SdoRx(node_), b));
    return true;
  } catch (const std::exception& e) {
    spdlog::debug("SDO node {}: request frame not sent: {}", node_, e.what());
    if (active_) Finish(std::current_exception());
    return false;
  }
}

void SdoClient::SendAbort(uint16_t index, uint8_t sub, uint32_t code) {
  uint8_t b[8] = {static_cast<uint8_t>(kCsAbort << 5), 0, 0, sub, 0, 0, 0, 0};
  PutLe16(b + 1, index);
  PutLe32(b + 4, code);
  try {
    send_(CanFrame::Make(cob::SdoRx(node_), b));
  } catch (const std::exception& e) {
    spdlog::debug("SDO node {}: abort 0x{:08X} not sent: {}", node_, code, e.what());
  }
}

void SdoClient::Rearm() { deadline_ = last_now_ + options_.timeout; }

void SdoClient::Start(std::chrono::nanoseconds now) {
  active_ = std::move(queue_.front());
  queue_.pop_front();
  Initiate(now);
}

void SdoClient::Initiate(std::chrono::nanoseconds now) {
  phase_ = Phase::kInitiate;
  toggle_ = false;
  offset_ = 0;
  expected_.reset();
  deadline_ = now + options_.timeout;
  Request& r = *active_;
  uint8_t b[8] = {0, 0, 0, r.sub, 0, 0, 0, 0};
  PutLe16(b + 1, r.index);
  if (!r.download) {
    b[0] = kCcsInitiateUpload << 5;  // 0x40
    r.data.clear();
  } else if (r.data.size() <= 4) {
    // Expedited, size indicated: n = 4 - size bytes of d do not contain data.
    const auto n = static_cast<uint8_t>(4 - r.data.size());
    b[0] = static_cast<uint8_t>((kCcsInitiateDownload << 5) | (n << 2) | 0x02 | 0x01);  // 0x23/27/2B/2F
    std::copy(r.data.begin(), r.data.end(), b + 4);
  } else {
    b[0] = static_cast<uint8_t>((kCcsInitiateDownload << 5) | 0x01);  // 0x21: segmented, size in d
    PutLe32(b + 4, static_cast<uint32_t>(r.data.size()));
  }
  SendRequestFrame(b);
}

void SdoClient::SendDownloadSegment() {
  if (!active_) return;
  Request& r = *active_;
  const size_t len = std::min<size_t>(7, r.data.size() - offset_);
  const bool last = offset_ + len == r.data.size();
  uint8_t b[8] = {};
  b[0] = static_cast<uint8_t>((kCcsDownloadSegment << 5) | (toggle_ ? 0x10 : 0) | ((7 - len) << 1) | (last ? 1 : 0));
  std::copy_n(r.data.begin() + static_cast<std::ptrdiff_t>(offset_), len, b + 1);
  offset_ += len;
  SendRequestFrame(b);  // on failure the request has finished with the bus's error
}

void SdoClient::SendUploadSegmentRequest() {
  uint8_t b[8] = {static_cast<uint8_t>((kCcsUploadSegment << 5) | (toggle_ ? 0x10 : 0)), 0, 0, 0, 0, 0, 0, 0};
  SendRequestFrame(b);
}

void SdoClient::Finish(std::exception_ptr error) {
  Request r = std::move(*active_);
  active_.reset();
  ++completed_;
  SdoResult res;
  res.error = std::move(error);
  if (!r.download && !res.error) res.data = std::move(r.data);
  if (r.done) r.done(res);
}

void SdoClient::FailByClient(uint32_t code) {
  SendAbort(active_->index, active_->sub, code);
  spdlog::debug("SDO node {} 0x{:04X}:{:02X}: master aborts with 0x{:08X} ({})", node_, active_->index, active_->sub,
                code, SdoAbortText(code));
  Finish(std::make_exception_ptr(SdoAbortError(node_, active_->index, active_->sub, code, true)));
}

bool SdoClient::OnFrame(const CanFrame& f) {
  if (f.error || f.rtr || f.extended || f.id != cob::SdoTx(node_)) return false;
  if (!active_) {
    spdlog::debug("SDO node {}: response with no transfer in progress ignored ({})", node_, FormatFrameText(f));
    return true;
  }
  uint8_t b[8] = {};
  std::copy_n(f.data.begin(), std::min<size_t>(f.dlc, 8), b);
  Request& r = *active_;
  const uint8_t cs = b[0] >> 5;
  const uint16_t index = GetLe16(b + 1);
  const uint8_t sub = b[3];
  const bool mux_ok = index == r.index && sub == r.sub;

  if (cs == kCsAbort) {
    if (phase_ == Phase::kInitiate && !mux_ok) {
      spdlog::debug("SDO node {}: abort for 0x{:04X}:{:02X} while 0x{:04X}:{:02X} is in progress ignored (stale)", node_,
                    index, sub, r.index, r.sub);
      return true;
    }
    const uint32_t code = GetLe32(b + 4);
    Finish(std::make_exception_ptr(SdoAbortError(node_, r.index, r.sub, code, false)));
    return true;
  }

  if (phase_ == Phase::kInitiate) {
    if (!r.download) {
      if (cs != kScsInitiateUpload) {
        FailByClient(sdo_abort::kCommandSpecifier);
        return true;
      }
      if (!mux_ok) {
        spdlog::debug("SDO node {}: upload response for 0x{:04X}:{:02X} ignored (expected 0x{:04X}:{:02X})", node_,
                      index, sub, r.index, r.sub);
        return true;
      }
      const bool e = b[0] & 0x02, s = b[0] & 0x01;
      if (e) {
        const size_t size = s ? 4 - ((b[0] >> 2) & 0x03) : 4;
        r.data.assign(b + 4, b + 4 + size);
        Finish(nullptr);
        return true;
      }
      if (s) {
        expected_ = GetLe32(b + 4);
        if (*expected_ > options_.max_upload_bytes) {
          FailByClient(sdo_abort::kOutOfMemory);
          return true;
        }
      }
      phase_ = Phase::kSegment;
      toggle_ = false;
      Rearm();
      SendUploadSegmentRequest();
      return true;
    }
    if (cs != kScsInitiateDownload) {
      FailByClient(sdo_abort::kCommandSpecifier);
      return true;
    }
    if (!mux_ok) {
      spdlog::debug("SDO node {}: download response for 0x{:04X}:{:02X} ignored (expected 0x{:04X}:{:02X})", node_,
                    index, sub, r.index, r.sub);
      return true;
    }
    if (r.data.size() <= 4) {
      Finish(nullptr);
      return true;
    }
    phase_ = Phase::kSegment;
    toggle_ = false;
    Rearm();
    SendDownloadSegment();
    return true;
  }

  // Segment phase.
  const bool t = b[0] & 0x10;
  if (!r.download) {
    if (cs != kScsUploadSegment) {
      FailByClient(sdo_abort::kCommandSpecifier);
      return true;
    }
    if (t != toggle_) {
      FailByClient(sdo_abort::kToggleBit);
      return true;
    }
    const size_t len = 7 - ((b[0] >> 1) & 0x07);
    const bool last = b[0] & 0x01;
    if (r.data.size() + len > options_.max_upload_bytes || (expected_ && r.data.size() + len > *expected_)) {
      FailByClient(expected_ && r.data.size() + len > *expected_ ? sdo_abort::kTypeLengthHigh
                                                                  : sdo_abort::kOutOfMemory);
      return true;
    }
    r.data.insert(r.data.end(), b + 1, b + 1 + len);
    if (last) {
      if (expected_ && r.data.size() != *expected_) {
        FailByClient(sdo_abort::kTypeLengthLow);
        return true;
      }
      Finish(nullptr);
      return true;
    }
    toggle_ = !toggle_;
    Rearm();
    SendUploadSegmentRequest();
    return true;
  }
  if (cs != kScsDownloadSegment) {
    FailByClient(sdo_abort::kCommandSpecifier);
    return true;
  }
  if (t != toggle_) {
    FailByClient(sdo_abort::kToggleBit);
    return true;
  }
  if (offset_ >= r.data.size()) {
    Finish(nullptr);
    return true;
  }
  toggle_ = !toggle_;
  Rearm();
  SendDownloadSegment();
  return true;
}

void SdoClient::Step(std::chrono::nanoseconds now) {
  last_now_ = now;
  have_now_ = true;
  if (active_ && now >= deadline_) {
    Request& r = *active_;
    SendAbort(r.index, r.sub, sdo_abort::kTimeout);
    if (r.attempt < options_.retries) {
      ++r.attempt;
      ++retried_;
      spdlog::debug("SDO node {} 0x{:04X}:{:02X}: no response within {} ms, abort sent; attempt {} of {}", node_,
                    r.index, r.sub, util::WholeMs(options_.timeout), r.attempt + 1, options_.retries + 1);
      Initiate(now);
    } else {
      spdlog::debug("SDO node {} 0x{:04X}:{:02X}: timeout after {} ms ({} attempt(s)), abort sent", node_, r.index,
                    r.sub, util::WholeMs(options_.timeout), r.attempt + 1);
      Finish(std::make_exception_ptr(
          SdoTimeoutError(node_, r.index, r.sub, r.download, util::WholeMs(options_.timeout), r.attempt + 1)));
    }
  }
  if (!active_ && !queue_.empty()) Start(now);
}

std::vector<uint8_t> SdoBytesU8(uint8_t v) { return {v}; }
std::vector<uint8_t> SdoBytesU16(uint16_t v) { return {static_cast<uint8_t>(v), static_cast<uint8_t>(v >> 8)}; }
std::vector<uint8_t> SdoBytesU32(uint32_t v) {
  return {static_cast<uint8_t>(v), static_cast<uint8_t>(v >> 8), static_cast<uint8_t>(v >> 16),
          static_cast<uint8_t>(v >> 24)};
}
std::vector<uint8_t> SdoBytesI8(int8_t v) { return {static_cast<uint8_t>(v)}; }
std::vector<uint8_t> SdoBytesI32(int32_t v) { return SdoBytesU32(static_cast<uint32_t>(v)); }

std::optional<uint32_t> SdoValueU32(const std::vector<uint8_t>& data, size_t expected_size) {
  if (data.empty() || data.size() > 4) return std::nullopt;
  if (expected_size != 0 && data.size() != expected_size) return std::nullopt;
  uint32_t v = 0;
  for (size_t i = 0; i < data.size(); ++i) v |= static_cast<uint32_t>(data[i]) << (8 * i);
  return v;
}

}  // namespace ngarig::fw
