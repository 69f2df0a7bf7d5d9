#pragma once
// The rig configuration of `ngarig run` / `ngarig serve` (`ngarig config init > rig.yaml`), one YAML
// file for every stage (docs/rig-config.md):
//
//   scan, checks, camera, drive   the scan's sections, exactly as `ngarig scan --config` reads them
//                                 (acquisition/include/ngarig/acquisition/scan_config.h)
//   rig                           where the rig is: can_interface, camera_device, sim_rig (a sim rig file)
//   calibration                   board layout file (default: the session's / the sim rig's)
//   reconstruction                the reconstruction options `ngarig reconstruct` takes
//   plan                          the planner: gripper opening, friction, finger size, panel size, any
//                                 NgaOptions field by name (SI units), robot_from_table
//   export                        where the axes go: none, jsonl (a file) or can (the gripper controller)
//   serve                         appliance mode: the CAN interface and node of the panel button
//
// Parsing checks everything — unknown keys and out-of-range values are InputErrors naming the key —
// before any device is touched. `ngarig run` hands each stage its part as typed options (stages.h).
#include <filesystem>
#include <string>
#include <vector>

#include "ngarig/calib/calibrate.h"
#include "ngarig/calib/detect.h"
#include "ngarig/planner/nga_options.h"
#include "ngarig/planner/reconstruction_options.h"
#include "ngarig/app/stages.h"

namespace ngarig::app {

struct RigConfig {
  std::string source = "<defaults>";  // the file it came from, for messages
  std::string scan_yaml;              // the scan/checks/camera/drive sections, as YAML text
  bool background_pass_given = false; // scan.background_pass is in the file (else `run --sim` turns it on)
  // rig
  std::string can_interface;          // empty: give --can
  std::string camera_device;          // empty: give --camera
  std::string sim_rig;                // empty: the embedded default rig
  // calibration
  std::string layout;                 // board layout file; empty: the session's own
  double border_px = 3.0;             // tags with a corner nearer the image border are dropped, px
  calib::DetectorOptions detector;    // every detector_* key (calib/option_table.h), checked
  calib::CalibrationOptions calibration;  // every other key of the section, checked
  // reconstruction: the options `ngarig reconstruct` takes, parsed and checked
  planner::ReconstructionOptions reconstruction;
  // plan: the planner's options, the profile applied first and the other keys over it
  planner::NgaProfile plan_profile = planner::NgaProfile::kScan;
  planner::NgaOptions plan = [] {
    planner::NgaOptions o;
    planner::ApplyNgaProfile(o, planner::NgaProfile::kScan);
    return o;
  }();
  std::string robot_from_table_json;  // {"R": [9], "t": [3]} when given (also in plan.robot_from_table)
  // export
  std::string export_target = "jsonl";  // none | jsonl | can
  std::string export_interface;         // can: the gripper controller's bus (default: rig.can_interface)
  int export_node = 0;                  // can: 0 = the exporter's default
  std::string export_file = "axes.jsonl";  // jsonl: relative to the session folder
  // every other key of the section (ExportOptionFields: frame, max_axes, retransmit_ms, ...), checked;
  // its axes, can, jsonl and node are set by `run` from the keys above
  ExportStageOptions exporting;
  // serve
  std::string serve_interface;        // the panel button's bus (default: rig.can_interface)
  int serve_node = 0;                 // 0 = the protocol's default
};

// Parses and checks YAML text; `source` names it in errors. Throws InputError (exit 2).
RigConfig ParseRigConfig(const std::string& text, const std::string& source);
RigConfig LoadRigConfig(const std::filesystem::path& path);

// The documented default configuration (`ngarig config init`): every key, its default, its unit.
std::string DefaultRigConfigYaml();

}  // namespace ngarig::app
