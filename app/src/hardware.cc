#include "ngarig/app/hardware.h"

#include "ngarig/firmware_iface/error.h"
#include "ngarig/firmware_iface/socketcan_bus.h"
#include "ngarig/sim/virtual_bus.h"

namespace ngarig::app {

std::unique_ptr<fw::CanBus> OpenCanBus(const std::string& spec) {
  static const std::string kVirtual = "virtual:";
  if (spec.rfind(kVirtual, 0) == 0) {
    const std::string channel = spec.substr(kVirtual.size());
    if (channel.empty()) throw fw::InputError("CAN bus 'virtual:': name the channel (virtual:NAME)");
    return std::make_unique<sim::VirtualBus>(channel);
  }
  if (spec.empty()) throw fw::InputError("no CAN interface given (e.g. can0, vcan0, or virtual:NAME)");
  fw::SocketCanOptions so;
  so.interface = spec;
  return std::make_unique<fw::SocketCanBus>(so);
}

}  // namespace ngarig::app
