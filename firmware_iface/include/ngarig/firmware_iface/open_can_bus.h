#pragma once
// The CAN bus chosen by name (issue #17), one factory shared by scan, drive, export and serve, as
// python-can's Bus(interface=...) does.
#include <memory>
#include <string>

#include "ngarig/firmware_iface/can_bus.h"

namespace ngarig::fw {

// The CAN bus `spec` names: "virtual:CHANNEL", the in-process virtual bus (every endpoint on CHANNEL in
// this process hears the others: tests, and a simulated drive or panel in the same process), or a
// SocketCAN interface ("can0", "vcan0"). Throws CanInitError (exit 3) when the interface cannot be
// opened, InputError (exit 2) for an empty name.
std::unique_ptr<CanBus> OpenCanBus(const std::string& spec);

}  // namespace ngarig::fw
