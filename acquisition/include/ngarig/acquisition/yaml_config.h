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

#include <functional>
#include <map>
#include <string>
#include <utility>

#include "ngarig/acquisition/errors.h"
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
