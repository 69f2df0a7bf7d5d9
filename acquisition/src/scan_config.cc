#include "ngarig/acquisition/scan_config.h"

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <fstream>

#include "ngarig/acquisition/errors.h"
#include "ngarig/acquisition/option_tables.h"
#include "ngarig/acquisition/yaml_config.h"
#include "ngarig/firmware_iface/turntable_option_table.h"
#include "ngarig/util/read_file.h"

namespace ngarig::acq {

namespace {

// The four sections and their tables, in config init's order: the one place that names them.
// `c` is a ScanConfig or a const one; f(section, fields, options).
template <class C, class F>
void ForEachSection(C& c, F&& f) {
  f("scan", ScanOptionFields(), c.scan);
  f("checks", FrameCheckOptionFields(), c.scan.checks);
  f("camera", CameraOptionFields(), c.camera);
  f("drive", fw::TurntableOptionFields(), c.drive);
}

template <class O>
void EmitSection(YAML::Emitter& e, const char* section, const std::vector<util::OptionField<O>>& fields, const O& o) {
  e << YAML::Key << section << YAML::Value << YAML::BeginMap;
  for (const auto& f : fields) {
    e << YAML::Key << f.key << YAML::Value;
    const std::string v = f.get(o);
    // Numbers, integers, bools and null as plain scalars; names and texts as strings (quoted where needed).
    if (f.kind == "text" || f.kind == "name")
      e << v;
    else
      e << YAML::Node(YAML::Load(v));
  }
  e << YAML::EndMap;
}

}  // namespace

ScanConfig ParseScanConfig(const std::string& text, const std::string& source) {
  const YAML::Node root = yaml::Load(text, source);
  ScanConfig c;
  if (!root || root.IsNull()) return c;
  if (!root.IsMap()) throw InputError(source + ": expected a mapping with sections scan, checks, camera, drive");
  for (const auto& kv : root) {
    const std::string k = kv.first.as<std::string>();
    if (k != "scan" && k != "checks" && k != "camera" && k != "drive")
      throw InputError(fmt::format("{}: {}: unknown section (known: scan, checks, camera, drive)", source, k));
  }
  ForEachSection(c, [&](const char* section, const auto& fields, auto& o) {
    yaml::TableSection(root, section, source, fields, o);
  });
  // Check everything here so a bad file fails before any device is touched (out_dir comes later).
  CheckScanConfig(c, source);
  return c;
}

void CheckScanConfig(const ScanConfig& c, const std::string& source) {
  ScanOptions probe = c.scan;
  if (probe.out_dir.empty()) probe.out_dir = "-";
  try {
    probe.Check();
    c.camera.Check();
    c.drive.Check();
  } catch (const std::invalid_argument& e) {
    throw InputError(fmt::format("{}: {}", source, e.what()));
  }
}

std::string ScanConfigYaml(const ScanConfig& c) {
  YAML::Emitter e;
  e << YAML::BeginMap;
  ForEachSection(c, [&](const char* section, const auto& fields, const auto& o) { EmitSection(e, section, fields, o); });
  e << YAML::EndMap;
  return std::string(e.c_str()) + "\n";
}

std::vector<std::string> ScanConfigKeys() {
  std::vector<std::string> out;
  const ScanConfig defaults;
  ForEachSection(defaults, [&](const char* section, const auto& fields, const auto&) {
    for (const auto& f : fields) out.push_back(std::string(section) + "." + f.key);
  });
  return out;
}

void SetScanConfigKey(ScanConfig& c, const std::string& section_key, const std::string& value) {
  const auto dot = section_key.find('.');
  const std::string section = dot == std::string::npos ? "" : section_key.substr(0, dot);
  const std::string key = dot == std::string::npos ? section_key : section_key.substr(dot + 1);
  bool set = false;
  ForEachSection(c, [&](const char* name, const auto& fields, auto& o) {
    if (set || section != name || !util::FindOption(fields, key)) return;
    try {
      util::SetOption(fields, o, key, value, section);
    } catch (const InputError& e) {
      throw InputError(fmt::format("--set {}: {}", section, e.what()));
    }
    set = true;
  });
  if (!set)
    throw InputError(fmt::format("--set {}: no such key; give SECTION.KEY=VALUE with SECTION one of scan, checks, "
                                 "camera, drive (`ngarig config init` lists every key)",
                                 section_key));
}

void SetScanConfigWord(ScanConfig& c, const std::string& word) {
  const auto eq = word.find('=');
  if (eq == std::string::npos || eq == 0)
    throw InputError("--set " + word + ": write SECTION.KEY=VALUE (e.g. --set drive.sdo_timeout_ms=1000)");
  SetScanConfigKey(c, word.substr(0, eq), word.substr(eq + 1));
}

ScanConfig LoadScanConfig(const std::filesystem::path& path) {
  const util::FileText f = util::ReadWholeFile(path, util::kMaxConfigFileBytes);
  if (!f.ok()) throw InputError(fmt::format("the configuration file {} {}", path.string(), f.error));
  return ParseScanConfig(f.text, path.string());
}

}  // namespace ngarig::acq
