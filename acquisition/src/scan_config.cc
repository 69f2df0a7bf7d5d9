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
  // Every key through its section's table (option_tables.h, turntable_option_table.h).
  yaml::TableSection(root, "scan", source, ScanOptionFields(), c.scan);
  yaml::TableSection(root, "checks", source, FrameCheckOptionFields(), c.scan.checks);
  yaml::TableSection(root, "camera", source, CameraOptionFields(), c.camera);
  yaml::TableSection(root, "drive", source, fw::TurntableOptionFields(), c.drive);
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

namespace {

template <class O>
bool SetIn(const std::vector<util::OptionField<O>>& fields, O& o, const std::string& section, const std::string& key,
           const std::string& value) {
  if (!util::FindOption(fields, key)) return false;
  util::SetOption(fields, o, key, value, section);
  return true;
}

template <class O>
void AddKeys(const char* section, const std::vector<util::OptionField<O>>& fields, std::vector<std::string>& out) {
  for (const auto& f : fields) out.push_back(std::string(section) + "." + f.key);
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

std::string ScanConfigYaml(const ScanConfig& c) {
  YAML::Emitter e;
  e << YAML::BeginMap;
  EmitSection(e, "scan", ScanOptionFields(), c.scan);
  EmitSection(e, "checks", FrameCheckOptionFields(), c.scan.checks);
  EmitSection(e, "camera", CameraOptionFields(), c.camera);
  EmitSection(e, "drive", fw::TurntableOptionFields(), c.drive);
  e << YAML::EndMap;
  return std::string(e.c_str()) + "\n";
}

std::vector<std::string> ScanConfigKeys() {
  std::vector<std::string> out;
  AddKeys("scan", ScanOptionFields(), out);
  AddKeys("checks", FrameCheckOptionFields(), out);
  AddKeys("camera", CameraOptionFields(), out);
  AddKeys("drive", fw::TurntableOptionFields(), out);
  return out;
}

void SetScanConfigKey(ScanConfig& c, const std::string& section_key, const std::string& value) {
  const auto dot = section_key.find('.');
  const std::string section = dot == std::string::npos ? "" : section_key.substr(0, dot);
  const std::string key = dot == std::string::npos ? section_key : section_key.substr(dot + 1);
  try {
    if ((section == "scan" && SetIn(ScanOptionFields(), c.scan, section, key, value)) ||
        (section == "checks" && SetIn(FrameCheckOptionFields(), c.scan.checks, section, key, value)) ||
        (section == "camera" && SetIn(CameraOptionFields(), c.camera, section, key, value)) ||
        (section == "drive" && SetIn(fw::TurntableOptionFields(), c.drive, section, key, value)))
      return;
  } catch (const InputError& e) {
    throw InputError(fmt::format("--set {}: {}", section, e.what()));
  }
  throw InputError(fmt::format("--set {}: no such key; give SECTION.KEY=VALUE with SECTION one of scan, checks, camera, "
                               "drive (`ngarig config init` lists every key)",
                               section_key));
}

ScanConfig LoadScanConfig(const std::filesystem::path& path) {
  const util::FileText f = util::ReadWholeFile(path, util::kMaxConfigFileBytes);
  if (!f.ok()) throw InputError(fmt::format("the configuration file {} {}", path.string(), f.error));
  return ParseScanConfig(f.text, path.string());
}

}  // namespace ngarig::acq
