#pragma once
// The faults of the whole simulated stack behind `--sim-faults FILE` (scan, run, drive; docs/sim-drive.md):
// the drive's own (SimDriveFaults: the file's top-level keys, as before), each direction of the virtual
// bus (VirtualBusFaults, as objects "bus_to_master" and "bus_to_drive"), and a bus-off of the whole
// channel for a while ("bus_off": {"at_ms": T, "for_ms": D}; no for_ms: for good).
#include <chrono>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>

#include "ngarig/sim/sim_drive.h"
#include "ngarig/firmware_iface/virtual_bus.h"

namespace ngarig::sim {

struct SimFaults {
  SimDriveFaults drive;            // the top-level keys
  fw::VirtualBusFaults bus_to_master;  // "bus_to_master": on what ngarig receives (the drive's frames)
  fw::VirtualBusFaults bus_to_drive;   // "bus_to_drive": on what the drive receives (ngarig's frames)
  // The whole channel bus-off (a shorted bus: every Send throws, CAN_ERR_BUSOFF to everyone) from this
  // time after the stack starts (0..3600000 ms), for bus_off_for (1..3600000 ms; nullopt: for good).
  std::optional<std::chrono::milliseconds> bus_off_at;
  std::optional<std::chrono::milliseconds> bus_off_for;

  // Throws fw::InputError naming the field (with its object: "bus_to_master.drop_rate") and the range.
  void Check() const;
  bool Any() const;
  static SimFaults FromJson(const std::string& json_text);
  // As FromJson; the message names the file. A folder, a missing file or a huge one: fw::InputError.
  static SimFaults FromJsonFile(const std::filesystem::path& path);
  std::string ToJson() const;
};

// Puts the channel of `bus` into bus-off at faults.bus_off_at after construction and out of it
// bus_off_for later, in real time, on its own thread (the simulated stack's edge: the protocol code
// under test only sees the bus). Nothing happens when bus_off_at is unset. Joins on destruction.
class BusOffSchedule {
 public:
  BusOffSchedule(fw::VirtualBus& bus, const SimFaults& faults);
  ~BusOffSchedule();
  BusOffSchedule(const BusOffSchedule&) = delete;
  BusOffSchedule& operator=(const BusOffSchedule&) = delete;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace ngarig::sim
