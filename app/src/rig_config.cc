#include "ngarig/app/rig_config.h"

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <cmath>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "ngarig/acquisition/errors.h"
#include "ngarig/acquisition/option_tables.h"
#include "ngarig/acquisition/scan_config.h"
#include "ngarig/acquisition/yaml_config.h"
#include "ngarig/calib/option_table.h"
#include "ngarig/firmware_iface/turntable_option_table.h"
#include "ngarig/planner/nga_options.h"
#include "ngarig/planner/reconstruction_option_table.h"
#include "ngarig/planner/reconstruction_options.h"
#include "ngarig/util/read_file.h"

namespace ngarig::app {
namespace {

using acq::InputError;

using acq::yaml::As;
using acq::yaml::Section;
using Handler = acq::yaml::KeyHandler;
using acq::yaml::OptionText;

// Every ReconstructionOptions field by its key (planner/reconstruction_option_table.h), and the older names.
void ParseReconstruction(const YAML::Node& root, const std::string& source, RigConfig& c) {
  planner::ReconstructionOptions o;
  Section(root, "reconstruction", source, {}, [&](const std::pair<YAML::Node, YAML::Node>& kv, const std::string& w) {
    const std::string key = kv.first.as<std::string>();
    const planner::ReconstructionOptionField* f = planner::FindReconstructionOption(key);
    if (!f) {
      std::string known;
      for (const auto& g : planner::ReconstructionOptionFields()) known += (known.empty() ? "" : ", ") + g.key;
      throw InputError(fmt::format("{}: unknown key (known: {})", w, known));
    }
    const std::string text = OptionText(f->kind, kv.second, w);
    try {
      planner::SetReconstructionOption(o, key, text);
    } catch (const std::invalid_argument& e) {
      throw InputError(fmt::format("{}: {}", w, e.what()));
    }
  });
  try {
    o.Check();
  } catch (const std::invalid_argument& e) {
    throw InputError(fmt::format("{}: reconstruction: {}", source, e.what()));
  }
  c.reconstruction = o;
}

// Every other planner option from its table (planner::NgaOptionFields), at the scan profile's value, with
// its help line and unit: `config init` lists them all, commented out.
std::string PlanOptionsYaml() {
  planner::NgaOptions d;
  planner::ApplyNgaProfile(d, planner::NgaProfile::kScan);
  planner::NgaOptions cad;
  planner::ApplyNgaProfile(cad, planner::NgaProfile::kCad);
  // Commented out: a key given overrides the profile, so the file stays the defaults under either profile.
  std::string out = "  # every other planner option by its name (docs/nga.md); uncomment to set (it then overrides the profile):\n";
  for (const auto& f : planner::NgaOptionFields()) {
    if (f.key == "max_opening_m" || f.key == "friction" || f.key == "axes") continue;  // the keys above
    const std::string v = f.get(d), c = f.get(cad);
    const std::string line = fmt::format("  # {}: {}", f.key, v);
    out += fmt::format("{:<30} # {}{}{}\n", line, f.help, f.unit.empty() ? "" : " (" + f.unit + ")",
                       v == c ? "" : "; scan profile, cad: " + c);
  }
  return out;
}

// `config init`'s keys of one table: each at its default, with its help line and unit.
template <class O>
std::string KeysYaml(const std::vector<util::OptionField<O>>& fields, const O& d) {
  std::string out;
  for (const auto& f : fields) {
    std::string value = f.get(d);
    if (value.empty()) value = "\"\"";
    const std::string line = fmt::format("  {}: {}", f.key, value);
    out += fmt::format("{:<28} # {}{}\n", line, f.help, f.unit.empty() ? "" : " (" + f.unit + ")");
  }
  return out;
}

std::string CalibrationKeysYaml() {
  return KeysYaml(calib::CalibrationOptionFields(), calib::CalibrationOptions{}) +
         KeysYaml(calib::DetectorOptionFields(), calib::DetectorOptions{});
}

// The calibration section: the layout, the border, and every key of the two tables.
void ParseCalibration(const YAML::Node& root, const std::string& source, RigConfig& c) {
  Section(root, "calibration", source,
          {{"layout", [&](const YAML::Node& n, const std::string& w) { c.layout = As<std::string>(n, w, "a string"); }},
           {"border_px",
            [&](const YAML::Node& n, const std::string& w) {
              const double v = As<double>(n, w, "a number (px)");
              if (!(v >= 0 && v <= 1000)) throw InputError(fmt::format("{}: {} is outside [0, 1000] px", w, v));
              c.border_px = v;
            }}},
          [&](const std::pair<YAML::Node, YAML::Node>& kv, const std::string& w) {
            const std::string key = kv.first.as<std::string>();
            const auto* d = util::FindOption(calib::DetectorOptionFields(), key);
            const auto* k = util::FindOption(calib::CalibrationOptionFields(), key);
            if (!d && !k)
              throw InputError(fmt::format("{}: unknown key (known: layout, border_px, {})", w, calib::CalibrationKeys()));
            const std::string text = OptionText(d ? d->kind : k->kind, kv.second, w);
            try {
              calib::SetCalibrationKey(c.detector, c.calibration, key, text);
            } catch (const std::invalid_argument& e) {
              throw InputError(fmt::format("{}: {}", w, e.what()));
            }
          });
  try {
    c.detector.Check();
    c.calibration.Check();
  } catch (const std::invalid_argument& e) {
    throw InputError(fmt::format("{}: calibration: {}", source, e.what()));
  }
}

// `config init`'s reconstruction section, from the table: every key at its default, its unit and help.
std::string ReconstructionSectionYaml() {
  return "reconstruction:              # docs/reconstruction.md; every key of the options (issue #17)\n" +
         KeysYaml(planner::ReconstructionOptionFields(), planner::ReconstructionOptions{});
}

void ParsePlan(const YAML::Node& root, const std::string& source, RigConfig& c) {
  // The profile first, whatever the key order: the other keys override what it sets (as `ngarig plan
  // --profile P --option K=V` does).
  planner::NgaProfile profile = planner::NgaProfile::kScan;
  if (const YAML::Node sec = root["plan"]; sec && sec.IsMap() && sec["profile"]) {
    const std::string v = As<std::string>(sec["profile"], acq::yaml::Where(source, "plan", "profile"), "cad or scan");
    try {
      profile = planner::NgaProfileFromName(v);
    } catch (const std::invalid_argument& e) {
      throw InputError(fmt::format("{}: plan.profile: {}", source, e.what()));
    }
  }
  planner::NgaOptions o;
  planner::ApplyNgaProfile(o, profile);
  Section(
      root, "plan", source,
      {{"max_opening_mm",
        [&](const YAML::Node& n, const std::string& w) {
          const double v = As<double>(n, w, "a number (mm)");
          if (!(v >= 1 && v <= 2000)) throw InputError(fmt::format("{}: {} is outside [1, 2000] mm", w, v));
          o.max_opening_m = v / 1000;
        }},
       {"friction",
        [&](const YAML::Node& n, const std::string& w) {
          const double v = As<double>(n, w, "a number");
          if (!(v >= 0.01 && v <= 2)) throw InputError(fmt::format("{}: {} is outside [0.01, 2]", w, v));
          o.friction = v;
        }},
       {"profile", [](const YAML::Node&, const std::string&) {}},  // read above
       {"axes",
        [&](const YAML::Node& n, const std::string& w) {
          const int v = As<int>(n, w, "an integer");
          if (v < 1 || v > 100) throw InputError(fmt::format("{}: {} is outside [1, 100]", w, v));
          o.axes = v;
        }},
       {"robot_from_table",
        [&](const YAML::Node& n, const std::string& w) {
          if (!n.IsMap() || !n["R"] || !n["t"] || !n["R"].IsSequence() || !n["t"].IsSequence() ||
              n["R"].size() != 9 || n["t"].size() != 3 || n.size() != 2)
            throw InputError(fmt::format("{}: expected {{R: [9 numbers, row-major], t: [3 numbers, metres]}}", w));
          nlohmann::json j;
          Eigen::Matrix3d R;
          for (int k = 0; k < 9; ++k) {
            const double v = As<double>(n["R"][k], fmt::format("{}.R[{}]", w, k), "a number");
            j["R"].push_back(v);
            R(k / 3, k % 3) = v;
          }
          Eigen::Vector3d t;
          for (int k = 0; k < 3; ++k) {
            t[k] = As<double>(n["t"][k], fmt::format("{}.t[{}]", w, k), "a number (m)");
            j["t"].push_back(t[k]);
          }
          if ((R.transpose() * R - Eigen::Matrix3d::Identity()).norm() > 1e-6 || R.determinant() < 0)
            throw InputError(fmt::format("{}.R is not a rotation (orthonormal, determinant +1)", w));
          c.robot_from_table_json = j.dump();
          o.robot_from_table.setIdentity();
          o.robot_from_table.topLeftCorner<3, 3>() = R;
          o.robot_from_table.topRightCorner<3, 1>() = t;
        }}},
      // Any other key: an NgaOptions field by name (docs/nga.md), SI units.
      [&](const std::pair<YAML::Node, YAML::Node>& kv, const std::string& w) {
        const std::string key = kv.first.as<std::string>();
        const double v = As<double>(kv.second, w, "a number");
        try {
          planner::SetNgaOption(o, key, v);
        } catch (const std::invalid_argument& e) {
          throw InputError(fmt::format("{}: {}", w, e.what()));
        }
      });
  try {
    o.Check();
  } catch (const std::invalid_argument& e) {
    throw InputError(fmt::format("{}: plan: {}", source, e.what()));
  }
  c.plan = o;
  c.plan_profile = profile;
}

Handler String(std::string& field) {
  return [&field](const YAML::Node& n, const std::string& w) { field = As<std::string>(n, w, "a string"); };
}
Handler Node(int& field) {
  return [&field](const YAML::Node& n, const std::string& w) {
    field = As<int>(n, w, "an integer");
    if (field < 0 || field > 8)
      throw InputError(fmt::format("{}: node {} is outside 0..8 (the gripper id block's nodes 1..8; 0: the default)", w, field));
  };
}

}  // namespace

RigConfig ParseRigConfig(const std::string& text, const std::string& source) {
  YAML::Node root = acq::yaml::Load(text, source);
  RigConfig c;
  c.source = source;
  if (!root || root.IsNull()) root = YAML::Node(YAML::NodeType::Map);
  if (!root.IsMap()) throw InputError(fmt::format("{}: expected a mapping of sections", source));
  static const std::set<std::string> kSections = {"scan",        "checks",         "camera", "drive",  "rig",
                                                  "calibration", "reconstruction", "plan",   "export", "serve"};
  YAML::Node scan_part(YAML::NodeType::Map);
  for (const auto& kv : root) {
    const std::string s = kv.first.as<std::string>();
    if (!kSections.count(s)) {
      std::string known;
      for (const auto& k : kSections) known += (known.empty() ? "" : ", ") + k;
      throw InputError(fmt::format("{}: {}: unknown section (known: {})", source, s, known));
    }
    if (s == "scan" || s == "checks" || s == "camera" || s == "drive") scan_part[s] = kv.second;
  }
  c.background_pass_given = scan_part["scan"] && scan_part["scan"].IsMap() && scan_part["scan"]["background_pass"];
  c.scan_yaml = YAML::Dump(scan_part);
  (void)acq::ParseScanConfig(c.scan_yaml, source);  // checks the scan's sections (throws InputError)

  Section(root, "rig", source,
          {{"can_interface", String(c.can_interface)},
           {"camera_device", String(c.camera_device)},
           {"sim_rig", String(c.sim_rig)}});
  ParseCalibration(root, source, c);
  ParseReconstruction(root, source, c);
  ParsePlan(root, source, c);
  Section(root, "export", source,
          {{"target",
            [&](const YAML::Node& n, const std::string& w) {
              c.export_target = As<std::string>(n, w, "none, jsonl or can");
              if (c.export_target != "none" && c.export_target != "jsonl" && c.export_target != "can")
                throw InputError(fmt::format("{}: '{}' is not one of none, jsonl, can", w, c.export_target));
            }},
           {"interface", String(c.export_interface)},
           {"node", Node(c.export_node)},
           {"file", String(c.export_file)}},
          [&](const std::pair<YAML::Node, YAML::Node>& kv, const std::string& w) {
            const std::string key = kv.first.as<std::string>();
            const auto* f = util::FindOption(ExportOptionFields(), key);
            if (!f)
              throw InputError(fmt::format("{}: unknown key (known: target, interface, node, file, {})", w,
                                           util::OptionKeys(ExportOptionFields())));
            try {
              f->set(c.exporting, OptionText(f->kind, kv.second, w));
            } catch (const std::invalid_argument& e) {
              throw InputError(fmt::format("{}: {}", w, e.what()));
            }
          });
  try {
    c.exporting.Check();
  } catch (const std::invalid_argument& e) {
    throw InputError(fmt::format("{}: export: {}", source, e.what()));
  }
  if (c.export_file.empty() || std::filesystem::path(c.export_file).is_absolute() ||
      c.export_file.find("..") != std::string::npos)
    throw InputError(fmt::format("{}: export.file must be a relative path inside the session folder", source));
  Section(root, "serve", source, {{"interface", String(c.serve_interface)}, {"node", Node(c.serve_node)}});
  return c;
}

RigConfig LoadRigConfig(const std::filesystem::path& path) {
  const util::FileText f = util::ReadWholeFile(path, util::kMaxConfigFileBytes);
  if (!f.ok()) throw InputError(fmt::format("the rig configuration {} {}", path.string(), f.error));
  return ParseRigConfig(f.text, path.string());
}

namespace {

// config init's sections, in the file's order (each ends with a blank line)
std::string HeadAndRigYaml() {
  return R"(# ngarig rig configuration (`ngarig config init > rig.yaml`; docs/rig-config.md).
# Every key is optional: a missing one takes the default shown. Unknown keys and out-of-range
# values are rejected, naming the key, before any motor moves. Units are in the key names.

rig:
  can_interface: can0        # the turntable drive's SocketCAN interface (--can overrides)
  camera_device: /dev/video0 # the camera, as --camera takes it (which overrides): a V4L2 device (/dev/video0 or 0), a recorded session folder, sim, or test[:FAULT,...]
  sim_rig: ""                # `--sim` only: a simulated rig file (docs/sim-rig.md); "" = the built-in rig

)";
}

std::string DriveSectionYaml() {
  return "drive:                       # the CiA 402 drive of the turntable (docs/drive.md)\n" +
         KeysYaml(fw::TurntableOptionFields(), fw::TurntableOptions{}) + "\n";
}

std::string ScanCameraCalibrationYaml() {
  return "scan:                        # the scan (docs/acquisition.md)\n" +
         KeysYaml(acq::ScanOptionFields(), acq::ScanOptions{}) +
         "\nchecks:                      # frame checks before a frame is accepted\n" +
         KeysYaml(acq::FrameCheckOptionFields(), acq::FrameCheckOptions{}) +
         "\ncamera:                      # the webcam (V4L2)\n" +
         KeysYaml(acq::CameraOptionFields(), acq::V4l2CameraOptions{}) + R"(
calibration:
  layout: ""                 # board layout file (docs/calibration.md); "" = the session's own
  border_px: 3               # tags with a corner nearer the image border are dropped, px
)" + CalibrationKeysYaml() + R"(
)";
}

}  // namespace

std::string DefaultRigConfigYaml() {
  return HeadAndRigYaml() + DriveSectionYaml() + ScanCameraCalibrationYaml() + ReconstructionSectionYaml() + R"(
plan:                        # the Natural Grasping Axis planner (docs/nga.md); SI units unless named
  max_opening_mm: 250        # the gripper's maximum opening d_max
  friction: 0.5              # Coulomb friction mu of the finger pads
  axes: 6                    # size of the ranked panel
  profile: scan              # scan (ngarig's reconstructions: pad-scale normals, area-weighted) | cad (the paper as written)
  robot_from_table:          # x_robot = R x_table + t (metres)
    R: [1, 0, 0, 0, 1, 0, 0, 0, 1]
    t: [0, 0, 0]
)" + PlanOptionsYaml() + R"(
export:                      # where the axes go (docs/gripper-export.md)
  target: jsonl              # none | jsonl (a file in the session) | can (the gripper controller)
  interface: ""              # can: the gripper controller's bus; "" = rig.can_interface
  node: 0                    # can: the controller's node; 0 = the protocol's default
  file: axes.jsonl           # jsonl: JSON lines, one axis per line, in the session folder
)" + KeysYaml(ExportOptionFields(), ExportStageOptions{}) + R"(
serve:                       # appliance mode (`ngarig serve`)
  interface: ""              # the panel button's bus; "" = rig.can_interface
  node: 0                    # 0 = the protocol's default
)";
}

}  // namespace ngarig::app
