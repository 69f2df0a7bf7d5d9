// The stages' effective options as JSON (run.json's stages[].options; ngarig/app/stages.h).
#include <nlohmann/json.hpp>

#include "ngarig/app/stages.h"
#include "option_json.h"
#include "ngarig/planner/reconstruction_option_table.h"

namespace ngarig::app {

using nlohmann::json;

// Every field of the table (planner/reconstruction_option_table.h), typed.
json ToJson(const planner::ReconstructionOptions& o) {
  json j = json::object();
  AddOptionsJson(planner::ReconstructionOptionFields(), o, j);
  return j;
}

json ToJson(const ReconstructStageOptions& o) {
  return {{"session", o.session.string()},         {"middlebury", o.middlebury},
          {"out", o.out.string()},                 {"truth", o.truth.string()},
          {"use_readme_box", o.use_readme_box},    {"all_views", o.all_views},
          {"pictures", o.pictures},                {"reconstruction", ToJson(o.reconstruction)}};
}

json ToJson(const PlanStageOptions& o) {
  json nga = json::object();
  for (const std::string& name : planner::NgaOptionNames()) nga[name] = planner::GetNgaOption(o.nga, name);
  json R = json::array(), t = json::array();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) R.push_back(o.nga.robot_from_table(r, c));
    t.push_back(o.nga.robot_from_table(r, 3));
  }
  nga["robot_from_table"] = {{"R", R}, {"t", t}};
  return {{"session", o.session.string()},
          {"mesh", o.mesh.string()},
          {"mesh_unit", o.mesh_unit},
          {"out", o.out.string()},
          {"render", o.render.string()},
          {"profile", planner::NgaProfileName(o.profile)},
          {"robot_from_table_file", o.robot_from_table_file.string()},
          {"nga", nga}};
}

json ToJson(const ExportStageOptions& o) {
  json j = {{"axes", o.axes.string()}, {"can", o.can}, {"jsonl", o.jsonl}, {"node", o.node}};
  AddOptionsJson(ExportOptionFields(), o, j);
  return j;
}

const std::vector<util::OptionField<ExportStageOptions>>& ExportOptionFields() {
  using O = ExportStageOptions;
  auto whole = [](const char* key, int O::*m, const char* unit, const char* help) {
    return util::IntegerOption<O>(key, util::Field(m), unit, help);
  };
  static const std::vector<util::OptionField<O>> fields = {
      {"frame", "name", "", "grasp frame sent: robot (through plan.robot_from_table) or table", {"robot", "table"},
       [](const O& o) { return o.frame; },
       [](O& o, const std::string& t) {
         if (t != "robot" && t != "table") throw util::InputError("'" + t + "' is not robot or table");
         o.frame = t;
       }},
      whole("max_axes", &O::max_axes, "axes", "send at most this many axes, best ranks first (0: all)"),
      whole("retransmit_ms", &O::retransmit_ms, "ms", "resend an unacknowledged frame after this long"),
      whole("max_tries", &O::max_tries, "sends", "sends of one frame before giving up (exit 3)"),
      whole("window", &O::window, "frames", "frames in flight beyond the controller's next expected one"),
      whole("max_attempts", &O::max_attempts, "transfers", "whole transfers when the controller rejects one"),
      util::NumberOption<O>("timeout_s", util::Field(&O::timeout_s), "s", "give up on the whole transfer after this long (exit 3)"),
  };
  return fields;
}

}  // namespace ngarig::app
