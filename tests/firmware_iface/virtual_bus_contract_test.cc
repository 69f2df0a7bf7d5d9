// The CanBus contract (tests/firmware_iface/can_bus_contract.h) for the in-process virtual bus,
// bare and behind the candump-logging decorator (both log scopes).
#include <atomic>
#include <string>

#include "can_bus_contract.h"
#include "ngarig/firmware_iface/candump_log.h"
#include "ngarig/firmware_iface/virtual_bus.h"
#include "ngarig/test/virtual_bus_checks.h"

namespace ngarig::fw {
namespace {

const test::PostTestCheck kNoLeakedBuses("virtual CAN buses", test::VirtualBusesStillOpen);

std::string NextChannel() {
  static std::atomic<int> n{0};
  return "contract-" + std::to_string(n++);
}

test::CanBusBackend VirtualBackend() {
  test::CanBusBackend b;
  b.name = "virtual";
  b.make = [] {
    const std::string channel = NextChannel();
    test::CanBusEndpoints ep;
    ep.a = std::make_unique<VirtualBus>(channel);
    ep.b = std::make_unique<VirtualBus>(channel);
    return ep;
  };
  b.close = [](fw::CanBus& bus) { dynamic_cast<VirtualBus&>(bus).Close(); };
  return b;
}

struct LoggedPair {
  explicit LoggedPair(const std::string& channel) : va(channel), vb(channel) {}
  test::TempDir dir{"ngarig-logged-bus"};
  fw::CandumpLogger logger{dir / "can.log"};
  VirtualBus va, vb;
};

test::CanBusBackend LoggedBackend(fw::LogScope scope, const std::string& name) {
  test::CanBusBackend b;
  b.name = name;
  b.make = [scope] {
    auto pair = std::make_shared<LoggedPair>(NextChannel());
    fw::LoggingCanBusOptions o;
    o.log_iface = "vcan0";
    o.scope = scope;
    test::CanBusEndpoints ep;
    ep.owner = pair;
    ep.a = std::make_unique<fw::LoggingCanBus>(pair->va, pair->logger, o);
    ep.b = std::make_unique<fw::LoggingCanBus>(pair->vb, pair->logger, o);
    return ep;
  };
  b.close = [](fw::CanBus& bus) { dynamic_cast<VirtualBus&>(dynamic_cast<fw::LoggingCanBus&>(bus).wrapped()).Close(); };
  return b;
}

using test::CanBusContract;
INSTANTIATE_TEST_SUITE_P(VirtualBus, CanBusContract,
                         ::testing::Values(VirtualBackend(), LoggedBackend(fw::LogScope::kAllTraffic, "logged_all"),
                                           LoggedBackend(fw::LogScope::kDelivered, "logged_delivered")));

}  // namespace
}  // namespace ngarig::fw
