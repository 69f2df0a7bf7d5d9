#pragma once
// The scan's configuration file (`ngarig scan --config FILE`), YAML (or JSON):
//
//   scan:   {steps: 20, step_deg: 18, extra_settle_ms: 200, flush_frames: 4, capture_retries: 3,
//            background_pass: false, move_timeout_s: 30, homing: home, return_to_zero: true,
//            position_tolerance_deg: 0.5, poll_interval_ms: 20}
//   checks: {enabled: true, black_mean_max: 8, black_p99_max: 24, saturated_level: 250,
//            saturated_fraction_max: 0.5, frozen: true, blur_ratio_min: 0.3, blur_min_history: 3}
//   camera: {device: /dev/video0, width_px: 1280, height_px: 720, fourcc: MJPG, exposure: 150, gain: 0,
//            white_balance_k: 4600, buffer_size: 1, require_locked: false}
//   drive:  {node_id: 1, motor_counts_per_rev: 4096, gear_ratio: 50, profile_velocity_deg_s: 90,
//            profile_acceleration_deg_s2: 180, profile_deceleration_deg_s2: 180, position_window_deg: 0.01,
//            window_time_ms: 10, settle_timeout_ms: 10000, homing_timeout_ms: 30000, heartbeat_period_ms: 100,
//            homing_method: 37, use_pdo: true}
//
// Every section and key is optional (defaults as in the Options structs); an unknown key or a wrong
// type is an InputError naming it (docs/acquisition.md).
#include <filesystem>
#include <string>

#include "ngarig/acquisition/scan_options.h"
#include "ngarig/acquisition/v4l2_camera.h"
#include "ngarig/firmware_iface/turntable.h"

namespace ngarig::acq {

struct ScanConfig {
  ScanOptions scan;            // out_dir is not read from the file (--out)
  V4l2CameraOptions camera;    // device: overridden by --camera
  fw::TurntableOptions drive;
};

// Parses YAML text; `source` names it in errors. Throws InputError.
ScanConfig ParseScanConfig(const std::string& text, const std::string& source = "<config>");
ScanConfig LoadScanConfig(const std::filesystem::path& path);

}  // namespace ngarig::acq
