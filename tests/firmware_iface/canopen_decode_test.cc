// `ngarig canlog decode` (issue #22): a candump log read as CiA 301 / CiA 402. Frames written by
// hand from the standards' layouts (CiA 301 SDO/NMT/EMCY/heartbeat, CiA 402 controlword and
// statusword), so the expected text does not come from the decoder under test.
#include "ngarig/firmware_iface/canopen_decode.h"

#include <gtest/gtest.h>

#include <string>

#include "ngarig/firmware_iface/candump_log.h"

namespace ngarig::fw {
namespace {

const char* kLog =
    "(1000.000000) can0 000#8201\n"                  // NMT reset communication, node 1
    "(1000.001000) can0 701#00\n"                    // boot-up
    "(1000.002000) can0 601#2B17100064000000\n"      // write 0x1017:00 = 100 (2 bytes)
    "(1000.003000) can0 581#6017100000000000\n"      // written
    "(1000.004000) can0 601#2F60600001000000\n"      // write 0x6060:00 = 1 (1 byte): profile position
    "(1000.005000) can0 601#2B4060000F000000\n"      // write controlword 0x000F
    "(1000.006000) can0 601#4041600000000000\n"      // read statusword
    "(1000.007000) can0 581#4B41600037060000\n"      // statusword = 0x0637
    "(1000.008000) can0 601#2398600001000000\n"      // write 0x6098 (4 bytes)
    "(1000.009000) can0 581#8098600000000206\n"      // abort 0x06020000: object does not exist
    "(1000.010000) can0 601#2300160110004060\n"      // RPDO1 mapping 1 = 0x6040:00, 16 bits
    "(1000.011000) can0 601#2F00160001000000\n"      // RPDO1 mapping count = 1
    "(1000.012000) can0 201#1F00\n"                  // RPDO1: controlword 0x001F
    "(1000.013000) can0 181#3706\n"                  // TPDO1 without a mapping in the log
    "(1000.014000) can0 081#1186210000000000\n"      // EMCY 0x8611 following error, register 0x21
    "(1000.101000) can0 701#05\n"
    "(1000.201000) can0 701#05\n"
    "(1000.301000) can0 701#05\n"
    "(1000.401000) can0 701#05\n"
    "(1000.751000) can0 701#05\n";                   // 350 ms after the previous: a gap

TEST(CanopenDecode, ReadsEveryServiceOfAScanLog) {
  const CanopenTimeline t = DecodeCanopenLog(ParseCandumpLog(kLog, "scan.log"));
  ASSERT_EQ(t.frames.size(), 20u);
  auto text = [&](std::size_t i) { return t.frames[i].kind + ": " + t.frames[i].text; };
  EXPECT_EQ(text(0), "NMT: reset communication node 1");
  EXPECT_EQ(text(1), "heartbeat: boot-up");
  EXPECT_EQ(text(2), "SDO request: write 0x1017:00 producer heartbeat time = 100 ms");
  EXPECT_EQ(text(3), "SDO response: written 0x1017:00 producer heartbeat time");
  EXPECT_EQ(text(4), "SDO request: write 0x6060:00 modes of operation = 1 (profile position)");
  EXPECT_EQ(text(5), "SDO request: write 0x6040:00 controlword = 0x000f (enable operation)");
  EXPECT_EQ(text(6), "SDO request: read 0x6041:00 statusword");
  EXPECT_NE(text(7).find("statusword = 0x0637 (Operation enabled"), std::string::npos) << text(7);
  EXPECT_NE(text(9).find("abort 0x6098:00 homing method: 0x06020000"), std::string::npos) << text(9);
  EXPECT_EQ(text(10), "SDO request: write 0x1600:01 RPDO1 mapping = 0x6040:00 16 bits (controlword)");
  EXPECT_EQ(text(12), "RPDO1: controlword = 0x001f (enable operation, new set-point)");
  EXPECT_NE(text(13).find("mapping not in the log"), std::string::npos) << text(13);
  EXPECT_NE(text(14).find("0x8611"), std::string::npos) << text(14);
  EXPECT_EQ(t.frames[14].node, 1);
  EXPECT_NEAR(t.frames[2].t_s, 0.002, 1e-9);
  EXPECT_EQ(t.emcy, 1);
  EXPECT_EQ(t.sdo_aborts, 1);
  EXPECT_EQ(t.heartbeats.at(1), 6);
  ASSERT_EQ(t.gaps.size(), 1u);
  EXPECT_EQ(t.gaps[0].node, 1);
  EXPECT_NEAR(t.gaps[0].gap_ms, 350.0, 1e-6);
  EXPECT_NEAR(t.gaps[0].median_ms, 100.0, 1e-6);
  const std::string out = FormatCanopenTimeline(t);
  EXPECT_NE(out.find("heartbeat gap: node 1"), std::string::npos) << out;
  EXPECT_NE(out.find("20 frames, 1 EMCY, 1 SDO aborts"), std::string::npos) << out;
  EXPECT_EQ(FormatCanopenTimeline(t, 2).find("SDO request"), std::string::npos);  // node 2 has none
}

TEST(CanopenDecode, ObjectNames) {
  EXPECT_EQ(CanopenObjectName(0x6041), "statusword");
  EXPECT_EQ(CanopenObjectName(0x1A01), "TPDO2 mapping");
  EXPECT_EQ(CanopenObjectName(0x2345), "");
}

}  // namespace
}  // namespace ngarig::fw
