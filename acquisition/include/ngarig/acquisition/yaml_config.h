#pragma once
// Helpers shared by the configuration-file parsers (acquisition's ScanConfig and
// app's RigConfig): typed reads of YAML scalars and "section of known keys"
// dispatch, both throwing acq::InputError messages that name the file, the
// section and the key ("rig.yaml: scan.views: expected an integer, got 'x'").
//
// This header exposes yaml-cpp, which is why ngarig_acquisition links yaml-cpp
// PUBLIC; it is a small library, unlike CGAL or apriltag, which stay private.

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "ngarig/acquisition/errors.h"
#include "ngarig/util/option_table.h"
#include "ngarig/util/yaml_guard.h"

namespace ngarig::acq::yaml {

// "SOURCE: SECTION.KEY", the prefix of every message about one key.
inline std::string Where(const std::string& source, const std::string& section, const std::string& key) {
  return fmt::format("{}: {}.{}", source, section, key);
}

// Reads a scalar as T; `type` is the human description used in the error
// ("an integer", "a number (mm)").
template <class T>
T As(const YAML::Node& n, const std::string& where, const char* type) {
  if (!n.IsScalar()) throw InputError(fmt::format("{}: expected {}", where, type));
  try {
    return n.as<T>();
  } catch (const YAML::Exception&) {
    throw InputError(fmt::format("{}: expected {}, got '{}'", where, type, n.Scalar()));
  }
}

// Called with the key's value and its Where() prefix.
using KeyHandler = std::function<void(const YAML::Node& value, const std::string& where)>;
// Called for keys not in the map (when given); otherwise unknown keys are rejected.
using OtherKeyHandler =
    std::function<void(const std::pair<YAML::Node, YAML::Node>& key_value, const std::string& where)>;

// Applies section `name` of `root` (absent or null: nothing happens) with one
// handler per allowed key. An unknown key is an InputError listing the known ones.
inline void Section(const YAML::Node& root, const char* name, const std::string& source,
                    const std::map<std::string, KeyHandler>& keys, const OtherKeyHandler& other = {}) {
  const YAML::Node s = root[name];
  if (!s || s.IsNull()) return;
  if (!s.IsMap()) throw InputError(fmt::format("{}: {}: expected a mapping of keys", source, name));
  for (const auto& kv : s) {
    const std::string key = kv.first.as<std::string>();
    const std::string where = Where(source, name, key);
    if (auto it = keys.find(key); it != keys.end()) {
      it->second(kv.second, where);
    } else if (other) {
      other(kv, where);
    } else {
      std::string known;
      for (const auto& [k, f] : keys) known += (known.empty() ? "" : ", ") + k;
      throw InputError(fmt::format("{}: unknown key (known: {})", where, known));
    }
  }
}

// A table field's value (util/option_table.h) as the field's `set` takes it: YAML's own forms (yes/no,
// 1e-3, null) read as YAML reads them, then handed over as text.
inline std::string OptionText(const std::string& kind, const YAML::Node& n, const std::string& where) {
  if (kind == "bool") return As<bool>(n, where, "true or false") ? "true" : "false";
  if (kind == "number") return util::FormatOptionNumber(As<double>(n, where, "a number"));
  if (kind == "optional_number")
    return n.IsNull() ? "null" : util::FormatOptionNumber(As<double>(n, where, "a number, or null (unset)"));
  if (kind == "integer") return std::to_string(As<int64_t>(n, where, "an integer"));
  if (kind == "box") return As<std::string>(n, where, "x0,y0,z0,x1,y1,z1 in metres, or \"\"");
  return As<std::string>(n, where, kind == "name" ? "a name" : "a string");
}

// Sets field `key` of `o` from a YAML value through the table; false when the table has no such key.
template <class O>
bool SetTableKey(const std::vector<util::OptionField<O>>& fields, O& o, const std::string& key,
                 const YAML::Node& value, const std::string& where) {
  const util::OptionField<O>* f = util::FindOption(fields, key);
  if (!f) return false;
  const std::string text = OptionText(f->kind, value, where);
  try {
    f->set(o, text);
  } catch (const std::invalid_argument& e) {
    throw InputError(fmt::format("{}: {}", where, e.what()));
  }
  return true;
}

// Section `name` of `root` read through an options table (every key of the table; `extra` for keys
// outside it). An unknown key is an InputError listing the known ones.
template <class O>
void TableSection(const YAML::Node& root, const char* name, const std::string& source,
                  const std::vector<util::OptionField<O>>& fields, O& o,
                  const std::map<std::string, KeyHandler>& extra = {}) {
  Section(root, name, source, extra, [&](const std::pair<YAML::Node, YAML::Node>& kv, const std::string& where) {
    if (SetTableKey(fields, o, kv.first.as<std::string>(), kv.second, where)) return;
    std::string known;
    for (const auto& [k, h] : extra) known += k + ", ";
    throw InputError(fmt::format("{}: unknown key (known: {}{})", where, known, util::OptionKeys(fields)));
  });
}

// Parses `text` as YAML, turning a syntax error into "SOURCE: not valid YAML: ...". Aliases,
// repeated keys, non-scalar keys and runaway nesting are refused first (util::CheckYamlText).
inline YAML::Node Load(const std::string& text, const std::string& source) {
  if (const std::string problem = util::CheckYamlText(text); !problem.empty())
    throw InputError(fmt::format("{}: {}", source, problem));
  try {
    return YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw InputError(fmt::format("{}: not valid YAML: {}", source, e.what()));
  }
}

}  // namespace ngarig::acq::yaml
