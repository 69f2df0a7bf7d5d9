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
  return {{"axes", o.axes.string()}, {"can", o.can},         {"jsonl", o.jsonl},
          {"frame", o.frame},        {"node", o.node},       {"max_axes", o.max_axes},
          {"retransmit_ms", o.retransmit_ms}, {"max_tries", o.max_tries}, {"timeout_s", o.timeout_s}};
}

}  // namespace ngarig::app
