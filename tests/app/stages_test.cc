// The stages as library calls (ngarig/app/stages.h, issue #17): the command line recorded for a stage
// reads back into the options it was made from, the rig configuration reaches the stages as typed
// options, and a run's cancellation token stops a scan and its motor (checked on the wire).
#include "ngarig/app/stages.h"

#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <random>
#include <thread>

#include "ngarig/acquisition/option_tables.h"
#include "ngarig/acquisition/scan_config.h"
#include "ngarig/acquisition/session.h"
#include "ngarig/firmware_iface/turntable_option_table.h"
#include "ngarig/app/cli.h"
#include "ngarig/app/rig_config.h"
#include "ngarig/firmware_iface/candump_log.h"
#include "ngarig/firmware_iface/cia402.h"
#include "ngarig/calib/option_table.h"
#include "ngarig/planner/reconstruction_option_table.h"
#include "calibrate_stage.h"
#include "ngarig/test/support.h"

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <map>
#include <set>
#include <cstdio>
#include <sstream>

namespace ngarig::app {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// Every option `ngarig reconstruct` has a flag for, away from its default.
ReconstructStageOptions AllChanged() {
  ReconstructStageOptions o;
  o.session = "/tmp/some session";  // a space: the command must quote it
  o.out = "/tmp/out";
  o.truth = "/tmp/truth.ply";
  planner::ReconstructionOptions& r = o.reconstruction;
  r.voxel_mm = 1.25;
  r.max_voxel_px = 0;
  r.threshold = 22.5;
  r.adaptive_threshold = true;
  r.adaptive_gain = 0.3;
  r.measure = planner::ConsistencyMeasure::kRobust;
  r.min_support = 0.1;
  r.close_radius_mm = 0;
  r.preserve_topology = false;
  r.self_check = false;
  r.silhouette_rule = false;
  r.repair_silhouettes = false;
  r.silhouette.max_hole_px = 37;
  r.region = Eigen::AlignedBox3d(Eigen::Vector3d(-0.1, -0.2, 0.001), Eigen::Vector3d(0.1, 0.2, 0.3));
  r.colouring = false;
  r.normalise_shading = false;
  r.exclude_highlights = false;
  r.surface = planner::SurfaceMethod::kConvexHull;
  r.silhouette.method = planner::SilhouetteMethod::kPredicted;
  r.coarse_levels = 1;
  r.min_views = 3;
  r.threads = 2;
  o.use_readme_box = false;
  o.all_views = true;
  o.pictures = false;
  return o;
}

// The shell's reading of ShellJoined's output (single quotes only, as it writes them).
std::vector<std::string> ShellSplit(const std::string& line) {
  std::vector<std::string> out;
  std::string cur;
  bool in_word = false, quoted = false;
  for (std::size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (quoted) {
      if (c == '\'') quoted = false;
      else cur += c;
    } else if (c == '\'') {
      quoted = in_word = true;
    } else if (c == '\\' && i + 1 < line.size()) {
      cur += line[++i];
      in_word = true;
    } else if (c == ' ') {
      if (in_word) out.push_back(cur);
      cur.clear();
      in_word = false;
    } else {
      cur += c;
      in_word = true;
    }
  }
  if (in_word) out.push_back(cur);
  return out;
}

std::vector<std::string> AfterProgram(const std::vector<std::string>& v) {
  EXPECT_FALSE(v.empty());
  EXPECT_EQ(v[0], "ngarig");
  return std::vector<std::string>(v.begin() + 1, v.end());
}

TEST(StageCommands, AReconstructCommandReadsBackIntoItsOptions) {
  const ReconstructStageOptions o = AllChanged();
  const auto cmd = ReconstructStageCommand(o);
  // Through the shell's quoting too: the recorded line is what a user pastes.
  const auto words = ShellSplit(ShellJoined(cmd));
  ASSERT_EQ(words, cmd) << ShellJoined(cmd);
  const ReconstructStageOptions back = ParseReconstructCommand(AfterProgram(words));
  EXPECT_EQ(ToJson(back).dump(2), ToJson(o).dump(2)) << ShellJoined(cmd);
}

TEST(StageCommands, DefaultsGiveTheShortCommand) {
  ReconstructStageOptions o;
  o.session = "S";
  EXPECT_EQ(ReconstructStageCommand(o), (std::vector<std::string>{"ngarig", "reconstruct", "S"}));
  EXPECT_EQ(ToJson(ParseReconstructCommand({"reconstruct", "S"})).dump(), ToJson(o).dump());
}

// Random mixes of changed and default fields (seeded): each reads back.
TEST(StageCommands, RandomReconstructOptionsReadBack) {
  const ReconstructStageOptions all = AllChanged();
  std::mt19937 g(17);
  for (int trial = 0; trial < 300; ++trial) {
    // Each field group takes the changed value with probability 1/2: build from the JSON of both.
    ReconstructStageOptions o;
    o.session = "S";
    planner::ReconstructionOptions& r = o.reconstruction;
    const planner::ReconstructionOptions& c = all.reconstruction;
    auto pick = [&] { return g() % 2 == 0; };
    if (pick()) r.voxel_mm = std::uniform_real_distribution<double>(0.3, 5)(g);
    if (pick()) r.max_voxel_px = c.max_voxel_px;
    if (pick()) r.threshold = std::uniform_real_distribution<double>(1, 60)(g);
    if (pick()) r.adaptive_threshold = true;
    if (pick()) r.measure = pick() ? planner::ConsistencyMeasure::kPixels : planner::ConsistencyMeasure::kRobust;
    if (pick()) r.min_support = std::uniform_real_distribution<double>(0, 1)(g);
    if (pick()) r.close_radius_mm = std::uniform_real_distribution<double>(0, 8)(g);
    if (pick()) r.preserve_topology = false;
    if (pick()) r.self_check = false;
    if (pick()) r.silhouette_rule = false;
    if (pick()) r.repair_silhouettes = false;
    if (pick()) r.silhouette.max_hole_px = static_cast<int>(g() % 1000);
    if (pick()) r.region = c.region;
    if (pick()) r.colouring = false;
    if (pick()) r.exclude_highlights = false;
    if (pick()) r.silhouette.method = planner::SilhouetteMethod::kBackground;
    if (pick()) r.coarse_levels = static_cast<int>(g() % 5);
    if (pick()) r.threads = static_cast<int>(g() % 9);
    const auto cmd = ReconstructStageCommand(o);
    EXPECT_EQ(ToJson(ParseReconstructCommand(AfterProgram(cmd))).dump(), ToJson(o).dump()) << ShellJoined(cmd);
  }
}

TEST(StageCommands, APlanCommandReadsBackIntoItsOptionsInEitherProfile) {
  test::TempDir dir;
  const fs::path robot = dir.path() / "robot from table.json";
  std::ofstream(robot) << R"({"R": [0, -1, 0, 1, 0, 0, 0, 0, 1], "t": [0.5, 0.1, 0.02]})";
  for (const auto profile : {planner::NgaProfile::kScan, planner::NgaProfile::kCad}) {
    PlanStageOptions o = DefaultPlanStageOptions(profile);
    o.session = dir.path() / "session";
    o.out = dir.path() / "axes.json";
    o.render = dir.path() / "axes.png";
    // Every planner option by name, moved off the profile's value.
    for (const std::string& name : planner::NgaOptionNames()) {
      const double v = planner::GetNgaOption(o.nga, name);
      planner::SetNgaOption(o.nga, name, std::floor(v) == v ? v + 1 : v * 1.25 + 0.001);
    }
    o.nga.robot_from_table << 0, -1, 0, 0.5, 1, 0, 0, 0.1, 0, 0, 1, 0.02, 0, 0, 0, 1;
    o.robot_from_table_file = robot;
    const auto cmd = PlanStageCommand(o);
    const auto words = ShellSplit(ShellJoined(cmd));
    ASSERT_EQ(words, cmd);
    const PlanStageOptions back = ParsePlanCommand(AfterProgram(words));
    EXPECT_EQ(ToJson(back).dump(2), ToJson(o).dump(2)) << ShellJoined(cmd);
  }
  // The profile's own values give no --option at all.
  PlanStageOptions d = DefaultPlanStageOptions(planner::NgaProfile::kScan);
  d.session = "S";
  EXPECT_EQ(PlanStageCommand(d), (std::vector<std::string>{"ngarig", "plan", "S", "--profile", "scan"}));
}

// The rig configuration reaches the stages as typed options: every reconstruction key, and the plan
// section in any key order (the profile first, the other keys over it, as `plan --profile P --option`).
TEST(StageCommands, TheRigConfigurationReachesTheStagesOptions) {
  const RigConfig c = ParseRigConfig(R"(
reconstruction:
  voxel_mm: 1.25
  max_voxel_px: 0
  threshold: 22.5
  adaptive: true
  adaptive_gain: 0.3
  measure: robust
  min_support: 0.1
  close_mm: 0
  preserve_topology: false
  self_check: false
  silhouette_rule: false
  repair_silhouettes: false
  max_hole_px: 37
  hull_only: true
  raw_shading: true
  exclude_highlights: false
  surface: convex-hull
  silhouette: predicted
  coarse_levels: 1
  min_views: 3
  threads: 2
plan:
  parallelism_deg: 20
  normal_radius_m: 0.004
  profile: cad
  max_opening_mm: 120
)",
                                     "test.yaml");
  ReconstructStageOptions want = AllChanged();
  want.reconstruction.region = Eigen::AlignedBox3d();  // no rig.yaml key: the cameras find it
  EXPECT_EQ(ToJson(c.reconstruction).dump(2), ToJson(want.reconstruction).dump(2));
  EXPECT_EQ(c.plan_profile, planner::NgaProfile::kCad);
  EXPECT_DOUBLE_EQ(c.plan.parallelism_deg, 20);
  EXPECT_DOUBLE_EQ(c.plan.normal_radius_m, 0.004);  // given before `profile: cad`, kept
  EXPECT_DOUBLE_EQ(c.plan.max_opening_m, 0.12);
  PlanStageOptions cad = DefaultPlanStageOptions(planner::NgaProfile::kCad);
  EXPECT_DOUBLE_EQ(c.plan.influence_area_power, cad.nga.influence_area_power);  // the cad profile's
  // And the default configuration gives the commands' defaults.
  const RigConfig d = ParseRigConfig("", "<defaults>");
  EXPECT_EQ(ToJson(d.reconstruction).dump(), ToJson(planner::ReconstructionOptions{}).dump());
  PlanStageOptions p;
  p.nga = d.plan;
  p.profile = d.plan_profile;
  EXPECT_EQ(ToJson(p).dump(), ToJson(DefaultPlanStageOptions(planner::NgaProfile::kScan)).dump());
}

// Every key of a table a little off its default (valid for Check(); `chosen` where a generic change is not:
// texts, ranges that end at the default, products that must stay whole); appended to `yaml` as KEY: "VALUE".
template <class O>
void ChangeEveryField(const std::vector<util::OptionField<O>>& fields, O& o, std::string* yaml,
                      const std::map<std::string, std::string>& chosen = {}) {
  for (const auto& f : fields) {
    const std::string d = f.get(o);
    std::string v;
    if (chosen.count(f.key)) v = chosen.at(f.key);
    else if (f.kind == "number") v = fmt::format("{}", std::stod(d) == 0 ? 0.001 : std::stod(d) * 1.01);
    else if (f.kind == "optional_number") v = d == "null" ? "4000" : "null";
    else if (f.kind == "integer") v = std::to_string(std::stoi(d) + 1);
    else if (f.kind == "bool") v = d == "true" ? "false" : "true";
    else v = f.choices.at(f.choices.at(0) == d ? 1 : 0);
    f.set(o, v);
    EXPECT_NE(f.get(o), d) << f.key;
    *yaml += "  " + f.key + ": \"" + v + "\"\n";
  }
}

// Every ReconstructionOptions field, a little off its default (valid for Check()).
planner::ReconstructionOptions EveryFieldChanged(std::string* yaml) {
  planner::ReconstructionOptions o;
  std::string text = "reconstruction:\n";
  ChangeEveryField(planner::ReconstructionOptionFields(), o, &text, {{"region", "-0.1,-0.2,0.001,0.1,0.2,0.3"}});
  if (yaml) *yaml = text;
  // Names that need their own inputs to be valid (a colour-model silhouette, a convex hull) stay valid.
  return o;
}

// Issue #17, options declared once: every field of ReconstructionOptions can be set in rig.yaml, is listed
// by `config init` at its default, reaches the stage, and the recorded command reads back into it.
TEST(StageCommands, EveryReconstructionOptionIsInRigYamlConfigInitAndTheCommand) {
  std::string yaml;
  const planner::ReconstructionOptions want = EveryFieldChanged(&yaml);
  ASSERT_NO_THROW(want.Check());
  const RigConfig c = ParseRigConfig(yaml, "every.yaml");
  EXPECT_EQ(ToJson(c.reconstruction).dump(2), ToJson(want).dump(2));
  // config init: every key once, at its default.
  const YAML::Node init = YAML::Load(DefaultRigConfigYaml())["reconstruction"];
  ASSERT_TRUE(init && init.IsMap());
  std::set<std::string> listed;
  const planner::ReconstructionOptions d;
  for (const auto& kv : init) {
    const std::string key = kv.first.as<std::string>();
    listed.insert(key);
    const planner::ReconstructionOptionField* f = planner::FindReconstructionOption(key);
    ASSERT_TRUE(f) << key;
    EXPECT_EQ(kv.second.as<std::string>(), f->get(d)) << key;
  }
  for (const auto& f : planner::ReconstructionOptionFields()) EXPECT_TRUE(listed.count(f.key)) << f.key << " not in config init";
  EXPECT_EQ(listed.size(), planner::ReconstructionOptionFields().size());
  // The command made from them reads back into every field (--set for those without a flag).
  ReconstructStageOptions so;
  so.session = "S";
  so.reconstruction = want;
  const auto cmd = ReconstructStageCommand(so);
  EXPECT_EQ(ToJson(ParseReconstructCommand(AfterProgram(cmd))).dump(2), ToJson(so).dump(2)) << ShellJoined(cmd);
  // The older rig.yaml names still work (and mean what they meant).
  const RigConfig old = ParseRigConfig("reconstruction: {close_mm: 1, adaptive: true, hull_only: true, raw_shading: true, "
                                       "max_hole_px: 9}\n",
                                       "old.yaml");
  EXPECT_DOUBLE_EQ(old.reconstruction.close_radius_mm, 1);
  EXPECT_TRUE(old.reconstruction.adaptive_threshold);
  EXPECT_FALSE(old.reconstruction.colouring);
  EXPECT_FALSE(old.reconstruction.normalise_shading);
  EXPECT_EQ(old.reconstruction.silhouette.max_hole_px, 9);
  // A bad value names the file and the key.
  try {
    ParseRigConfig("reconstruction: {silhouette_min_blob_px: lots}\n", "bad.yaml");
    ADD_FAILURE() << "accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("bad.yaml: reconstruction.silhouette_min_blob_px"), std::string::npos) << e.what();
  }
}

// Issue #17, options declared once: every field of the scan's four sections (ScanOptions, FrameCheckOptions,
// V4l2CameraOptions, TurntableOptions) can be set in rig.yaml, is listed by `config init` at its default,
// survives scan-config.yaml (ScanConfigYaml, what `ngarig run` keeps in the session), and `--set
// SECTION.KEY=VALUE` sets the same fields.
TEST(StageCommands, EveryScanSectionOptionIsInRigYamlConfigInitAndSet) {
  acq::ScanConfig want;
  std::string yaml = "scan:\n";
  ChangeEveryField(acq::ScanOptionFields(), want.scan, &yaml, {{"steps", "19"}});
  yaml += "checks:\n";
  ChangeEveryField(acq::FrameCheckOptionFields(), want.scan.checks, &yaml);
  yaml += "camera:\n";
  ChangeEveryField(acq::CameraOptionFields(), want.camera, &yaml, {{"device", "/dev/video7"}, {"fourcc", "YUYV"}});
  yaml += "drive:\n";
  ChangeEveryField(fw::TurntableOptionFields(), want.drive, &yaml,
                   {{"gear_ratio", "51"}, {"master_node_id", "126"}, {"abort_connection_option", "2"}});
  ASSERT_NO_THROW(acq::CheckScanConfig(want, "want"));
  const std::string want_yaml = acq::ScanConfigYaml(want);
  // rig.yaml's sections read into every field (compared through the table-made text).
  const RigConfig c = ParseRigConfig(yaml, "every.yaml");
  const acq::ScanConfig got = acq::ParseScanConfig(c.scan_yaml, "every.yaml");
  EXPECT_EQ(acq::ScanConfigYaml(got), want_yaml);
  EXPECT_EQ(got.drive.sdo_timeout, want.drive.sdo_timeout);
  EXPECT_EQ(got.camera.exposure, want.camera.exposure);
  // scan-config.yaml reads back into the same options.
  EXPECT_EQ(acq::ScanConfigYaml(acq::ParseScanConfig(want_yaml, "scan-config.yaml")), want_yaml);
  // --set SECTION.KEY=VALUE: every key, from the defaults to the same options.
  acq::ScanConfig by_set;
  const YAML::Node changed = YAML::Load(yaml);
  for (const std::string& key : acq::ScanConfigKeys()) {
    const auto dot = key.find('.');
    acq::SetScanConfigKey(by_set, key, changed[key.substr(0, dot)][key.substr(dot + 1)].as<std::string>());
  }
  EXPECT_EQ(acq::ScanConfigYaml(by_set), want_yaml);
  // config init: every key of the four sections once, at its default.
  const YAML::Node init = YAML::Load(DefaultRigConfigYaml());
  std::set<std::string> listed;
  for (const char* section : {"scan", "checks", "camera", "drive"})
    for (const auto& kv : init[section]) listed.insert(std::string(section) + "." + kv.first.as<std::string>());
  const auto keys = acq::ScanConfigKeys();
  EXPECT_EQ(listed, std::set<std::string>(keys.begin(), keys.end()));
  EXPECT_EQ(acq::ScanConfigYaml(acq::ParseScanConfig(ParseRigConfig(DefaultRigConfigYaml(), "init").scan_yaml, "init")),
            acq::ScanConfigYaml(acq::ScanConfig{}));
  // Bad words name the key and what is accepted.
  acq::ScanConfig bad;
  for (const auto& [kv, says] : std::vector<std::pair<std::string, std::string>>{
           {"drive.nope", "no such key"},
           {"nope", "no such key"},
           {"drive.window_time_ms", "not a whole number (0 or more)"},  // -1 into a uint32_t
           {"camera.exposure", "not a number"},
           {"scan.homing", "home"}}) {
    try {
      acq::SetScanConfigKey(bad, kv, kv == "drive.window_time_ms" ? "-1" : "x");
      ADD_FAILURE() << kv << " was taken";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(says), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("--set"), std::string::npos) << e.what();
    }
  }
  // A YAML null leaves an optional field unset; out-of-range values are Check()'s.
  EXPECT_FALSE(acq::ParseScanConfig("camera: {exposure: null}\n", "n.yaml").camera.exposure);
  EXPECT_THROW(acq::ParseScanConfig("drive: {master_node_id: 128}\n", "n.yaml"), std::invalid_argument);
  EXPECT_THROW(acq::ParseScanConfig("drive: {motor_counts_per_rev: 4294967296}\n", "n.yaml"), std::invalid_argument);
}

// Issue #17, options declared once: every field of CalibrationOptions and DetectorOptions can be set in
// rig.yaml's calibration section, is listed by `config init` at its default, and the recorded calibrate
// command reads back into it (and `ngarig calibrate --set` names a bad key or value).
TEST(StageCommands, EveryCalibrationOptionIsInRigYamlConfigInitAndTheCommand) {
  CalibrateStageOptions want;
  want.layout = "/tmp/boards.yaml";
  want.border_px = 4.5;
  std::string yaml = "calibration:\n  layout: /tmp/boards.yaml\n  border_px: 4.5\n";
  ChangeEveryField(calib::CalibrationOptionFields(), want.calibration, &yaml);
  ChangeEveryField(calib::DetectorOptionFields(), want.detector, &yaml);
  ASSERT_NO_THROW(want.calibration.Check());
  ASSERT_NO_THROW(want.detector.Check());
  const RigConfig c = ParseRigConfig(yaml, "every.yaml");
  CalibrateStageOptions got;
  got.layout = c.layout;
  got.border_px = c.border_px;
  got.calibration = c.calibration;
  got.detector = c.detector;
  EXPECT_EQ(ToJson(got).dump(2), ToJson(want).dump(2));
  // config init: every key once, at its default.
  const YAML::Node init = YAML::Load(DefaultRigConfigYaml())["calibration"];
  ASSERT_TRUE(init && init.IsMap());
  std::set<std::string> listed;
  for (const auto& kv : init) listed.insert(kv.first.as<std::string>());
  for (const auto& f : calib::CalibrationOptionFields()) {
    EXPECT_TRUE(listed.count(f.key)) << f.key;
    if (init[f.key]) {
      EXPECT_EQ(init[f.key].as<std::string>(), f.get(calib::CalibrationOptions{})) << f.key;
    }
  }
  for (const auto& f : calib::DetectorOptionFields()) {
    EXPECT_TRUE(listed.count(f.key)) << f.key;
    if (init[f.key]) {
      EXPECT_EQ(init[f.key].as<std::string>(), f.get(calib::DetectorOptions{})) << f.key;
    }
  }
  EXPECT_EQ(listed.size(), 2 + calib::CalibrationOptionFields().size() + calib::DetectorOptionFields().size());
  // The command made from them reads back into every field.
  want.pictures = false;
  want.background_views = false;
  want.write_session = false;
  const auto cmd = CalibrateStageCommand("/tmp/a session", want);
  std::string session;
  const CalibrateStageOptions back = ParseCalibrateCommand(AfterProgram(cmd), &session);
  EXPECT_EQ(session, "/tmp/a session");
  EXPECT_EQ(ToJson(back).dump(2), ToJson(want).dump(2)) << ShellJoined(cmd);
  // The defaults give the short command.
  EXPECT_EQ(CalibrateStageCommand("S", CalibrateStageOptions{}), (std::vector<std::string>{"ngarig", "calibrate", "S"}));
  // Bad values name the file and key (rig.yaml) or the --set word (command line).
  try {
    ParseRigConfig("calibration: {outlier_px: far}\n", "bad.yaml");
    ADD_FAILURE() << "accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("bad.yaml: calibration.outlier_px"), std::string::npos) << e.what();
  }
  try {
    ParseRigConfig("calibration: {min_views: 0}\n", "range.yaml");
    ADD_FAILURE() << "accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("range.yaml: calibration: "), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("min_views"), std::string::npos) << e.what();
  }
  for (const char* bad : {"nokey=1", "outlier_px=far", "outlier_px", "detector_image=sideways"}) {
    try {
      ParseCalibrateCommand({"calibrate", "S", "--set", bad});
      ADD_FAILURE() << bad << " accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(std::string("--set ") + bad), std::string::npos) << e.what();
    }
  }
}

// Issue #17: every key a section's parser knows is in `config init` (and config init lists no other): the
// parser names its keys when given an unknown one. The planner's options are listed too (commented out,
// since a key given overrides the profile).
TEST(StageCommands, ConfigInitListsEveryKeyEverySectionKnows) {
  const std::string init = DefaultRigConfigYaml();
  const YAML::Node root = YAML::Load(init);
  for (const char* section : {"rig", "drive", "scan", "checks", "camera", "calibration", "export", "serve"}) {
    std::set<std::string> known;
    try {
      ParseRigConfig(std::string(section) + ": {zz_not_a_key: 1}\n", "probe.yaml");
      ADD_FAILURE() << section << " took an unknown key";
    } catch (const std::invalid_argument& e) {
      const std::string m = e.what();
      const auto a = m.find("known: "), b = m.rfind(')');
      ASSERT_NE(a, std::string::npos) << m;
      std::stringstream in(m.substr(a + 7, b - a - 7));
      for (std::string k; std::getline(in, k, ',');) known.insert(k.substr(k.find_first_not_of(' ')));
    }
    std::set<std::string> listed;
    ASSERT_TRUE(root[section] && root[section].IsMap()) << section;
    for (const auto& kv : root[section]) listed.insert(kv.first.as<std::string>());
    EXPECT_EQ(listed, known) << "config init's " << section << " section";
  }
  const std::string plan = init.substr(init.find("\nplan:"), init.find("\nexport:") - init.find("\nplan:"));
  for (const std::string& name : planner::NgaOptionNames()) {
    if (name == "max_opening_m" || name == "friction" || name == "axes") continue;  // max_opening_mm, friction, axes
    EXPECT_NE(plan.find("  # " + name + ": "), std::string::npos) << name << " not in config init's plan section";
  }
  for (const char* key : {"max_opening_mm", "friction", "axes", "profile", "robot_from_table"})
    EXPECT_TRUE(root["plan"][key]) << key;
  // Uncommented, every planner line is a key the plan section takes, at the value the profile gives.
  std::string uncommented;
  std::stringstream lines(init);
  for (std::string line; std::getline(lines, line);) {
    const bool option = line.rfind("  # ", 0) == 0 && line.find(": ") != std::string::npos &&
                        line.find("every other planner option") == std::string::npos;
    uncommented += (option ? "  " + line.substr(4) : line) + "\n";
  }
  const RigConfig all = ParseRigConfig(uncommented, "uncommented.yaml");
  const RigConfig plain = ParseRigConfig(init, "init.yaml");
  for (const std::string& name : planner::NgaOptionNames())
    EXPECT_EQ(planner::GetNgaOption(all.plan, name), planner::GetNgaOption(plain.plan, name)) << name;
}

// rig.yaml's export section takes every field of the export options' table (issue #17), and names the
// file and key of a bad one.
TEST(StageCommands, TheExportSectionTakesEveryExportOption) {
  const RigConfig c = ParseRigConfig(
      "export: {target: can, node: 2, frame: table, max_axes: 3, retransmit_ms: 20, max_tries: 5, window: 4, "
      "max_attempts: 3, timeout_s: 2.5}\n",
      "x.yaml");
  EXPECT_EQ(c.export_target, "can");
  EXPECT_EQ(c.export_node, 2);
  EXPECT_EQ(c.exporting.frame, "table");
  EXPECT_EQ(c.exporting.max_axes, 3);
  EXPECT_EQ(c.exporting.retransmit_ms, 20);
  EXPECT_EQ(c.exporting.max_tries, 5);
  EXPECT_EQ(c.exporting.window, 4);
  EXPECT_EQ(c.exporting.max_attempts, 3);
  EXPECT_DOUBLE_EQ(c.exporting.timeout_s, 2.5);
  for (const auto& [text, expect] : std::vector<std::pair<std::string, std::string>>{
           {"export: {window: 17}\n", "x.yaml: export: export options: "},
           {"export: {max_tries: many}\n", "export.max_tries"},
           {"export: {frame: sideways}\n", "export.frame"},
           {"export: {retries: 3}\n", "known: target, interface, node, file, frame, max_axes"}}) {
    try {
      ParseRigConfig(text, "x.yaml");
      ADD_FAILURE() << text << " accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(expect), std::string::npos) << text << ": " << e.what();
    }
  }
}

// ShellJoined's lines (the recorded commands, the resume command) read back word for word by a real
// shell (/bin/sh printing each word NUL-terminated): spaces, quotes, ; & | $ ` * ? ~ # and a newline.
TEST(StageCommands, ShellJoinedLinesReadBackThroughTheShell) {
  const std::vector<std::string> words = {"ngarig", "run", "--resume", "/tmp/a b/it's", "--set",
                                          "scan.x=1;b", "a&b|c", "$HOME", "`id`", "*.png", "?", "#x",
                                          "~", "line\nbreak", "", "--set", "reconstruction.region=0,0,0,1,1,1"};
  const std::string cmd = "printf '%s\\0' " + ShellJoined(std::vector<std::string>(words.begin() + 1, words.end()));
  FILE* sh = popen(cmd.c_str(), "r");
  ASSERT_NE(sh, nullptr);
  std::string out;
  char buf[256];
  for (std::size_t n; (n = fread(buf, 1, sizeof buf, sh)) > 0;) out.append(buf, n);
  ASSERT_EQ(pclose(sh), 0) << cmd;
  std::vector<std::string> back;
  for (std::size_t a = 0, b; (b = out.find('\0', a)) != std::string::npos; a = b + 1) back.push_back(out.substr(a, b - a));
  EXPECT_EQ(back, std::vector<std::string>(words.begin() + 1, words.end())) << ShellJoined(words);
  EXPECT_EQ(ShellJoined({"ngarig", "--set", "reconstruction.region=0,0,0,1,1,1"}),
            "ngarig --set reconstruction.region=0,0,0,1,1,1");  // plain words stay unquoted
}

// docs/rig-config.md carries every key as `config init` prints it (made from the same tables), between
// two markers: the document cannot drift from the code. NGARIG_UPDATE_GOLDEN=1 rewrites that part.
TEST(StageCommands, TheRigConfigDocumentCarriesConfigInit) {
  const fs::path doc = test::DataDir() / ".." / ".." / "docs" / "rig-config.md";
  std::string text;
  {
    std::ifstream in(doc);
    ASSERT_TRUE(in) << doc;
    text.assign(std::istreambuf_iterator<char>(in), {});
  }
  const std::string begin = "<!-- ngarig config init: begin -->\n", end = "<!-- ngarig config init: end -->";
  const auto a = text.find(begin), b = text.find(end);
  ASSERT_NE(a, std::string::npos) << doc << " has no " << begin;
  ASSERT_NE(b, std::string::npos) << doc << " has no " << end;
  ASSERT_LT(a, b);
  const std::string want = "```yaml\n" + DefaultRigConfigYaml() + "```\n";
  if (std::getenv("NGARIG_UPDATE_GOLDEN")) {
    std::ofstream(doc) << text.substr(0, a + begin.size()) + want + text.substr(b);
    GTEST_SKIP() << "NGARIG_UPDATE_GOLDEN: wrote " << doc << " (nothing compared)";
  }
  EXPECT_EQ(text.substr(a + begin.size(), b - a - begin.size()), want)
      << doc << " differs from `ngarig config init`: run this test with NGARIG_UPDATE_GOLDEN=1";
}

TEST(CancelToken, CancelKeepsTheFirstReasonAndStopsWhatIsRegistered) {
  CancelToken t;
  EXPECT_FALSE(t.reason());
  int stops = 0;
  t.SetStop([&] { ++stops; });
  t.Cancel("aborted from the panel");
  t.Cancel("interrupted by SIGINT");
  EXPECT_EQ(t.reason().value_or(""), "aborted from the panel");
  EXPECT_EQ(stops, 2);  // every Cancel reaches the stop (the turntable's RequestStop is idempotent)
  t.SetStop({});
  t.Cancel("again");
  EXPECT_EQ(stops, 2);
}

// One run's token stops its scan: the motor stopped on the wire (the drive's last statusword has the
// power stage off), the session kept and resumable, no signal handler involved (serve's way).
TEST(ScanStage, ACancelledScanStopsTheMotorAndResumes) {
  test::TempDir dir;
  ScanStageOptions o;
  o.sim = true;
  o.camera = "test";
  o.config = acq::ParseScanConfig("scan: {steps: 6, step_deg: 18, extra_settle_ms: 50}\n", "test");
  o.dir = dir.path() / "session";
  o.handle_signals = false;
  CancelToken token;
  o.cancel = &token;
  int rc = -1;
  std::thread scan([&] { rc = RunStageGuarded([&] { return RunScanStage(o); }); });
  // Cancel once the second view is in the session (polled; the wait is bounded, nothing is timed).
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  bool cancelled = false;
  while (std::chrono::steady_clock::now() < give_up && !cancelled) {
    try {
      if (acq::LoadSession(o.dir).GoodViews(acq::Pass::kObject) >= 2) {
        token.Cancel("test: aborted");
        cancelled = true;
      }
    } catch (const std::exception&) {
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  scan.join();
  ASSERT_TRUE(cancelled);
  EXPECT_EQ(rc, kExitJobFailed);
  const acq::Session s = acq::LoadSession(o.dir);
  EXPECT_EQ(s.status, acq::SessionStatus::kIncomplete);
  EXPECT_GE(s.GoodViews(acq::Pass::kObject), 2);
  EXPECT_LT(s.GoodViews(acq::Pass::kObject), 6);
  bool enabled = false;
  std::optional<uint16_t> last;
  for (const auto& rec : fw::ReadCandumpLog(o.dir / "can.log"))
    if (auto sw = fw::StatuswordInFrame(rec.frame, 1)) {
      last = sw;
      enabled = enabled || fw::DecodeStatusword(*sw) == fw::DriveState::kOperationEnabled;
    }
  EXPECT_TRUE(enabled);
  ASSERT_TRUE(last);
  EXPECT_TRUE(fw::PowerStageOff(*last)) << fw::DescribeStatusword(*last);

  ScanStageOptions r = o;
  CancelToken fresh;
  r.cancel = &fresh;
  r.resume = true;
  EXPECT_EQ(RunStageGuarded([&] { return RunScanStage(r); }), kExitOk);
  EXPECT_EQ(acq::LoadSession(o.dir).status, acq::SessionStatus::kComplete);
}

}  // namespace
}  // namespace ngarig::app
