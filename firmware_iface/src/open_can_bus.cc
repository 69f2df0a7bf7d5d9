#include "ngarig/firmware_iface/open_can_bus.h"

#include "ngarig/firmware_iface/error.h"
#include "ngarig/firmware_iface/socketcan_bus.h"
#include "ngarig/firmware_iface/virtual_bus.h"

namespace ngarig::fw {

std::unique_ptr<CanBus> OpenCanBus(const std::string& spec) {
  static const std::string kVirtual = "virtual:";
  if (spec.rfind(kVirtual, 0) == 0) {
    const std::string channel = spec.substr(kVirtual.size());
    if (channel.empty()) throw InputError("CAN bus 'virtual:': name the channel (virtual:NAME)");
    return std::make_unique<VirtualBus>(channel);
  }
  if (spec.empty()) throw InputError("no CAN interface given (e.g. can0, vcan0, or virtual:NAME)");
  SocketCanOptions so;
  so.interface = spec;
  return std::make_unique<SocketCanBus>(so);
}

}  // namespace ngarig::fw
