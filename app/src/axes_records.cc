#include "axes_records.h"

#include <fmt/format.h>

#include <algorithm>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

namespace ngarig::app {
namespace {

using nlohmann::json;

[[noreturn]] void Bad(const std::string& source, const std::string& why) {
  throw std::invalid_argument(source + ": " + why + " (an axes.json written by `ngarig plan`, docs/axes.schema.json)");
}

const json& Field(const json& obj, const char* key, const std::string& where, const std::string& source) {
  if (!obj.is_object() || !obj.contains(key)) Bad(source, where + " has no \"" + key + "\"");
  return obj.at(key);
}

double Number(const json& obj, const char* key, const std::string& where, const std::string& source) {
  const json& v = Field(obj, key, where, source);
  if (!v.is_number()) Bad(source, where + "." + key + " is not a number");
  return v.get<double>();
}

bool Boolean(const json& obj, const char* key, const std::string& where, const std::string& source) {
  const json& v = Field(obj, key, where, source);
  if (!v.is_boolean()) Bad(source, where + "." + key + " is not true or false");
  return v.get<bool>();
}

std::array<double, 3> Vec3(const json& obj, const char* key, const std::string& where, const std::string& source) {
  const json& v = Field(obj, key, where, source);
  if (!v.is_array() || v.size() != 3 || !v[0].is_number() || !v[1].is_number() || !v[2].is_number())
    Bad(source, where + "." + key + " is not an array of 3 numbers");
  return {v[0].get<double>(), v[1].get<double>(), v[2].get<double>()};
}

}  // namespace

fw::GripperPanel AxesJsonToPanel(const std::string& text, const std::string& source, const AxesRecordOptions& o) {
  if (o.max_axes < 0 || o.max_axes > fw::gripper::kMaxAxes)
    throw std::invalid_argument("max axes " + std::to_string(o.max_axes) + " is outside 0..100");
  json j;
  try {
    j = json::parse(text);
  } catch (const std::exception& e) {
    Bad(source, std::string("not JSON: ") + e.what());
  }
  if (!j.is_object() || !j.contains("format") || !j["format"].is_string() || j["format"].get<std::string>() != "ngarig-axes")
    Bad(source, "\"format\" is not \"ngarig-axes\"");
  if (!j.contains("version") || !j["version"].is_number_integer() || j["version"].get<int>() != 1)
    Bad(source, "\"version\" is not 1 (this ngarig reads version 1)");
  const json& axes = Field(j, "axes", "the file", source);
  if (!axes.is_array()) Bad(source, "\"axes\" is not an array");
  if (axes.empty()) Bad(source, "the panel has no axes (the planner found none): nothing to send");
  const char* frame_key = o.frame == fw::PanelFrame::kTable ? "table" : "robot";
  fw::GripperPanel panel;
  panel.frame = o.frame;
  for (size_t i = 0; i < axes.size(); ++i) {
    const json& a = axes[i];
    const std::string where = "axes[" + std::to_string(i) + "]";
    fw::AxisRecord r;
    const json& rank = Field(a, "rank", where, source);
    if (!rank.is_number_integer()) Bad(source, where + ".rank is not an integer");
    r.rank = rank.get<int>();
    const json& grasp = Field(Field(a, "grasp", where, source), frame_key, where + ".grasp", source);
    const std::string gw = where + ".grasp." + frame_key;
    r.position_m = Vec3(grasp, "position", gw, source);
    r.axis = Vec3(grasp, "axis", gw, source);
    r.approach = Vec3(grasp, "approach", gw, source);
    r.width_m = Number(a, "width_m", where, source);
    r.score_m2 = Number(a, "score_m2", where, source);
    r.eigen_gap = Number(a, "eigen_gap", where, source);
    r.ill_defined = Boolean(a, "ill_defined", where, source);
    r.segment_length_m = Number(Field(a, "segment", where, source), "length_m", where + ".segment", source);
    const json& checks = Field(a, "checks", where, source);
    const std::string cw = where + ".checks";
    r.passed = Boolean(checks, "passed", cw, source);
    r.contacts_found = Boolean(checks, "contacts_found", cw, source);
    r.force_closure = Boolean(checks, "force_closure", cw, source);
    r.width_ok = Boolean(checks, "width_ok", cw, source);
    r.plate_clear = Boolean(checks, "plate_clear", cw, source);
    r.worst_contact_angle_deg = Number(checks, "worst_contact_angle_deg", cw, source);
    r.epsilon = Number(checks, "epsilon", cw, source);
    // rank_weight: written since the continuous rank weight (issue #18); an older axes.json ranked an
    // ill-defined axis by options.ill_defined_rank_factor (0.5 when not recorded) and every other by 1.
    if (a.contains("rank_weight")) {
      r.rank_weight = Number(a, "rank_weight", where, source);
    } else {
      const json* opt = j.contains("options") && j["options"].is_object() ? &j["options"] : nullptr;
      const double factor = opt && opt->contains("ill_defined_rank_factor") && (*opt)["ill_defined_rank_factor"].is_number()
                                ? (*opt)["ill_defined_rank_factor"].get<double>()
                                : 0.5;
      r.rank_weight = r.ill_defined ? factor : 1.0;
    }
    panel.axes.push_back(r);
  }
  std::stable_sort(panel.axes.begin(), panel.axes.end(),
                   [](const fw::AxisRecord& x, const fw::AxisRecord& y) { return x.rank < y.rank; });
  // Ranks are 1, 2, 3, ... once each: the gripper controller takes the rank as the axis' identity
  // (duplicate ranks were accepted, issue #22).
  for (size_t i = 0; i < panel.axes.size(); ++i)
    if (panel.axes[i].rank != static_cast<int>(i) + 1)
      Bad(source, fmt::format("the axes' ranks must be 1..{} once each; rank {} {}", panel.axes.size(),
                              panel.axes[i].rank,
                              i > 0 && panel.axes[i].rank == panel.axes[i - 1].rank ? "appears twice" : "is out of sequence"));
  if (o.max_axes > 0 && panel.axes.size() > static_cast<size_t>(o.max_axes))
    panel.axes.resize(static_cast<size_t>(o.max_axes));
  return panel;
}

fw::GripperPanel ReadAxesJson(const std::filesystem::path& path, const AxesRecordOptions& options) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw std::invalid_argument("cannot read " + path.string() + ": check the path (an axes.json from `ngarig plan`)");
  std::ostringstream s;
  s << f.rdbuf();
  return AxesJsonToPanel(s.str(), path.string(), options);
}

}  // namespace ngarig::app
