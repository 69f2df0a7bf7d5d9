#include "ngarig/acquisition/scan_config.h"

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <fstream>
#include <functional>
#include <map>
#include <sstream>

#include "ngarig/acquisition/errors.h"
#include "ngarig/acquisition/yaml_config.h"
#include "ngarig/util/read_file.h"

namespace ngarig::acq {

namespace {


using yaml::As;
using yaml::Section;

#define NG_INT(field) {#field, [&](const YAML::Node& n, const std::string& w) { o.field = As<int>(n, w, "an integer"); }}
#define NG_DBL(field) {#field, [&](const YAML::Node& n, const std::string& w) { o.field = As<double>(n, w, "a number"); }}
#define NG_BOOL(field) {#field, [&](const YAML::Node& n, const std::string& w) { o.field = As<bool>(n, w, "true or false"); }}
#define NG_STR(field) {#field, [&](const YAML::Node& n, const std::string& w) { o.field = As<std::string>(n, w, "a string"); }}
#define NG_OPT(field) {#field, [&](const YAML::Node& n, const std::string& w) { o.field = As<double>(n, w, "a number"); }}
#define NG_MS(field, key) {key, [&](const YAML::Node& n, const std::string& w) { o.field = std::chrono::milliseconds(As<int64_t>(n, w, "an integer (ms)")); }}

}  // namespace

ScanConfig ParseScanConfig(const std::string& text, const std::string& source) {
  const YAML::Node root = yaml::Load(text, source);
  ScanConfig c;
  if (!root || root.IsNull()) return c;
  if (!root.IsMap()) throw InputError(source + ": expected a mapping with sections scan, checks, camera, drive");
  for (const auto& kv : root) {
    const std::string k = kv.first.as<std::string>();
    if (k != "scan" && k != "checks" && k != "camera" && k != "drive")
      throw InputError(fmt::format("{}: {}: unknown section (known: scan, checks, camera, drive)", source, k));
  }
  {
    ScanOptions& o = c.scan;
    Section(root, "scan", source,
            {NG_INT(steps), NG_DBL(step_deg), NG_DBL(extra_settle_ms), NG_INT(flush_frames), NG_INT(capture_retries),
             NG_BOOL(background_pass), NG_DBL(move_timeout_s), NG_BOOL(return_to_zero), NG_DBL(position_tolerance_deg),
             NG_DBL(poll_interval_ms),
             {"homing", [&](const YAML::Node& n, const std::string& w) {
                try {
                  o.homing = ParseHoming(As<std::string>(n, w, "a string"));
                } catch (const InputError& e) {
                  throw InputError(w + ": " + e.what());
                }
              }}});
  }
  {
    FrameCheckOptions& o = c.scan.checks;
    Section(root, "checks", source,
            {NG_BOOL(enabled), NG_DBL(black_mean_max), NG_DBL(black_p99_max), NG_DBL(saturated_level),
             NG_DBL(saturated_fraction_max), NG_BOOL(frozen), NG_DBL(blur_ratio_min), NG_INT(blur_min_history)});
  }
  {
    V4l2CameraOptions& o = c.camera;
    Section(root, "camera", source,
            {NG_STR(device), NG_INT(width_px), NG_INT(height_px), NG_STR(fourcc), NG_OPT(exposure), NG_OPT(gain),
             NG_OPT(white_balance_k), NG_INT(buffer_size), NG_INT(frame_timeout_ms), NG_INT(flagged_frames_tolerated), NG_BOOL(require_locked)});
  }
  {
    fw::TurntableOptions& o = c.drive;
    Section(root, "drive", source,
            {NG_INT(node_id),
             {"motor_counts_per_rev", [&](const YAML::Node& n, const std::string& w) {
                o.motor_counts_per_rev = As<uint32_t>(n, w, "a positive integer");
              }},
             NG_DBL(gear_ratio), NG_DBL(profile_velocity_deg_s), NG_DBL(profile_acceleration_deg_s2),
             NG_DBL(profile_deceleration_deg_s2), NG_DBL(position_window_deg),
             {"window_time_ms", [&](const YAML::Node& n, const std::string& w) {
                o.window_time_ms = As<uint32_t>(n, w, "a non-negative integer (ms)");
              }},
             NG_MS(settle_timeout, "settle_timeout_ms"), NG_MS(homing_timeout, "homing_timeout_ms"),
             NG_MS(heartbeat_period, "heartbeat_period_ms"), NG_DBL(heartbeat_consumer_factor),
             NG_MS(sdo_timeout, "sdo_timeout_ms"), NG_MS(boot_timeout, "boot_timeout_ms"), NG_INT(homing_method),
             NG_BOOL(use_pdo), NG_INT(sdo_retries), NG_MS(heartbeat_consumer_margin, "heartbeat_consumer_margin_ms"),
             NG_MS(state_timeout, "state_timeout_ms"), NG_MS(stop_timeout, "stop_timeout_ms"),
             NG_MS(sdo_poll_period, "sdo_poll_period_ms"), NG_MS(pdo_resend_period, "pdo_resend_period_ms"), NG_INT(homing_fallback_method), NG_INT(max_fault_resets),
             NG_BOOL(reset_communication_on_connect), NG_INT(master_node_id),
             NG_MS(master_heartbeat_period, "master_heartbeat_period_ms"), NG_DBL(drive_consumer_factor),
             NG_BOOL(drive_supervision), NG_INT(abort_connection_option), NG_BOOL(use_drive_pdo_mapping)});
  }
  // Check everything here so a bad file fails before any device is touched (out_dir comes later).
  ScanOptions probe = c.scan;
  if (probe.out_dir.empty()) probe.out_dir = "-";
  try {
    probe.Check();
    c.camera.Check();
    c.drive.Check();
  } catch (const std::invalid_argument& e) {
    throw InputError(fmt::format("{}: {}", source, e.what()));
  }
  return c;
}

#undef NG_INT
#undef NG_DBL
#undef NG_BOOL
#undef NG_STR
#undef NG_OPT
#undef NG_MS

ScanConfig LoadScanConfig(const std::filesystem::path& path) {
  const util::FileText f = util::ReadWholeFile(path, util::kMaxConfigFileBytes);
  if (!f.ok()) throw InputError(fmt::format("the configuration file {} {}", path.string(), f.error));
  return ParseScanConfig(f.text, path.string());
}

}  // namespace ngarig::acq
