// libFuzzer target: the CANopen master's frame decoders (SDO client, heartbeat consumer, EMCY
// consumer, statusword decoding) fed arbitrary frames on the node's own ids and others, with time
// advancing by fuzzer-chosen steps. They must never crash, hang or read out of bounds, and the
// SDO client must keep its contract: every queued transfer ends in exactly one callback or a
// timeout, and an upload never delivers more than max_upload_bytes.
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <vector>

#include "ngarig/firmware_iface/canopen.h"
#include "ngarig/firmware_iface/cia402.h"
#include "ngarig/firmware_iface/sdo_client.h"

namespace fw = ngarig::fw;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  constexpr uint8_t kNode = 1;
  std::vector<fw::CanFrame> sent;
  fw::SdoOptions options;
  options.max_upload_bytes = 64;
  fw::SdoClient sdo(kNode, [&](const fw::CanFrame& f) { sent.push_back(f); }, options);
  fw::HeartbeatConsumer heartbeat(kNode);
  fw::EmcyConsumer emcy(kNode, 4);
  heartbeat.Arm();

  int queued = 0, finished = 0;
  auto queue = [&] {
    ++queued;
    if (queued % 2 == 1) {
      sdo.Upload(0x1008, 0, [&](const fw::SdoResult& r) {
        ++finished;
        if (r.ok() && r.data.size() > options.max_upload_bytes) std::abort();
      });
    } else {
      sdo.Download(0x2000, 1, std::vector<uint8_t>(11, 0x5A), [&](const fw::SdoResult&) { ++finished; });
    }
  };
  queue();
  queue();

  std::chrono::nanoseconds now{0};
  sdo.Step(now);
  heartbeat.Step(now);
  emcy.Step(now);
  // Each record: selector, dlc, time step, 8 payload bytes = 11 bytes.
  for (size_t at = 0; at + 11 <= size; at += 11) {
    const uint8_t* r = data + at;
    static constexpr uint32_t kIds[] = {fw::cob::SdoTx(kNode), fw::cob::Heartbeat(kNode), fw::cob::Emcy(kNode),
                                        fw::cob::Tpdo1(kNode), fw::cob::SdoTx(2), 0x000};
    fw::CanFrame f;
    f.id = kIds[r[0] % (sizeof kIds / sizeof kIds[0])];
    f.rtr = (r[0] & 0x80) != 0;
    f.dlc = static_cast<uint8_t>(r[1] % 9);
    for (int i = 0; i < 8; ++i) f.data[static_cast<size_t>(i)] = r[3 + i];
    sdo.OnFrame(f);
    heartbeat.OnFrame(f);
    emcy.OnFrame(f);
    (void)fw::DescribeStatusword(fw::GetLe16(f.data.data()));
    (void)fw::ToString(fw::DecodeStatusword(fw::GetLe16(f.data.data())));
    now += std::chrono::milliseconds(r[2]);
    sdo.Step(now);
    heartbeat.Step(now);
    emcy.Step(now);
    if (sdo.idle() && queued < 8) queue();
    if (emcy.history().size() > 4) std::abort();
  }
  // Let every outstanding transfer time out: each must then have called back exactly once.
  for (int i = 0; i < 64 && !sdo.idle(); ++i) {
    now += std::chrono::milliseconds(400);
    sdo.Step(now);
  }
  if (!sdo.idle() || finished != queued) std::abort();
  return 0;
}
