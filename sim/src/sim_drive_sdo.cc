// The simulated drive's SDO server (CiA 301 7.2.4.3): expedited and segmented upload and
// download, toggle checks, aborts, a response latency and a server-side timeout.
#include <algorithm>
#include <fmt/format.h>

#include "sim_drive_impl.h"

namespace ngarig::sim {
namespace {

fw::CanFrame Frame8(uint32_t id, const uint8_t (&d)[8]) { return fw::CanFrame::Make(id, d); }

}  // namespace

SimDrive::Impl::Ns SimDrive::Impl::SdoLatency() const {
  if (opt_.faults.sdo_latency) return std::chrono::duration_cast<std::chrono::nanoseconds>(*opt_.faults.sdo_latency).count();
  return std::chrono::duration_cast<std::chrono::nanoseconds>(opt_.sdo_latency).count();
}

fw::CanFrame SimDrive::Impl::SdoAbort(uint16_t index, uint8_t sub, uint32_t code) {
  sdo_.kind = SdoTransfer::Kind::kIdle;
  const uint8_t d[8] = {0x80,
                        static_cast<uint8_t>(index),
                        static_cast<uint8_t>(index >> 8),
                        sub,
                        static_cast<uint8_t>(code),
                        static_cast<uint8_t>(code >> 8),
                        static_cast<uint8_t>(code >> 16),
                        static_cast<uint8_t>(code >> 24)};
  Log(fmt::format("SDO abort {:04X}:{:02X} code 0x{:08X}", index, sub, code));
  return Frame8(0x580u + node_, d);
}

void SimDrive::Impl::HandleSdo(const fw::CanFrame& f) {
  if (nmt_ != SimNmtState::kPreOperational && nmt_ != SimNmtState::kOperational) return;  // not in Stopped
  if (f.dlc != 8 || f.rtr) {
    Log(fmt::format("SDO request with DLC {} ignored (CiA 301 SDOs have 8 bytes)", f.dlc));
    return;
  }
  sdo_.last_activity = now_;
  const SimDriveFaults& faults = opt_.faults;
  if (faults.sdo_silent_after_setpoint && setpoints_ >= *faults.sdo_silent_after_setpoint) {
    Log("SDO request ignored (fault injection: the SDO server is silent)");
    return;
  }
  if (faults.sdo_abort_index && setpoints_ >= faults.sdo_abort_after_setpoint &&
      static_cast<uint16_t>(f.data[1] | (f.data[2] << 8)) == *faults.sdo_abort_index && (f.data[0] >> 5) != 4) {
    sdo_out_.emplace_back(now_ + SdoLatency(), SdoAbort(*faults.sdo_abort_index, f.data[3], abort_code::kHardware));
    SdoOutput();
    return;
  }
  const uint32_t boots = boot_count_;
  fw::CanFrame response = SdoProcess(f);
  // A request during which the drive rebooted (a reboot fault on a set-point) gets no answer.
  if (boot_count_ != boots || nmt_ == SimNmtState::kBooting) return;
  sdo_out_.emplace_back(now_ + SdoLatency(), response);
  SdoOutput();  // a zero latency answers at once
}

fw::CanFrame SimDrive::Impl::SdoProcess(const fw::CanFrame& f) {
  const uint8_t* d = f.data.data();
  const uint8_t cmd = d[0];
  const uint8_t ccs = cmd >> 5;
  const uint16_t index = static_cast<uint16_t>(d[1] | (d[2] << 8));
  const uint8_t sub = d[3];
  const uint32_t id = 0x580u + node_;
  using Kind = SdoTransfer::Kind;

  switch (ccs) {
    case 1: {  // initiate download
      sdo_.kind = Kind::kIdle;  // a new initiate replaces an unfinished transfer
      const bool expedited = cmd & 0x02;
      const bool size_indicated = cmd & 0x01;
      if (expedited) {
        size_t n = 4;
        if (size_indicated)
          n = 4 - ((cmd >> 2) & 0x03);
        else if (uint32_t s = FixedSize(index, sub); s > 0 && s <= 4)
          n = s;  // "unspecified number of bytes": take the object's size
        if (uint32_t c = Write(index, sub, d + 4, n)) return SdoAbort(index, sub, c);
        const uint8_t r[8] = {0x60, d[1], d[2], sub, 0, 0, 0, 0};
        return Frame8(id, r);
      }
      // Segmented: check what can be checked now, then collect the segments.
      if (!HasIndex(index)) return SdoAbort(index, sub, abort_code::kNoObject);
      const OdEntry* e = Find(index, sub);
      if (!e) return SdoAbort(index, sub, abort_code::kNoSub);
      if (e->access == OdAccess::kRo || e->access == OdAccess::kConst || e->type == OdType::kString)
        return SdoAbort(index, sub, abort_code::kReadOnly);
      sdo_.indicated_size.reset();
      if (size_indicated) {
        const uint32_t size = d[4] | (d[5] << 8) | (d[6] << 16) | (static_cast<uint32_t>(d[7]) << 24);
        const uint32_t want = static_cast<uint32_t>(OdTypeSize(e->type));
        if (size > want) return SdoAbort(index, sub, abort_code::kLengthHigh);
        if (size < want) return SdoAbort(index, sub, abort_code::kLengthLow);
        sdo_.indicated_size = size;
      }
      sdo_.kind = Kind::kDownload;
      sdo_.index = index;
      sdo_.sub = sub;
      sdo_.data.clear();
      sdo_.toggle = false;
      const uint8_t r[8] = {0x60, d[1], d[2], sub, 0, 0, 0, 0};
      return Frame8(id, r);
    }
    case 0: {  // download segment
      if (sdo_.kind != Kind::kDownload) return SdoAbort(0, 0, abort_code::kCommand);
      const bool toggle = cmd & 0x10;
      if (toggle != sdo_.toggle) return SdoAbort(sdo_.index, sdo_.sub, abort_code::kToggle);
      const size_t n = 7 - ((cmd >> 1) & 0x07);
      sdo_.data.insert(sdo_.data.end(), d + 1, d + 1 + n);
      const bool last = cmd & 0x01;
      if (sdo_.indicated_size && sdo_.data.size() > *sdo_.indicated_size)
        return SdoAbort(sdo_.index, sdo_.sub, abort_code::kLength);
      const uint8_t r_cmd = static_cast<uint8_t>(0x20 | (toggle ? 0x10 : 0));
      if (last) {
        if (sdo_.indicated_size && sdo_.data.size() != *sdo_.indicated_size)
          return SdoAbort(sdo_.index, sdo_.sub, abort_code::kLength);
        const uint16_t idx = sdo_.index;
        const uint8_t s = sdo_.sub;
        const std::vector<uint8_t> data = sdo_.data;
        sdo_.kind = Kind::kIdle;
        if (uint32_t c = Write(idx, s, data.data(), data.size())) return SdoAbort(idx, s, c);
      } else {
        sdo_.toggle = !sdo_.toggle;
      }
      const uint8_t r[8] = {r_cmd, 0, 0, 0, 0, 0, 0, 0};
      return Frame8(id, r);
    }
    case 2: {  // initiate upload
      sdo_.kind = Kind::kIdle;
      std::vector<uint8_t> bytes;
      if (uint32_t c = Read(index, sub, &bytes)) return SdoAbort(index, sub, c);
      if (bytes.size() <= 4 && !bytes.empty()) {
        uint8_t r[8] = {static_cast<uint8_t>(0x43 | ((4 - bytes.size()) << 2)), d[1], d[2], sub, 0, 0, 0, 0};
        std::copy(bytes.begin(), bytes.end(), r + 4);
        return Frame8(id, r);
      }
      sdo_.kind = Kind::kUpload;
      sdo_.index = index;
      sdo_.sub = sub;
      sdo_.data = std::move(bytes);
      sdo_.pos = 0;
      sdo_.toggle = false;
      const uint32_t size = static_cast<uint32_t>(sdo_.data.size());
      const uint8_t r[8] = {0x41,
                            d[1],
                            d[2],
                            sub,
                            static_cast<uint8_t>(size),
                            static_cast<uint8_t>(size >> 8),
                            static_cast<uint8_t>(size >> 16),
                            static_cast<uint8_t>(size >> 24)};
      return Frame8(id, r);
    }
    case 3: {  // upload segment
      if (sdo_.kind != Kind::kUpload) return SdoAbort(0, 0, abort_code::kCommand);
      const bool toggle = cmd & 0x10;
      if (toggle != sdo_.toggle) return SdoAbort(sdo_.index, sdo_.sub, abort_code::kToggle);
      const size_t left = sdo_.data.size() - sdo_.pos;
      const size_t n = std::min<size_t>(7, left);
      const bool last = sdo_.pos + n == sdo_.data.size();
      uint8_t r[8] = {static_cast<uint8_t>((toggle ? 0x10 : 0) | ((7 - n) << 1) | (last ? 1 : 0)), 0, 0, 0, 0, 0, 0, 0};
      std::copy(sdo_.data.begin() + static_cast<std::ptrdiff_t>(sdo_.pos),
                sdo_.data.begin() + static_cast<std::ptrdiff_t>(sdo_.pos + n), r + 1);
      sdo_.pos += n;
      sdo_.toggle = !sdo_.toggle;
      if (last) sdo_.kind = Kind::kIdle;
      return Frame8(id, r);
    }
    case 4:  // abort from the client: nothing is answered
      sdo_.kind = Kind::kIdle;
      return fw::CanFrame{};  // dlc 0, id 0: not sent (see SdoOutput)
    default:  // 5 block upload, 6 block download (not supported), 7 reserved
      return SdoAbort(index, sub, abort_code::kCommand);
  }
}

void SimDrive::Impl::SdoOutput() {
  // Server-side timeout of an abandoned segmented transfer.
  if (sdo_.kind != SdoTransfer::Kind::kIdle &&
      now_ - sdo_.last_activity >= std::chrono::duration_cast<std::chrono::nanoseconds>(opt_.sdo_server_timeout).count()) {
    const uint16_t idx = sdo_.index;
    const uint8_t s = sdo_.sub;
    sdo_out_.emplace_back(now_, SdoAbort(idx, s, abort_code::kTimeout));
  }
  while (!sdo_out_.empty() && sdo_out_.front().first <= now_) {
    const fw::CanFrame f = sdo_out_.front().second;
    sdo_out_.pop_front();
    if (f.dlc == 0) continue;  // a client abort: no answer
    if (nmt_ != SimNmtState::kPreOperational && nmt_ != SimNmtState::kOperational) continue;
    Send(f);
  }
}

}  // namespace ngarig::sim
