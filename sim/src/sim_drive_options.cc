// SimDriveOptions / SimDriveFaults: checks and the JSON form of the faults.
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "ngarig/firmware_iface/error.h"
#include "ngarig/sim/sim_drive.h"
#include "ngarig/util/read_file.h"

namespace ngarig::sim {
namespace {

using nlohmann::json;

[[noreturn]] void Bad(const std::string& what) { throw fw::InputError("sim drive: " + what); }

std::string Hex(uint32_t v, int digits = 4) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "0x%0*X", digits, v);
  return buf;
}

// A JSON value that must be a non-negative integer (or, for codes, a "0x..." string).
uint64_t GetUnsigned(const json& v, const std::string& key, uint64_t max, bool allow_hex_string) {
  if (v.is_number_unsigned()) {
    const uint64_t u = v.get<uint64_t>();
    if (u > max) Bad("faults: '" + key + "' must be at most " + std::to_string(max) + ", got " + std::to_string(u));
    return u;
  }
  if (v.is_number_integer()) Bad("faults: '" + key + "' must not be negative");
  if (v.is_number_float()) {
    const double d = v.get<double>();
    if (d < 0 || d != std::floor(d) || d > static_cast<double>(max))
      Bad("faults: '" + key + "' must be a whole number in 0.." + std::to_string(max));
    return static_cast<uint64_t>(d);
  }
  if (allow_hex_string && v.is_string()) {
    const std::string s = v.get<std::string>();
    size_t pos = 0;
    uint64_t u = 0;
    try {
      u = std::stoull(s, &pos, 0);
    } catch (const std::exception&) {
      pos = 0;
    }
    if (pos == 0 || pos != s.size()) Bad("faults: '" + key + "' is not a number: \"" + s + "\"");
    if (u > max) Bad("faults: '" + key + "' must be at most " + Hex(static_cast<uint32_t>(max)) + ", got " + s);
    return u;
  }
  Bad("faults: '" + key + "' must be " + (allow_hex_string ? "a number or a \"0x...\" string" : "a number"));
}

double GetDouble(const json& v, const std::string& key) {
  if (!v.is_number()) Bad("faults: '" + key + "' must be a number");
  const double d = v.get<double>();
  if (!std::isfinite(d)) Bad("faults: '" + key + "' must be finite");
  return d;
}

std::chrono::milliseconds GetMs(const json& v, const std::string& key) {
  return std::chrono::milliseconds(static_cast<int64_t>(GetUnsigned(v, key, 86'400'000, false)));
}

void CheckMs(const std::optional<std::chrono::milliseconds>& t, const char* name, int64_t max_ms) {
  if (t && (t->count() < 0 || t->count() > max_ms))
    Bad(std::string("faults.") + name + " must be in 0.." + std::to_string(max_ms) + " ms, got " +
        std::to_string(t->count()));
}

void CheckMs(std::chrono::milliseconds t, const char* name, int64_t min_ms, int64_t max_ms) {
  if (t.count() < min_ms || t.count() > max_ms)
    Bad(std::string(name) + " must be in " + std::to_string(min_ms) + ".." + std::to_string(max_ms) + " ms, got " +
        std::to_string(t.count()));
}

void CheckPositive(double v, const char* name) {
  if (!std::isfinite(v) || v <= 0) Bad(std::string(name) + " must be a finite number > 0");
}

}  // namespace

void SimDriveFaults::Check() const {
  constexpr int64_t kDay = 86'400'000;
  CheckMs(fault_at, "fault_at_ms", kDay);
  CheckMs(stall_at, "stall_at_ms", kDay);
  CheckMs(reboot_at, "reboot_at_ms", kDay);
  CheckMs(heartbeat_stops_at, "heartbeat_stops_at_ms", kDay);
  CheckMs(sdo_latency, "sdo_latency_ms", 60'000);
  for (auto [v, name] : {std::pair{fault_at_position_counts, "fault_at_position_counts"},
                         std::pair{stall_at_position_counts, "stall_at_position_counts"}})
    if (v && (!std::isfinite(*v) || std::fabs(*v) > 2147483647.0))
      Bad(std::string("faults.") + name + " must be a finite int32 position");
  if (overload_max_velocity_counts_s && !(*overload_max_velocity_counts_s >= 0 &&
                                          std::isfinite(*overload_max_velocity_counts_s)))
    Bad("faults.overload_max_velocity_counts_s must be a finite number >= 0");
  if (reboot_at_setpoint && *reboot_at_setpoint == 0) Bad("faults.reboot_at_setpoint must be >= 1 (1-based)");
  if (refuse_enable == RefuseEnable::kFault && refuse_enable_error_code == 0)
    Bad("faults.refuse_enable_error_code must not be 0 (0x0000 means 'no error')");
  if (fault_error_code == 0) Bad("faults.fault_error_code must not be 0 (0x0000 means 'no error')");
}

bool SimDriveFaults::Any() const {
  return refuse_enable != RefuseEnable::kNo || fault_at_position_counts || fault_at ||
         overload_max_velocity_counts_s || stall_at_position_counts || stall_at || reboot_at || reboot_at_setpoint ||
         heartbeat_stops_at || sdo_latency || homing_error || sdo_silent_after_setpoint || sdo_abort_index;
}

SimDriveFaults SimDriveFaults::FromJson(const std::string& json_text) {
  json j;
  try {
    j = json::parse(json_text);
  } catch (const json::exception& e) {  // syntax, or a number out of range (1e999)
    Bad(std::string("faults: not valid JSON: ") + e.what());
  }
  if (!j.is_object()) Bad("faults: the JSON must be an object of fault settings");
  static const std::set<std::string> kKeys = {
      "refuse_enable",          "refuse_enable_attempts", "refuse_enable_error_code", "fault_at_position_counts",
      "fault_at_ms",            "fault_error_code",       "overload_max_velocity_counts_s", "stall_at_position_counts",
      "stall_at_ms",            "reboot_at_ms",           "reboot_at_setpoint",       "heartbeat_stops_at_ms",
      "sdo_latency_ms",         "homing_error",           "sdo_silent_after_setpoint", "sdo_abort_index",
      "sdo_abort_after_setpoint"};
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (!kKeys.count(it.key())) {
      std::string known;
      for (const auto& k : kKeys) known += (known.empty() ? "" : ", ") + k;
      Bad("faults: unknown key '" + it.key() + "' (known: " + known + ")");
    }
  }
  SimDriveFaults f;
  if (j.contains("refuse_enable")) {
    const json& v = j["refuse_enable"];
    const std::string s = v.is_string() ? v.get<std::string>() : "";
    if (s == "no")
      f.refuse_enable = RefuseEnable::kNo;
    else if (s == "stay_switched_on")
      f.refuse_enable = RefuseEnable::kStaySwitchedOn;
    else if (s == "fault")
      f.refuse_enable = RefuseEnable::kFault;
    else
      Bad("faults: 'refuse_enable' must be \"no\", \"stay_switched_on\" or \"fault\", got " + v.dump());
  }
  if (j.contains("refuse_enable_attempts"))
    f.refuse_enable_attempts =
        static_cast<uint32_t>(GetUnsigned(j["refuse_enable_attempts"], "refuse_enable_attempts", 0xFFFFFFFF, false));
  if (j.contains("refuse_enable_error_code"))
    f.refuse_enable_error_code =
        static_cast<uint16_t>(GetUnsigned(j["refuse_enable_error_code"], "refuse_enable_error_code", 0xFFFF, true));
  if (j.contains("fault_at_position_counts"))
    f.fault_at_position_counts = GetDouble(j["fault_at_position_counts"], "fault_at_position_counts");
  if (j.contains("fault_at_ms")) f.fault_at = GetMs(j["fault_at_ms"], "fault_at_ms");
  if (j.contains("fault_error_code"))
    f.fault_error_code = static_cast<uint16_t>(GetUnsigned(j["fault_error_code"], "fault_error_code", 0xFFFF, true));
  if (j.contains("overload_max_velocity_counts_s"))
    f.overload_max_velocity_counts_s =
        GetDouble(j["overload_max_velocity_counts_s"], "overload_max_velocity_counts_s");
  if (j.contains("stall_at_position_counts"))
    f.stall_at_position_counts = GetDouble(j["stall_at_position_counts"], "stall_at_position_counts");
  if (j.contains("stall_at_ms")) f.stall_at = GetMs(j["stall_at_ms"], "stall_at_ms");
  if (j.contains("reboot_at_ms")) f.reboot_at = GetMs(j["reboot_at_ms"], "reboot_at_ms");
  if (j.contains("reboot_at_setpoint"))
    f.reboot_at_setpoint =
        static_cast<uint32_t>(GetUnsigned(j["reboot_at_setpoint"], "reboot_at_setpoint", 0xFFFFFFFF, false));
  if (j.contains("heartbeat_stops_at_ms")) f.heartbeat_stops_at = GetMs(j["heartbeat_stops_at_ms"], "heartbeat_stops_at_ms");
  if (j.contains("sdo_latency_ms")) f.sdo_latency = GetMs(j["sdo_latency_ms"], "sdo_latency_ms");
  if (j.contains("sdo_silent_after_setpoint"))
    f.sdo_silent_after_setpoint = static_cast<uint32_t>(
        GetUnsigned(j["sdo_silent_after_setpoint"], "sdo_silent_after_setpoint", 0xFFFFFFFF, false));
  if (j.contains("sdo_abort_index"))
    f.sdo_abort_index = static_cast<uint16_t>(GetUnsigned(j["sdo_abort_index"], "sdo_abort_index", 0xFFFF, true));
  if (j.contains("sdo_abort_after_setpoint"))
    f.sdo_abort_after_setpoint = static_cast<uint32_t>(
        GetUnsigned(j["sdo_abort_after_setpoint"], "sdo_abort_after_setpoint", 0xFFFFFFFF, false));
  if (j.contains("homing_error")) {
    if (!j["homing_error"].is_boolean()) Bad("faults: 'homing_error' must be true or false");
    f.homing_error = j["homing_error"].get<bool>();
  }
  f.Check();
  return f;
}

SimDriveFaults SimDriveFaults::FromJsonFile(const std::filesystem::path& path) {
  const util::FileText f = util::ReadWholeFile(path, util::kMaxConfigFileBytes);
  if (!f.ok()) Bad("the faults file " + path.string() + " " + f.error);
  try {
    return FromJson(f.text);
  } catch (const fw::InputError& e) {
    throw fw::InputError(std::string(e.what()) + " (in " + path.string() + ")");
  }
}

std::string SimDriveFaults::ToJson() const {
  json j = json::object();
  j["refuse_enable"] = refuse_enable == RefuseEnable::kNo               ? "no"
                       : refuse_enable == RefuseEnable::kStaySwitchedOn ? "stay_switched_on"
                                                                        : "fault";
  j["refuse_enable_attempts"] = refuse_enable_attempts;
  j["refuse_enable_error_code"] = Hex(refuse_enable_error_code);
  if (fault_at_position_counts) j["fault_at_position_counts"] = *fault_at_position_counts;
  if (fault_at) j["fault_at_ms"] = fault_at->count();
  j["fault_error_code"] = Hex(fault_error_code);
  if (overload_max_velocity_counts_s) j["overload_max_velocity_counts_s"] = *overload_max_velocity_counts_s;
  if (stall_at_position_counts) j["stall_at_position_counts"] = *stall_at_position_counts;
  if (stall_at) j["stall_at_ms"] = stall_at->count();
  if (reboot_at) j["reboot_at_ms"] = reboot_at->count();
  if (reboot_at_setpoint) j["reboot_at_setpoint"] = *reboot_at_setpoint;
  if (heartbeat_stops_at) j["heartbeat_stops_at_ms"] = heartbeat_stops_at->count();
  if (sdo_latency) j["sdo_latency_ms"] = sdo_latency->count();
  j["homing_error"] = homing_error;
  if (sdo_silent_after_setpoint) j["sdo_silent_after_setpoint"] = *sdo_silent_after_setpoint;
  if (sdo_abort_index) {
    j["sdo_abort_index"] = Hex(*sdo_abort_index);
    j["sdo_abort_after_setpoint"] = sdo_abort_after_setpoint;
  }
  return j.dump(2);
}

std::string ToString(SimDriveProfile p) {
  switch (p) {
    case SimDriveProfile::kDefault: return "default";
    case SimDriveProfile::kNoOptionalPpObjects: return "no_optional_pp_objects";
    case SimDriveProfile::kNoHoming: return "no_homing";
    case SimDriveProfile::kHeartbeatOff: return "heartbeat_off";
    case SimDriveProfile::kFixedPdo: return "fixed_pdo";
    case SimDriveProfile::kNoSupervision: return "no_supervision";
  }
  return "?";
}

const std::vector<SimDriveProfile>& AllSimDriveProfiles() {
  static const std::vector<SimDriveProfile> kAll = {
      SimDriveProfile::kDefault,      SimDriveProfile::kNoOptionalPpObjects, SimDriveProfile::kNoHoming,
      SimDriveProfile::kHeartbeatOff, SimDriveProfile::kFixedPdo,            SimDriveProfile::kNoSupervision};
  return kAll;
}

SimDriveProfile ParseSimDriveProfile(const std::string& name) {
  std::string known;
  for (SimDriveProfile p : AllSimDriveProfiles()) {
    if (ToString(p) == name) return p;
    known += (known.empty() ? "" : ", ") + ToString(p);
  }
  Bad("unknown drive profile '" + name + "' (known: " + known + ")");
}

void SimDriveOptions::Check() const {
  if (node_id < 1 || node_id > 127) Bad("node_id must be in 1..127, got " + std::to_string(node_id));
  if (counts_per_rev < 1 || counts_per_rev > (1 << 30))
    Bad("counts_per_rev must be in 1..1073741824, got " + std::to_string(counts_per_rev));
  CheckPositive(max_velocity_counts_s, "max_velocity_counts_s");
  CheckPositive(max_accel_counts_s2, "max_accel_counts_s2");
  if (max_velocity_counts_s > 2147483647.0) Bad("max_velocity_counts_s must be at most 2147483647");
  if (profile_velocity_counts_s < 1) Bad("profile_velocity_counts_s (0x6081) must be >= 1");
  if (profile_velocity_counts_s > max_velocity_counts_s)
    Bad("profile_velocity_counts_s (0x6081) must not exceed max_velocity_counts_s");
  if (profile_accel_counts_s2 < 1) Bad("profile_accel_counts_s2 (0x6083) must be >= 1");
  if (profile_decel_counts_s2 < 1) Bad("profile_decel_counts_s2 (0x6084) must be >= 1");
  if (quick_stop_decel_counts_s2 < 1) Bad("quick_stop_decel_counts_s2 (0x6085) must be >= 1");
  CheckMs(position_window_time, "position_window_time", 0, 65535);
  if (!(following_error_window_counts >= 0 && following_error_window_counts <= 4294967295.0))
    Bad("following_error_window_counts (0x6065) must be in 0..4294967295");
  CheckMs(following_error_timeout, "following_error_timeout", 0, 65535);
  CheckMs(heartbeat_period, "heartbeat_period", 0, 65535);
  CheckMs(tpdo_event_timer, "tpdo_event_timer", 0, 65535);
  if (tpdo_inhibit.count() < 0 || tpdo_inhibit.count() > 6'553'500 || tpdo_inhibit.count() % 100 != 0)
    Bad("tpdo_inhibit must be a multiple of 100 us in 0..6553500 us, got " + std::to_string(tpdo_inhibit.count()));
  if (sdo_latency.count() < 0 || sdo_latency.count() > 60'000'000)
    Bad("sdo_latency must be in 0..60000 ms, got " + std::to_string(sdo_latency.count()) + " us");
  CheckMs(sdo_server_timeout, "sdo_server_timeout", 1, 60'000);
  CheckMs(boot_time, "boot_time", 0, 60'000);
  CheckMs(homing_time, "homing_time", 0, 60'000);
  CheckMs(held_up_after, "held_up_after", 0, 60'000);
  if (!(servo_bandwidth_hz >= 1 && servo_bandwidth_hz <= 200)) Bad("servo_bandwidth_hz must be in 1..200 Hz");
  if (!(servo_damping >= 0.05 && servo_damping <= 2)) Bad("servo_damping must be in 0.05..2");
  if (device_name.empty() || device_name.size() > 255) Bad("device_name must be 1..255 characters");
  faults.Check();
}

}  // namespace ngarig::sim
