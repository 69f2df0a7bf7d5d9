#pragma once
// A CiA 301 / CiA 402 reading of a candump log (issue #22, `ngarig canlog decode`): each frame as a
// line of the scan's timeline (NMT, SYNC, EMCY with its code's name, SDO requests and responses with
// the object's name and the value decoded, PDOs through the mapping the log itself configured,
// heartbeats with the NMT state), and the heartbeat gaps per node. For people debugging a real drive
// and for reading the fault rows of a test.
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "ngarig/firmware_iface/can_frame.h"

namespace ngarig::fw {

// The name of a CiA 301 / 402 object ngarig uses ("statusword", "producer heartbeat time"), or ""
// when unknown.
std::string CanopenObjectName(uint16_t index);

struct DecodedFrame {
  double t_s = 0;       // seconds since the log's first frame
  uint32_t cob_id = 0;
  int node = 0;         // 0: broadcast / not node-specific
  std::string kind;     // "NMT", "SYNC", "EMCY", "SDO request", "SDO response", "RPDO1".."TPDO4", "heartbeat", "other"
  std::string text;     // what it says, decoded
};

struct HeartbeatGap {
  int node = 0;
  double at_s = 0;      // when the late heartbeat came (since the first frame)
  double gap_ms = 0;    // since the previous one
  double median_ms = 0; // the node's median interval
};

struct CanopenTimeline {
  std::vector<DecodedFrame> frames;
  std::vector<HeartbeatGap> gaps;          // intervals over 1.5 x the node's median
  std::map<int, int> heartbeats;           // per node
  std::map<int, double> median_period_ms;  // per node
  int emcy = 0, sdo_aborts = 0;
};

// Decodes the records in order. Frames with 29-bit identifiers, RTR and error frames are "other".
CanopenTimeline DecodeCanopenLog(const std::vector<CandumpRecord>& records);

// The timeline as text: one line per frame ("+12.345678 s  node 1  SDO request   write 0x6040:00
// controlword = 0x000f (enable operation)"), then a summary with the heartbeat gaps. `node` > 0
// keeps that node's frames (and the broadcasts); `frames` false prints the summary only.
std::string FormatCanopenTimeline(const CanopenTimeline& t, int node = 0, bool frames = true);

}  // namespace ngarig::fw
