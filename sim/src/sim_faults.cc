// SimFaults: the simulated stack's faults in one file; BusOffSchedule: a timed bus-off of the channel.
#include "ngarig/sim/sim_faults.h"

#include <cmath>
#include <condition_variable>
#include <mutex>
#include <nlohmann/json.hpp>
#include <thread>

#include "ngarig/firmware_iface/error.h"
#include "ngarig/util/read_file.h"

namespace ngarig::sim {
namespace {

using json = nlohmann::json;
using std::chrono::milliseconds;

[[noreturn]] void Bad(const std::string& what) { throw fw::InputError("sim faults: " + what); }

constexpr long long kMaxWindowMs = 3'600'000;

milliseconds WindowMs(const json& v, const std::string& key, long long min) {
  if (!v.is_number()) Bad("'" + key + "' must be a number of milliseconds, got " + std::string(v.type_name()));
  const double ms = v.get<double>();
  if (!(ms >= static_cast<double>(min) && ms <= static_cast<double>(kMaxWindowMs)))
    Bad("'" + key + "' must be in " + std::to_string(min) + ".." + std::to_string(kMaxWindowMs) + " ms, got " + v.dump());
  return milliseconds(std::llround(ms));
}

fw::VirtualBusFaults BusFaults(const json& v, const std::string& key) {
  if (!v.is_object()) Bad("'" + key + "' must be an object of virtual bus faults, got " + std::string(v.type_name()));
  try {
    return fw::VirtualBusFaults::FromJson(v.dump());
  } catch (const fw::InputError& e) {
    Bad("'" + key + "': " + e.what());
  }
}

}  // namespace

void SimFaults::Check() const {
  drive.Check();
  try {
    bus_to_master.Check();
  } catch (const fw::InputError& e) {
    Bad(std::string("bus_to_master: ") + e.what());
  }
  try {
    bus_to_drive.Check();
  } catch (const fw::InputError& e) {
    Bad(std::string("bus_to_drive: ") + e.what());
  }
  if (bus_off_at && (bus_off_at->count() < 0 || bus_off_at->count() > kMaxWindowMs))
    Bad("bus_off.at_ms must be in 0.." + std::to_string(kMaxWindowMs) + " ms");
  if (bus_off_for && (bus_off_for->count() < 1 || bus_off_for->count() > kMaxWindowMs))
    Bad("bus_off.for_ms must be in 1.." + std::to_string(kMaxWindowMs) + " ms");
  if (bus_off_for && !bus_off_at) Bad("bus_off.for_ms needs bus_off.at_ms");
}

bool SimFaults::Any() const { return drive.Any() || bus_to_master.any() || bus_to_drive.any() || bus_off_at.has_value(); }

SimFaults SimFaults::FromJson(const std::string& json_text) {
  json j;
  try {
    j = json::parse(json_text);
  } catch (const json::exception& e) {  // syntax, or a number out of range (1e999)
    Bad(std::string("not valid JSON: ") + e.what());
  }
  if (!j.is_object()) Bad("the JSON must be an object of fault settings");
  SimFaults f;
  if (j.contains("bus_to_master")) {
    f.bus_to_master = BusFaults(j["bus_to_master"], "bus_to_master");
    j.erase("bus_to_master");
  }
  if (j.contains("bus_to_drive")) {
    f.bus_to_drive = BusFaults(j["bus_to_drive"], "bus_to_drive");
    j.erase("bus_to_drive");
  }
  if (j.contains("bus_off")) {
    const json& b = j["bus_off"];
    if (!b.is_object()) Bad("'bus_off' must be an object {\"at_ms\": T, \"for_ms\": D}, got " + std::string(b.type_name()));
    for (const auto& [key, v] : b.items()) {
      if (key == "at_ms")
        f.bus_off_at = WindowMs(v, "bus_off.at_ms", 0);
      else if (key == "for_ms")
        f.bus_off_for = WindowMs(v, "bus_off.for_ms", 1);
      else
        Bad("unknown key 'bus_off." + key + "' (known: at_ms, for_ms)");
    }
    if (!f.bus_off_at) Bad("'bus_off' needs at_ms");
    j.erase("bus_off");
  }
  f.drive = SimDriveFaults::FromJson(j.dump());  // the rest: the drive's faults (unknown keys named there)
  f.Check();
  return f;
}

SimFaults SimFaults::FromJsonFile(const std::filesystem::path& path) {
  const util::FileText t = util::ReadWholeFile(path, util::kMaxConfigFileBytes);
  if (!t.ok()) throw fw::InputError("sim faults: the faults file " + path.string() + " " + t.error);
  try {
    return FromJson(t.text);
  } catch (const fw::InputError& e) {
    throw fw::InputError(std::string(e.what()) + " (in " + path.string() + ")");
  }
}

std::string SimFaults::ToJson() const {
  json j = json::parse(drive.ToJson());
  j["bus_to_master"] = json::parse(bus_to_master.ToJson());
  j["bus_to_drive"] = json::parse(bus_to_drive.ToJson());
  if (bus_off_at) {
    j["bus_off"]["at_ms"] = bus_off_at->count();
    if (bus_off_for) j["bus_off"]["for_ms"] = bus_off_for->count();
  }
  return j.dump(2);
}

struct BusOffSchedule::Impl {
  std::mutex mu;
  std::condition_variable cv;
  bool quit = false;
  std::thread thread;
};

BusOffSchedule::BusOffSchedule(fw::VirtualBus& bus, const SimFaults& faults) : impl_(std::make_unique<Impl>()) {
  if (!faults.bus_off_at) return;
  const auto start = std::chrono::steady_clock::now();
  const auto on = start + *faults.bus_off_at;
  const std::optional<std::chrono::steady_clock::time_point> off =
      faults.bus_off_for ? std::optional(on + *faults.bus_off_for) : std::nullopt;
  Impl* impl = impl_.get();
  impl_->thread = std::thread([impl, &bus, on, off] {
    std::unique_lock lk(impl->mu);
    if (impl->cv.wait_until(lk, on, [impl] { return impl->quit; })) return;
    bus.SetChannelBusOff(true);
    if (!off) return;
    if (impl->cv.wait_until(lk, *off, [impl] { return impl->quit; })) return;
    bus.SetChannelBusOff(false);
  });
}

BusOffSchedule::~BusOffSchedule() {
  {
    std::lock_guard lk(impl_->mu);
    impl_->quit = true;
  }
  impl_->cv.notify_all();
  if (impl_->thread.joinable()) impl_->thread.join();
}

}  // namespace ngarig::sim
