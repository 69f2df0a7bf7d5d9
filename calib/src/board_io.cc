// Board layout files (JSON / YAML) and the shared JSON-or-YAML reader.
#include <yaml-cpp/yaml.h>

#include <climits>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "ngarig/calib/board.h"
#include "ngarig/util/atomic_write.h"
#include "ngarig/util/read_file.h"
#include "ngarig/util/yaml_guard.h"

namespace ngarig::calib {
namespace {

using nlohmann::json;

json YamlToJson(const YAML::Node& n) {
  switch (n.Type()) {
    case YAML::NodeType::Null:
    case YAML::NodeType::Undefined:
      return nullptr;
    case YAML::NodeType::Scalar: {
      const std::string s = n.Scalar();
      if (n.Tag() == "!") return s;  // quoted: a string
      if (s == "true" || s == "True" || s == "TRUE") return true;
      if (s == "false" || s == "False" || s == "FALSE") return false;
      if (s == "null" || s == "~") return nullptr;
      try {
        std::size_t used = 0;
        const long long i = std::stoll(s, &used);
        if (used == s.size()) return i;
      } catch (...) {
      }
      try {
        std::size_t used = 0;
        const double d = std::stod(s, &used);
        if (used == s.size()) return d;
      } catch (...) {
      }
      return s;
    }
    case YAML::NodeType::Sequence: {
      json a = json::array();
      for (const auto& e : n) a.push_back(YamlToJson(e));
      return a;
    }
    case YAML::NodeType::Map: {
      json o = json::object();
      for (const auto& kv : n) o[kv.first.as<std::string>()] = YamlToJson(kv.second);
      return o;
    }
  }
  return nullptr;
}

// Strict field access: unknown keys are errors (they are usually typos).
class Fields {
 public:
  Fields(const json& j, std::string where) : j_(j), where_(std::move(where)) {
    if (!j_.is_object()) throw InputError(where_ + ": expected an object");
  }
  void Known(std::initializer_list<const char*> keys) const {
    std::set<std::string> k(keys.begin(), keys.end());
    for (auto it = j_.begin(); it != j_.end(); ++it)
      if (!k.count(it.key())) {
        std::string list;
        for (const auto& s : k) list += (list.empty() ? "" : ", ") + s;
        throw InputError(where_ + ": unknown field '" + it.key() + "' (known: " + list + ")");
      }
  }
  bool Has(const char* k) const { return j_.contains(k); }
  // An integer that fits an int (get<int>() would narrow 4294967298 to 2 without a word).
  int CheckedInt(const json& v, const char* k) const {
    const bool fits = v.is_number_unsigned() ? v.get<std::uint64_t>() <= static_cast<std::uint64_t>(INT_MAX)
                                             : v.get<std::int64_t>() >= INT_MIN && v.get<std::int64_t>() <= INT_MAX;
    if (!fits) throw InputError(where_ + ": " + k + " = " + v.dump() + " is out of range");
    return v.get<int>();
  }
  const json& Raw(const char* k) const { return j_.at(k); }
  double Number(const char* k, double def) const {
    if (!j_.contains(k)) return def;
    if (!j_[k].is_number()) throw InputError(where_ + ": " + k + " must be a number");
    return j_[k].get<double>();
  }
  int Int(const char* k, int def) const {
    if (!j_.contains(k)) return def;
    if (!j_[k].is_number_integer()) throw InputError(where_ + ": " + k + " must be an integer");
    return CheckedInt(j_[k], k);
  }
  bool Bool(const char* k, bool def) const {
    if (!j_.contains(k)) return def;
    if (!j_[k].is_boolean()) throw InputError(where_ + ": " + k + " must be true or false");
    return j_[k].get<bool>();
  }
  std::string String(const char* k, const std::string& def) const {
    if (!j_.contains(k)) return def;
    if (!j_[k].is_string()) throw InputError(where_ + ": " + k + " must be a string");
    return j_[k].get<std::string>();
  }
  std::vector<double> Numbers(const char* k, std::size_t n) const {
    const json& a = j_.at(k);
    if (!a.is_array() || a.size() != n) throw InputError(where_ + ": " + k + " must be an array of " + std::to_string(n) + " numbers");
    std::vector<double> v;
    for (const auto& e : a) {
      if (!e.is_number()) throw InputError(where_ + ": " + k + " must hold numbers");
      v.push_back(e.get<double>());
    }
    return v;
  }
  const std::string& where() const { return where_; }

 private:
  const json& j_;
  std::string where_;
};

Eigen::Isometry3d PoseFromJson(const json& j, const std::string& where) {
  Fields f(j, where);
  if (f.Has("R") || f.Has("t")) {
    f.Known({"R", "t"});
    const auto R = f.Numbers("R", 9), t = f.Numbers("t", 3);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) T.linear()(r, c) = R[3 * r + c];
    T.translation() = Eigen::Vector3d(t[0], t[1], t[2]);
    return T;
  }
  f.Known({"position_m", "yaw_deg", "tilt_deg"});
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  if (f.Has("position_m")) {
    const auto v = f.Numbers("position_m", 3);
    p = {v[0], v[1], v[2]};
  }
  return BoardPose(p, f.Number("yaw_deg", 0.0), f.Number("tilt_deg", 0.0));
}

json PoseToJson(const Eigen::Isometry3d& T) {
  json R = json::array(), t = json::array();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) R.push_back(std::abs(T.linear()(r, c)) < 1e-15 ? 0.0 : T.linear()(r, c));
  for (int k = 0; k < 3; ++k) t.push_back(std::abs(T.translation()[k]) < 1e-15 ? 0.0 : T.translation()[k]);
  return {{"R", R}, {"t", t}};
}

BoardLayout FromJson(const json& j, const std::string& source) {
  Fields top(j, source);
  top.Known({"format", "version", "family", "boards"});
  if (top.Has("format") && top.String("format", "") != "ngarig-board-layout")
    throw InputError(source + ": format must be \"ngarig-board-layout\"");
  if (top.Int("version", 1) != 1) throw InputError(source + ": only version 1 of the board layout format exists");
  BoardLayout L;
  L.family = TagFamilyFromName(top.String("family", "tag36h11"));
  if (!top.Has("boards") || !top.Raw("boards").is_array())
    throw InputError(source + ": \"boards\" must be an array of boards");
  int i = 0;
  for (const json& bj : top.Raw("boards")) {
    Fields f(bj, source + ": boards[" + std::to_string(i) + "]");
    f.Known({"name", "kind", "rows", "cols", "spacing_m", "count", "radius_m", "start_deg", "tag_size_m", "margin_m",
             "first_id", "ids", "labels", "table_from_board"});
    Board b;
    b.name = f.String("name", "board" + std::to_string(i));
    const std::string kind = f.String("kind", "grid");
    if (kind == "grid") b.kind = BoardKind::kGrid;
    else if (kind == "ring") b.kind = BoardKind::kRing;
    else throw InputError(f.where() + ": kind must be \"grid\" or \"ring\", got \"" + kind + "\"");
    b.rows = f.Int("rows", b.rows);
    b.cols = f.Int("cols", b.cols);
    b.spacing_m = f.Number("spacing_m", b.spacing_m);
    b.count = f.Int("count", b.count);
    b.radius_m = f.Number("radius_m", b.radius_m);
    b.start_deg = f.Number("start_deg", b.start_deg);
    b.tag_size_m = f.Number("tag_size_m", b.tag_size_m);
    b.margin_m = f.Number("margin_m", b.margin_m);
    b.first_id = f.Int("first_id", b.first_id);
    b.labels = f.Bool("labels", b.labels);
    if (f.Has("ids")) {
      const json& a = f.Raw("ids");
      if (!a.is_array()) throw InputError(f.where() + ": ids must be an array of integers");
      for (const auto& e : a) {
        if (!e.is_number_integer()) throw InputError(f.where() + ": ids must be integers");
        b.ids.push_back(f.CheckedInt(e, "ids"));
      }
    }
    if (f.Has("table_from_board")) b.table_from_board = PoseFromJson(f.Raw("table_from_board"), f.where() + ".table_from_board");
    L.boards.push_back(b);
    ++i;
  }
  try {
    L.Check();
  } catch (const InputError& e) {
    throw InputError(source + ": " + e.what());
  }
  return L;
}

}  // namespace

std::string ConfigFileToJsonText(const std::filesystem::path& path) {
  const util::FileText file = util::ReadWholeFile(path, util::kMaxConfigFileBytes);
  if (!file.ok()) throw InputError(path.string() + ": " + file.error);
  std::stringstream s;
  s << file.text;
  const std::string ext = path.extension().string();
  if (ext == ".yaml" || ext == ".yml") {
    if (const std::string problem = util::CheckYamlText(s.str()); !problem.empty())
      throw InputError(path.string() + ": " + problem);
    try {
      return YamlToJson(YAML::Load(s.str())).dump();
    } catch (const YAML::Exception& e) {
      throw InputError(path.string() + ": YAML error at line " + std::to_string(e.mark.line + 1) + ": " + e.msg);
    }
  }
  return s.str();
}

BoardLayout BoardLayoutFromJsonText(const std::string& text, const std::string& source) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {  // syntax, or a number out of range (1e999)
    throw InputError(source + ": not valid JSON: " + e.what());
  }
  return FromJson(j, source);
}

BoardLayout LoadBoardLayout(const std::filesystem::path& path) {
  if (path == "default") return DefaultRigLayout();
  return BoardLayoutFromJsonText(ConfigFileToJsonText(path), path.string());
}

std::string BoardLayoutToJsonText(const BoardLayout& L) {
  json j;
  j["format"] = "ngarig-board-layout";
  j["version"] = 1;
  j["family"] = L.Family().name;
  j["boards"] = json::array();
  for (const Board& b : L.boards) {
    json o;
    o["name"] = b.name;
    o["kind"] = b.kind == BoardKind::kGrid ? "grid" : "ring";
    if (b.kind == BoardKind::kGrid) {
      o["rows"] = b.rows;
      o["cols"] = b.cols;
      o["spacing_m"] = b.spacing_m;
    } else {
      o["count"] = b.count;
      o["radius_m"] = b.radius_m;
      o["start_deg"] = b.start_deg;
    }
    o["tag_size_m"] = b.tag_size_m;
    o["margin_m"] = b.margin_m;
    if (b.ids.empty()) o["first_id"] = b.first_id;
    else o["ids"] = b.ids;
    o["labels"] = b.labels;
    o["table_from_board"] = PoseToJson(b.table_from_board);
    j["boards"].push_back(o);
  }
  return j.dump(2) + "\n";
}

void SaveBoardLayout(const BoardLayout& layout, const std::filesystem::path& path) {
  util::WriteFileAtomic(path, BoardLayoutToJsonText(layout));
}

}  // namespace ngarig::calib
