// The post-test check of every test binary that opens virtual CAN buses: a bus still open after a
// test (a leaked VirtualBus or an unjoined thread holding one) fails the binary. Header-only: the
// test support library does not link firmware_iface; the tests that include this do.
#pragma once

#include <string>

#include "ngarig/firmware_iface/virtual_bus.h"

namespace ngarig::test {

// "" when no virtual channel is open, else what is (for test::PostTestCheck).
inline std::string VirtualBusesStillOpen() {
  std::string open;
  for (auto& n : fw::LiveVirtualChannels()) open += n + " ";
  return open.empty() ? std::string() : "still open after the test: " + open;
}

}  // namespace ngarig::test
