#include "ngarig/firmware_iface/can_frame.h"

#include <gtest/gtest.h>

#include <fstream>

#include "ngarig/firmware_iface/error.h"
#include "ngarig/test/support.h"

namespace ngarig::fw {
namespace {

TEST(CanFrameText, FormatsStandardExtendedRtrAndError) {
  const uint8_t d[] = {0xDE, 0xAD, 0xBE, 0xEF};
  EXPECT_EQ(FormatFrameText(CanFrame::Make(0x123, d)), "123#DEADBEEF");
  EXPECT_EQ(FormatFrameText(CanFrame::Make(0x1ABCDE, d, true)), "001ABCDE#DEADBEEF");
  CanFrame r = CanFrame::Make(0x701, {});
  r.rtr = true;
  r.dlc = 1;
  EXPECT_EQ(FormatFrameText(r), "701#R1");
  CanFrame e;
  e.error = true;
  e.id = 0x40;  // CAN_ERR_BUSOFF
  e.dlc = 8;
  EXPECT_EQ(FormatFrameText(e), "20000040#0000000000000000");
}

TEST(CanFrameText, LogLineRoundTrips) {
  const uint8_t d[] = {0x40, 0x41, 0x60, 0x00, 0, 0, 0, 0};
  CanFrame f = CanFrame::Make(0x602, d);
  f.timestamp = std::chrono::seconds(1700000000) + std::chrono::microseconds(123456);
  const std::string line = FormatCandumpLogLine(f, "vcan0");
  EXPECT_EQ(line, "(1700000000.123456) vcan0 602#4041600000000000");
  auto rec = ParseCandumpLine(line);
  ASSERT_TRUE(rec);
  EXPECT_EQ(rec->iface, "vcan0");
  EXPECT_TRUE(rec->has_timestamp);
  EXPECT_EQ(rec->frame, f);
  EXPECT_EQ(rec->frame.timestamp, f.timestamp);
}

TEST(CanFrameText, ParsesPlainAndExtendedScreenFormats) {
  auto a = ParseCandumpLine("  can0  215   [3]  00 01 00");
  ASSERT_TRUE(a);
  EXPECT_EQ(a->frame.id, 0x215u);
  EXPECT_EQ(a->frame.dlc, 3);
  EXPECT_EQ(a->frame.data[1], 0x01);
  auto sync = ParseCandumpLine("  can0  080   [0] ");
  ASSERT_TRUE(sync);
  EXPECT_EQ(sync->frame.dlc, 0);
  auto x = ParseCandumpLine("  can0  RX - -  582   [8]  4B 71 60 00 00 00 00 00");
  ASSERT_TRUE(x);
  EXPECT_EQ(x->frame.id, 0x582u);
  EXPECT_EQ(x->frame.data[0], 0x4B);
  EXPECT_FALSE(ParseCandumpLine("# comment"));
  EXPECT_FALSE(ParseCandumpLine("..."));
  EXPECT_FALSE(ParseCandumpLine("   "));
}

TEST(CanFrameText, RejectsMalformedLinesWithAReason) {
  for (const char* bad : {"can0 12#00", "can0 123#0", "can0 123#001122334455667788", "can0 800#00",
                          "can0  123   [2]  00", "can0  123   [9]  00", "(12.x) can0 123#00", "can0 123##100",
                          "can0 XYZ#00", "can0"}) {
    EXPECT_THROW(ParseCandumpLine(bad), InputError) << bad;
  }
}

// The real drive excerpts (copied into tests/data with their provenance) parse line for line.
TEST(CanFrameText, ParsesRealDriveExcerpts) {
  const auto dir = test::DataDir() / "canopen_cia402_trace_excerpts";
  int frames = 0;
  for (const char* name : {"ros2_canopen_issue214_candump_excerpt.txt", "ros_canopen_issue408_zlac8030_candump_excerpt.txt"}) {
    std::ifstream in(dir / name);
    ASSERT_TRUE(in) << (dir / name);
    std::string line;
    while (std::getline(in, line)) {
      auto rec = ParseCandumpLine(line);
      if (rec) {
        ++frames;
        EXPECT_EQ(rec->iface, "can0");
      }
    }
  }
  EXPECT_EQ(frames, 9 + 10);
}

}  // namespace
}  // namespace ngarig::fw

namespace ngarig::fw {
namespace {

// Found by the fuzzer: seconds past 2262 overflow the int64 nanosecond count.
TEST(CanFrameText, RejectsTimestampsBeyondTheNanosecondRange) {
  EXPECT_THROW(ParseCandumpLine("(9999999999.000000) can0 123#00"), InputError);
  EXPECT_TRUE(ParseCandumpLine("(9000000000.000000) can0 123#00"));
}

}  // namespace
}  // namespace ngarig::fw
