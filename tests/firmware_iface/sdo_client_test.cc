// fw::SdoClient, frame by frame: expedited and segmented upload/download, every abort path,
// timeout (with the client's abort, one retry by default), send failures, one transfer at a time.
#include "ngarig/firmware_iface/sdo_client.h"

#include <gtest/gtest.h>

#include <optional>
#include <set>
#include <string>

#include "canopen_test_util.h"
#include "ngarig/firmware_iface/canopen_error.h"

namespace ngarig::fw {
namespace {

using namespace std::chrono_literals;
using testutil::Bytes;
using testutil::F;
using testutil::Hex;
using testutil::Wire;

struct Done {
  std::optional<SdoResult> r;
  SdoCallback Fn() {
    return [this](const SdoResult& res) { r = res; };
  }
  template <class E>
  const E& Error() {
    EXPECT_TRUE(r.has_value());
    EXPECT_FALSE(r->ok());
    try {
      std::rethrow_exception(r->error);
    } catch (const E& e) {
      static thread_local std::optional<E> keep;
      keep.emplace(e);
      return *keep;
    } catch (const std::exception& e) {
      ADD_FAILURE() << "unexpected error type: " << e.what();
    }
    throw std::logic_error("no error of the expected type");
  }
};

class SdoClientTest : public ::testing::Test {
 protected:
  Wire wire;
  SdoClient sdo{2, wire.Fn()};
  std::chrono::nanoseconds t{0};
  void Step(std::chrono::nanoseconds dt = 1ms) {
    t += dt;
    sdo.Step(t);
  }
  // The one frame sent since the last call (fails otherwise).
  CanFrame One() {
    auto f = wire.Take();
    EXPECT_EQ(f.size(), 1u);
    if (f.empty()) return {};
    return f.front();
  }
};

// The maxon EPOS trace (tests/data/canopen_cia402_trace_excerpts/machinekit_issue589_...):
// 0x602 40 41 60 00 00 00 00 00 -> 0x582 4B 41 60 00 37 07 00 00.
TEST_F(SdoClientTest, ExpeditedUploadMatchesTheMaxonTrace) {
  Done d;
  sdo.Upload(0x6041, 0, d.Fn());
  EXPECT_TRUE(wire.Take().empty()) << "a request goes out at the next Step";
  Step();
  const CanFrame req = One();
  EXPECT_EQ(req.id, 0x602u);
  EXPECT_EQ(Bytes(req), "40 41 60 00 00 00 00 00");
  EXPECT_TRUE(sdo.OnFrame(F(0x582, "4B 41 60 00 37 07 00 00")));
  ASSERT_TRUE(d.r && d.r->ok());
  EXPECT_EQ(d.r->data, Hex("37 07"));
  EXPECT_EQ(SdoValueU32(d.r->data, 2), 0x0737u);
  EXPECT_TRUE(sdo.idle());
}

TEST_F(SdoClientTest, ExpeditedUploadSizes) {
  struct Case {
    const char* resp;
    const char* data;
  } cases[] = {{"4F 61 60 00 01 00 00 00", "01"},
               {"4B 61 60 00 01 02 00 00", "01 02"},
               {"47 61 60 00 01 02 03 00", "01 02 03"},
               {"43 61 60 00 01 02 03 04", "01 02 03 04"},
               {"42 61 60 00 01 02 03 04", "01 02 03 04"}};  // size not indicated: 4 bytes
  for (const auto& c : cases) {
    Done d;
    sdo.Upload(0x6061, 0, d.Fn());
    Step();
    EXPECT_EQ(Bytes(One()), "40 61 60 00 00 00 00 00");
    sdo.OnFrame(F(0x582, c.resp));
    ASSERT_TRUE(d.r && d.r->ok()) << c.resp;
    EXPECT_EQ(d.r->data, Hex(c.data)) << c.resp;
  }
}

TEST_F(SdoClientTest, ExpeditedDownloadOfOneToFourBytes) {
  struct Case {
    std::vector<uint8_t> data;
    const char* req;
  } cases[] = {{SdoBytesI8(1), "2F 60 60 00 01 00 00 00"},
               {SdoBytesU16(0x0006), "2B 40 60 00 06 00 00 00"},
               {{0xAA, 0xBB, 0xCC}, "27 40 60 00 AA BB CC 00"},
               {SdoBytesI32(-2), "23 7A 60 00 FE FF FF FF"}};
  for (const auto& c : cases) {
    Done d;
    const uint16_t index = c.data.size() == 1 ? 0x6060 : (c.data.size() == 4 ? 0x607A : 0x6040);
    sdo.Download(index, 0, c.data, d.Fn());
    Step();
    EXPECT_EQ(Bytes(One()), c.req);
    EXPECT_FALSE(d.r.has_value());
    sdo.OnFrame(F(0x582, std::string("60 ") + (index == 0x6060 ? "60 60" : index == 0x607A ? "7A 60" : "40 60") +
                             " 00 00 00 00 00"));
    ASSERT_TRUE(d.r && d.r->ok()) << c.req;
    EXPECT_TRUE(d.r->data.empty());
  }
}

// Segmented upload of 0x1008 (manufacturer device name, 16 bytes "ngarig sim drive"):
// initiate with size, three segments with alternating toggle, the last with n = 5 and c = 1.
TEST_F(SdoClientTest, SegmentedUploadFrameByFrame) {
  Done d;
  sdo.Upload(0x1008, 0, d.Fn());
  Step();
  EXPECT_EQ(Bytes(One()), "40 08 10 00 00 00 00 00");
  sdo.OnFrame(F(0x582, "41 08 10 00 10 00 00 00"));  // segmented, size indicated: 16
  EXPECT_EQ(Bytes(One()), "60 00 00 00 00 00 00 00");  // upload segment request, t = 0
  sdo.OnFrame(F(0x582, "00 6E 67 61 72 69 67 20"));  // t=0 n=0 c=0: "ngarig "
  EXPECT_EQ(Bytes(One()), "70 00 00 00 00 00 00 00");  // t = 1
  sdo.OnFrame(F(0x582, "10 73 69 6D 20 64 72 69"));  // t=1: "sim dri"
  EXPECT_EQ(Bytes(One()), "60 00 00 00 00 00 00 00");  // t = 0
  EXPECT_FALSE(d.r.has_value());
  sdo.OnFrame(F(0x582, "0B 76 65 00 00 00 00 00"));  // t=0 n=5 c=1: "ve"
  ASSERT_TRUE(d.r && d.r->ok());
  EXPECT_EQ(std::string(d.r->data.begin(), d.r->data.end()), "ngarig sim drive");
  EXPECT_TRUE(wire.Take().empty()) << "nothing after the last segment";
}

TEST_F(SdoClientTest, SegmentedUploadWithoutSizeIndicated) {
  Done d;
  sdo.Upload(0x1008, 0, d.Fn());
  Step();
  One();
  sdo.OnFrame(F(0x582, "40 08 10 00 00 00 00 00"));  // segmented, size not indicated
  EXPECT_EQ(Bytes(One()), "60 00 00 00 00 00 00 00");
  sdo.OnFrame(F(0x582, "07 41 42 43 00 00 00 00"));  // t=0 n=3 c=1: "ABC" + one more? n=3 -> 4 bytes
  ASSERT_TRUE(d.r && d.r->ok());
  EXPECT_EQ(d.r->data, Hex("41 42 43 00"));
}

// Segmented download of 10 bytes: initiate with size 10, a full segment (t=0), then 3 bytes
// (t=1, n=4, c=1), each confirmed by a download segment response with the same toggle.
TEST_F(SdoClientTest, SegmentedDownloadFrameByFrame) {
  Done d;
  sdo.Download(0x2000, 3, Hex("01 02 03 04 05 06 07 08 09 0A"), d.Fn());
  Step();
  EXPECT_EQ(Bytes(One()), "21 00 20 03 0A 00 00 00");
  sdo.OnFrame(F(0x582, "60 00 20 03 00 00 00 00"));
  EXPECT_EQ(Bytes(One()), "00 01 02 03 04 05 06 07");
  sdo.OnFrame(F(0x582, "20 00 00 00 00 00 00 00"));  // t = 0
  EXPECT_EQ(Bytes(One()), "19 08 09 0A 00 00 00 00");  // t=1 n=4 c=1
  EXPECT_FALSE(d.r.has_value());
  sdo.OnFrame(F(0x582, "30 00 00 00 00 00 00 00"));  // t = 1
  ASSERT_TRUE(d.r && d.r->ok());
  EXPECT_TRUE(wire.Take().empty());
}

TEST_F(SdoClientTest, SegmentedDownloadOfExactlySevenBytesIsOneSegment) {
  Done d;
  sdo.Download(0x2000, 1, Hex("11 22 33 44 55 66 77"), d.Fn());
  Step();
  EXPECT_EQ(Bytes(One()), "21 00 20 01 07 00 00 00");
  sdo.OnFrame(F(0x582, "60 00 20 01 00 00 00 00"));
  EXPECT_EQ(Bytes(One()), "01 11 22 33 44 55 66 77");  // t=0 n=0 c=1
  sdo.OnFrame(F(0x582, "20 00 00 00 00 00 00 00"));
  ASSERT_TRUE(d.r && d.r->ok());
}

TEST_F(SdoClientTest, UploadToggleErrorIsAbortedByTheClient) {
  Done d;
  sdo.Upload(0x1008, 0, d.Fn());
  Step();
  One();
  sdo.OnFrame(F(0x582, "41 08 10 00 10 00 00 00"));
  One();
  sdo.OnFrame(F(0x582, "10 6E 67 61 72 69 67 20"));  // toggle 1 where 0 was due
  EXPECT_EQ(Bytes(One()), "80 08 10 00 00 00 03 05");  // abort 0x05030000
  const auto& e = d.Error<SdoAbortError>();
  EXPECT_EQ(e.code(), sdo_abort::kToggleBit);
  EXPECT_TRUE(e.by_client());
  EXPECT_EQ(e.index(), 0x1008);
  EXPECT_EQ(e.text(), "Toggle bit not alternated");
}

TEST_F(SdoClientTest, DownloadToggleErrorIsAbortedByTheClient) {
  Done d;
  sdo.Download(0x2000, 3, Hex("01 02 03 04 05 06 07 08 09 0A"), d.Fn());
  Step();
  One();
  sdo.OnFrame(F(0x582, "60 00 20 03 00 00 00 00"));
  One();
  sdo.OnFrame(F(0x582, "30 00 00 00 00 00 00 00"));  // toggle 1 where 0 was due
  EXPECT_EQ(Bytes(One()), "80 00 20 03 00 00 03 05");
  EXPECT_EQ(d.Error<SdoAbortError>().code(), sdo_abort::kToggleBit);
}

TEST_F(SdoClientTest, WrongCommandSpecifierIsAbortedByTheClient) {
  Done d;
  sdo.Upload(0x6041, 0, d.Fn());
  Step();
  One();
  sdo.OnFrame(F(0x582, "60 41 60 00 00 00 00 00"));  // a download response to an upload
  EXPECT_EQ(Bytes(One()), "80 41 60 00 01 00 04 05");  // 0x05040001
  EXPECT_EQ(d.Error<SdoAbortError>().code(), sdo_abort::kCommandSpecifier);
}

TEST_F(SdoClientTest, SegmentedUploadLongerThanAnnouncedIsAborted) {
  Done d;
  sdo.Upload(0x1008, 0, d.Fn());
  Step();
  One();
  sdo.OnFrame(F(0x582, "41 08 10 00 03 00 00 00"));  // 3 bytes announced
  One();
  sdo.OnFrame(F(0x582, "01 41 42 43 44 45 46 47"));  // 7 bytes, last
  EXPECT_EQ(Bytes(One()), "80 08 10 00 12 00 07 06");  // 0x06070012 too high
  EXPECT_EQ(d.Error<SdoAbortError>().code(), sdo_abort::kTypeLengthHigh);
}

// Every abort code of CiA 301 arrives typed, with index, subindex and the standard text; the
// client does not answer an abort.
TEST_F(SdoClientTest, EveryStandardAbortCodeIsDecoded) {
  std::set<std::string> texts;
  for (uint32_t code : sdo_abort::AllCodes()) {
    Done d;
    sdo.Download(0x6081, 0, SdoBytesU32(1000), d.Fn());
    Step();
    One();
    uint8_t b[8] = {0x80, 0x81, 0x60, 0x00};
    PutLe32(b + 4, code);
    sdo.OnFrame(CanFrame::Make(0x582, b));
    const auto& e = d.Error<SdoAbortError>();
    EXPECT_EQ(e.code(), code);
    EXPECT_EQ(e.index(), 0x6081);
    EXPECT_EQ(e.subindex(), 0);
    EXPECT_FALSE(e.by_client());
    EXPECT_EQ(e.text(), SdoAbortText(code));
    EXPECT_NE(e.text().rfind("unknown abort code", 0), 0u) << std::hex << code;
    EXPECT_NE(std::string(e.what()).find(e.text()), std::string::npos);
    EXPECT_FALSE(e.hint().empty());
    texts.insert(e.text());
    EXPECT_TRUE(wire.Take().empty()) << "no answer to an abort";
  }
  EXPECT_EQ(sdo_abort::AllCodes().size(), 31u);
  EXPECT_GE(texts.size(), 30u);  // 0x0504000x block-mode codes etc. all distinct except none
  EXPECT_EQ(SdoAbortText(0x06040041), "Object cannot be mapped to the PDO");
  EXPECT_EQ(SdoAbortText(0x08000024), "No data available");
  EXPECT_EQ(SdoAbortText(0x12345678), "unknown abort code 0x12345678");
}

TEST_F(SdoClientTest, AbortDuringSegmentedUpload) {
  Done d;
  sdo.Upload(0x1008, 0, d.Fn());
  Step();
  One();
  sdo.OnFrame(F(0x582, "41 08 10 00 10 00 00 00"));
  One();
  sdo.OnFrame(F(0x582, "80 08 10 00 00 00 00 08"));  // general error
  EXPECT_EQ(d.Error<SdoAbortError>().code(), sdo_abort::kGeneral);
  EXPECT_TRUE(wire.Take().empty());
}

TEST_F(SdoClientTest, TimeoutSendsAbortRetriesOnceThenReports) {
  Done d;
  sdo.Download(0x607A, 0, SdoBytesI32(10240), d.Fn());
  Step();  // t = 1 ms: sent
  EXPECT_EQ(Bytes(One()), "23 7A 60 00 00 28 00 00");
  Step(299ms);  // t = 300 ms: 299 ms after the request
  EXPECT_FALSE(d.r.has_value());
  EXPECT_TRUE(wire.Take().empty());
  Step(1ms);  // 300 ms after the request: abort 0x05040000, then the same request again
  auto f = wire.Take();
  ASSERT_EQ(f.size(), 2u);
  EXPECT_EQ(Bytes(f[0]), "80 7A 60 00 00 00 04 05");
  EXPECT_EQ(Bytes(f[1]), "23 7A 60 00 00 28 00 00");
  EXPECT_FALSE(d.r.has_value());
  EXPECT_EQ(sdo.retried(), 1u);
  Step(300ms);  // the retry times out too: reported, no third attempt
  EXPECT_EQ(Bytes(One()), "80 7A 60 00 00 00 04 05");
  const auto& e = d.Error<SdoTimeoutError>();
  EXPECT_EQ(e.index(), 0x607A);
  EXPECT_TRUE(e.download());
  EXPECT_NE(std::string(e.what()).find("2 attempts"), std::string::npos) << e.what();
  EXPECT_NE(std::string(e.what()).find("took effect is unknown"), std::string::npos) << e.what();
  for (int i = 0; i < 1000; ++i) Step();
  EXPECT_TRUE(wire.Take().empty());
  EXPECT_TRUE(sdo.OnFrame(F(0x582, "60 7A 60 00 00 00 00 00")));  // a late answer is ignored
  EXPECT_TRUE(sdo.idle());
}

TEST_F(SdoClientTest, WithoutRetriesTheFirstTimeoutIsReported) {
  SdoOptions o;
  o.retries = 0;
  SdoClient once(2, wire.Fn(), o);
  Done d;
  once.Upload(0x6041, 0, d.Fn());
  once.Step(1ms);
  EXPECT_EQ(Bytes(One()), "40 41 60 00 00 00 00 00");
  once.Step(301ms);
  EXPECT_EQ(Bytes(One()), "80 41 60 00 00 00 04 05");
  EXPECT_FALSE(d.Error<SdoTimeoutError>().download());
  o.retries = 11;
  EXPECT_THROW(o.Check(), InputError);
}

TEST_F(SdoClientTest, ARetryIsAnsweredLikeTheFirstAttempt) {
  Done d;
  sdo.Upload(0x6041, 0, d.Fn());
  Step();
  One();
  Step(300ms);  // abort + retry
  EXPECT_EQ(wire.Take().size(), 2u);
  sdo.OnFrame(F(0x582, "4B 41 60 00 40 07 00 00"));
  ASSERT_TRUE(d.r && d.r->ok());
  EXPECT_EQ(SdoValueU32(d.r->data, 2), 0x0740u);
}

// A request frame that cannot be sent (bus-off) ends the request with the bus's error; nothing
// is thrown out of Step(), and the next request still goes out once the bus works again.
TEST_F(SdoClientTest, ASendFailureEndsTheRequestWithTheBusError) {
  bool fail = true;
  std::vector<CanFrame> sent;
  SdoClient c(2, [&](const CanFrame& f) {
    if (fail) throw CanOperationError("virtual: bus-off", "wait");
    sent.push_back(f);
  });
  Done a, b;
  c.Download(0x6040, 0, SdoBytesU16(0x0002), a.Fn());
  EXPECT_NO_THROW(c.Step(1ms));
  EXPECT_NE(std::string(a.Error<CanOperationError>().what()).find("bus-off"), std::string::npos);
  EXPECT_TRUE(c.idle());
  fail = false;
  c.Download(0x6040, 0, SdoBytesU16(0x0002), b.Fn());
  c.Step(2ms);
  ASSERT_EQ(sent.size(), 1u);
  EXPECT_EQ(Bytes(sent[0]), "2B 40 60 00 02 00 00 00");
  fail = true;
  EXPECT_NO_THROW(c.Step(400ms));  // the timeout's abort cannot be sent either
  EXPECT_TRUE(b.r.has_value());
}

TEST_F(SdoClientTest, TimeoutIsConfigurableAndCountsFromTheLastResponse) {
  SdoOptions o;
  o.timeout = 50ms;
  o.retries = 0;
  SdoClient fast(2, wire.Fn(), o);
  Done d;
  fast.Upload(0x1008, 0, d.Fn());
  fast.Step(0ms);
  wire.Take();
  fast.Step(40ms);
  fast.OnFrame(F(0x582, "41 08 10 00 10 00 00 00"));  // the deadline restarts from here (40 ms)
  wire.Take();
  fast.Step(80ms);
  EXPECT_FALSE(d.r.has_value());
  fast.Step(90ms);
  ASSERT_TRUE(d.r.has_value());
  EXPECT_FALSE(d.r->ok());
  EXPECT_EQ(Bytes(wire.Take().at(0)), "80 08 10 00 00 00 04 05");
  o.timeout = 0ms;
  EXPECT_THROW(o.Check(), InputError);
}

TEST_F(SdoClientTest, OneTransferAtATimeInQueueOrder) {
  Done a, b;
  sdo.Upload(0x6041, 0, a.Fn());
  sdo.Download(0x6040, 0, SdoBytesU16(0x0F), b.Fn());
  EXPECT_EQ(sdo.pending(), 2u);
  Step();
  EXPECT_EQ(Bytes(One()), "40 41 60 00 00 00 00 00");
  Step();
  EXPECT_TRUE(wire.Take().empty()) << "the second waits for the first";
  sdo.OnFrame(F(0x582, "4B 41 60 00 37 06 00 00"));
  EXPECT_TRUE(a.r && a.r->ok());
  Step();
  EXPECT_EQ(Bytes(One()), "2B 40 60 00 0F 00 00 00");
  sdo.OnFrame(F(0x582, "60 40 60 00 00 00 00 00"));
  EXPECT_TRUE(b.r && b.r->ok());
  EXPECT_EQ(sdo.completed(), 2u);
}

TEST_F(SdoClientTest, ResponsesForAnotherObjectOrNodeAreIgnored) {
  Done d;
  sdo.Upload(0x6041, 0, d.Fn());
  Step();
  One();
  EXPECT_FALSE(sdo.OnFrame(F(0x583, "4B 41 60 00 37 07 00 00")));  // node 3
  EXPECT_TRUE(sdo.OnFrame(F(0x582, "4B 64 60 00 37 07 00 00")));   // stale answer for 0x6064
  EXPECT_TRUE(sdo.OnFrame(F(0x582, "80 64 60 00 00 00 04 05")));   // stale abort for 0x6064
  EXPECT_FALSE(d.r.has_value());
  sdo.OnFrame(F(0x582, "4B 41 60 00 37 07 00 00"));
  ASSERT_TRUE(d.r && d.r->ok());
}

TEST_F(SdoClientTest, CancelAllAbortsTheTransferInFlightAndDropsTheQueue) {
  Done a, b;
  sdo.Upload(0x6041, 0, a.Fn());
  sdo.Upload(0x6064, 0, b.Fn());
  Step();
  One();
  sdo.CancelAll();
  EXPECT_EQ(Bytes(One()), "80 41 60 00 00 00 00 08");
  EXPECT_TRUE(sdo.idle());
  Step();
  EXPECT_TRUE(wire.Take().empty());
  EXPECT_FALSE(a.r.has_value());
  EXPECT_FALSE(b.r.has_value());
}

TEST_F(SdoClientTest, ValueHelpers) {
  EXPECT_EQ(SdoBytesU32(0x60400010), Hex("10 00 40 60"));
  EXPECT_EQ(SdoValueU32(Hex("10 00 40 60"), 4), 0x60400010u);
  EXPECT_EQ(SdoValueU32(Hex("10 00"), 4), std::nullopt);
  EXPECT_EQ(SdoValueU32({}, 0), std::nullopt);
  EXPECT_THROW(sdo.Download(0x6040, 0, {}, {}), InputError);
}

}  // namespace
}  // namespace ngarig::fw
