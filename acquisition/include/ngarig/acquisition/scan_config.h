#pragma once
// The scan's configuration file (`ngarig scan --config FILE`), YAML (or JSON), sections scan, checks,
// camera and drive: every key of the tables in option_tables.h and turntable_option_table.h (`ngarig
// config init` writes them all at their defaults, docs/rig-config.md), e.g.
//
//   scan:   {steps: 20, step_deg: 18, background_pass: false}
//   camera: {device: /dev/video0, width_px: 1280, height_px: 720, fourcc: MJPG, exposure: null}
//   drive:  {node_id: 1, profile_velocity_deg_s: 90, sdo_timeout_ms: 300}
//
// Every section and key is optional (defaults as in the Options structs); an unknown key or a wrong
// type is an InputError naming it (docs/acquisition.md).
#include <filesystem>
#include <string>
#include <vector>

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

// `--set SECTION.KEY=VALUE` (section scan, checks, camera or drive): sets one key through its table.
// Throws InputError naming the key and what is accepted; CheckScanConfig after the last one.
void SetScanConfigKey(ScanConfig& c, const std::string& section_key, const std::string& value);
// The same from one `SECTION.KEY=VALUE` word (an InputError when it is not of that form).
void SetScanConfigWord(ScanConfig& c, const std::string& word);
// The three structs' Check()s (out_dir aside); InputError prefixed with `source`.
void CheckScanConfig(const ScanConfig& c, const std::string& source);
// The four sections with every key at its value in `c` (YAML, block style): what ParseScanConfig reads
// back into the same options. `ngarig run` keeps it in the session as scan-config.yaml.
std::string ScanConfigYaml(const ScanConfig& c);
// Every key of the four sections, qualified ("drive.sdo_timeout_ms"), in config init's order.
std::vector<std::string> ScanConfigKeys();

}  // namespace ngarig::acq
