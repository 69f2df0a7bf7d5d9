#pragma once
// axes.json (docs/axes.schema.json, written by `ngarig plan`) -> the plain records the gripper
// export sends (fw::GripperPanel). Kept in app/ so firmware_iface never sees planner types.
#include <filesystem>
#include <string>

#include "ngarig/firmware_iface/gripper_export.h"

namespace ngarig::app {

// Which grasp frame of each axis to send: grasp.robot (through options.robot_from_table) or grasp.table.
struct AxesRecordOptions {
  fw::PanelFrame frame = fw::PanelFrame::kRobot;
  int max_axes = 0;  // send at most this many axes (the best ranks first); 0 = all, else 1..100
};

// Reads the JSON text of an axes.json. `source` names it in errors. Throws std::invalid_argument
// (exit code 2) naming the source, the axis and the missing or malformed field, for a file of
// another format or version, or a panel without axes. The records are not range-checked here:
// fw::CheckPanel does that with the CAN signal's limits.
fw::GripperPanel AxesJsonToPanel(const std::string& json_text, const std::string& source,
                                 const AxesRecordOptions& options = {});
fw::GripperPanel ReadAxesJson(const std::filesystem::path& path, const AxesRecordOptions& options = {});

}  // namespace ngarig::app
