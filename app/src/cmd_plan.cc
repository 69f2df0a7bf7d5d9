// ngarig plan: the Natural Grasping Axis panel of a session's reconstruction or of a mesh file
// (planner/nga, docs/nga.md), written as axes.json (docs/axes.schema.json), optionally pictured.
//   ngarig plan SESSION [--out SESSION/plan/axes.json]
//   ngarig plan --mesh FILE.{ply,obj,stl,off} [--mesh-unit m|mm] --out axes.json [--render axes.png]
#include <spdlog/spdlog.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "command.h"
#include "ngarig/app/stages.h"
#include "ngarig/app/cli.h"
#include "ngarig/app/report.h"
#include "ngarig/planner/mesh_io.h"
#include "ngarig/planner/nga.h"
#include "ngarig/planner/nga_json.h"
#include "ngarig/planner/nga_render.h"
#include "version.h"
#include "ngarig/acquisition/session.h"

namespace ngarig::app {
namespace {

namespace fs = std::filesystem;

struct PlanArgs {
  std::string session, mesh, mesh_unit = "m", out, render, robot_from_table;
  double max_opening_mm = 250;
  double friction = 0.5;
  int axes = 6;
  std::string profile;               // "" = scan for a session, cad for --mesh
  std::vector<std::string> options;  // NAME=VALUE
};

// {"R": [9 row-major], "t": [3]} (docs/conventions.md), or a 4 x 4 row-major matrix {"matrix": [16]}.
Eigen::Matrix4d ReadTransform(const fs::path& path) {
  std::ifstream f(path);
  if (!f) throw std::invalid_argument("--robot-from-table: cannot read " + path.string());
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(f);
  } catch (const std::exception& e) {
    throw std::invalid_argument("--robot-from-table: " + path.string() + " is not JSON: " + e.what());
  }
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  auto number = [&](const nlohmann::json& v) {
    if (!v.is_number()) throw std::invalid_argument("--robot-from-table: " + path.string() + ": non-numeric entry");
    return v.get<double>();
  };
  if (j.contains("R") && j.contains("t") && j["R"].is_array() && j["R"].size() == 9 && j["t"].is_array() &&
      j["t"].size() == 3) {
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) T(r, c) = number(j["R"][3 * r + c]);
      T(r, 3) = number(j["t"][r]);
    }
  } else if (j.contains("matrix") && j["matrix"].is_array() && j["matrix"].size() == 16) {
    for (int k = 0; k < 16; ++k) T(k / 4, k % 4) = number(j["matrix"][k]);
  } else {
    throw std::invalid_argument("--robot-from-table: " + path.string() +
                                " must hold {\"R\": [9 numbers, row-major], \"t\": [3 numbers]} (metres)");
  }
  return T;
}

std::string Fixed(double v, int precision) {
  std::ostringstream s;
  s << std::fixed << std::setprecision(precision) << v;
  return s.str();
}

PlanStageOptions ToStageOptions(const PlanArgs& a) {
  PlanStageOptions so = DefaultPlanStageOptions(planner::NgaProfileFromName(
      !a.profile.empty() ? a.profile : (a.session.empty() ? std::string("cad") : std::string("scan"))));
  so.session = a.session;
  so.mesh = a.mesh;
  so.mesh_unit = a.mesh_unit;
  so.out = a.out;
  so.render = a.render;
  planner::NgaOptions& o = so.nga;
  o.max_opening_m = a.max_opening_mm / 1000.0;
  o.friction = a.friction;
  o.axes = a.axes;
  for (const std::string& kv : a.options) {
    const auto eq = kv.find('=');
    if (eq == std::string::npos || eq == 0)
      throw std::invalid_argument("--option " + kv + ": write NAME=VALUE (e.g. --option parallelism_deg=20)");
    const std::string name = kv.substr(0, eq), value = kv.substr(eq + 1);
    double v = 0;
    std::size_t used = 0;
    try {
      v = std::stod(value, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != value.size() || value.empty())
      throw std::invalid_argument("--option " + kv + ": '" + value + "' is not a number");
    planner::SetNgaOption(o, name, v);
  }
  if (!a.robot_from_table.empty()) {
    o.robot_from_table = ReadTransform(a.robot_from_table);
    so.robot_from_table_file = a.robot_from_table;
  }
  return so;
}

}  // namespace

PlanStageOptions DefaultPlanStageOptions(planner::NgaProfile profile) {
  PlanStageOptions so;
  so.profile = profile;
  planner::ApplyNgaProfile(so.nga, profile);
  return so;
}

int RunPlanStage(const PlanStageOptions& so) {
  if (so.session.empty() == so.mesh.empty())
    throw std::invalid_argument("ngarig plan: give a SESSION folder or --mesh FILE (one of them)");
  const std::string session_arg = so.session.string();
  fs::path mesh_path, out = so.out;
  if (!so.session.empty()) {
    const fs::path session = so.session;
    if (!fs::is_directory(session))
      throw std::invalid_argument("ngarig plan: no session folder " + session.string());
    // The session is validated as every other stage does (session.json, no links inside: the mesh
    // was read through a symlinked reconstruction/, issue #22).
    acq::LoadSession(session);
    mesh_path = session / "reconstruction" / "mesh.ply";
    if (!fs::exists(mesh_path))
      throw std::invalid_argument("ngarig plan: " + mesh_path.string() +
                                  " does not exist: the reconstruction has not been run for this session "
                                  "(run `ngarig reconstruct " + session.string() + "` first)");
    if (out.empty()) out = session / "plan" / "axes.json";
  } else {
    mesh_path = so.mesh;
    if (!fs::exists(mesh_path)) throw std::invalid_argument("ngarig plan: no mesh file " + mesh_path.string());
    if (out.empty()) throw std::invalid_argument("ngarig plan --mesh: give --out axes.json");
  }
  const planner::NgaOptions& o = so.nga;
  const planner::NgaProfile profile = so.profile;
  o.Check();

  planner::MeshLoadOptions load;
  load.scale = so.mesh_unit == "mm" ? 0.001 : 1.0;
  const planner::TriangleMesh mesh = planner::LoadMesh(mesh_path, load);
  spdlog::info("plan: {} ({} vertices, {} triangles, unit {}), profile {}", mesh_path.string(), mesh.vertices.size(),
               mesh.faces.size(), so.mesh_unit, planner::NgaProfileName(profile));
  const planner::NgaResult r = planner::NgaPlanner(o).Plan(mesh);

  planner::AxesJsonContext ctx;
  ctx.generator = std::string("ngarig ") + NGARIG_VERSION;
  ctx.mesh_path = mesh_path.string();
  ctx.session = session_arg;
  ctx.mesh_unit = so.mesh_unit;
  planner::WriteAxesJson(out, r, o, ctx);
  if (!so.render.empty()) {
    planner::NgaRenderOptions ro;
    ro.title = mesh_path.filename().string();
    planner::RenderAxesPng(mesh, r, so.render.string(), ro);
  }

  // With a session: the axes drawn onto its captured frames through each view's calibrated camera.
  std::vector<fs::path> overlays;
  if (!so.session.empty()) overlays = DrawAxesOnFrames(so.session, 3, out, so.session / "plan");
  std::cout << "ngarig plan " << mesh_path.string() << ": " << r.surfaces.size() << " mega-surfaces, "
            << r.couples.size() << " facing couples, " << r.axes.size() << " axes in "
            << Fixed(r.timings.total_ms, 1) << " ms\n";
  for (const auto& ax : r.axes) {
    const Eigen::Vector3d mid = 0.5 * (ax.segment.a + ax.segment.b);
    std::cout << "  #" << ax.rank << "  dir (" << Fixed(ax.direction.x(), 3) << ", " << Fixed(ax.direction.y(), 3)
              << ", " << Fixed(ax.direction.z(), 3) << ")  through (" << Fixed(mid.x() * 1000, 1) << ", "
              << Fixed(mid.y() * 1000, 1) << ", " << Fixed(mid.z() * 1000, 1) << ") mm  length "
              << Fixed(ax.segment.length() * 1000, 1) << " mm  score " << Fixed(ax.score_m2 * 1e4, 1)
              << " cm2  gap " << Fixed(ax.eigen_gap, 2) << (ax.ill_defined ? " ILL-DEFINED" : "") << "  width "
              << Fixed(ax.checks.width_m * 1000, 1) << " mm  "
              << (ax.checks.passed ? "grasp ok" : "grasp fails") << "  epsilon " << Fixed(ax.checks.epsilon, 4) << "\n";
  }
  std::cout << "wrote " << out.string() << (so.render.empty() ? "" : " and " + so.render.string());
  for (const auto& picture : overlays) std::cout << ", " << picture.string();
  std::cout << "\n";
  if (r.axes.empty()) {
    spdlog::error("plan: no grasping axis found ({}); axes.json lists none",
                  r.warnings.empty() ? "see the warnings" : r.warnings.back());
    return kExitJobFailed;
  }
  return kExitOk;
}

namespace {

CLI::App* AddPlanCommand(CLI::App& app, const std::shared_ptr<PlanArgs>& args) {
  auto* cmd = app.add_subcommand(
      "plan", "Plan the Natural Grasping Axes of a session's reconstruction or of a mesh and write axes.json");
  cmd->add_option("session", args->session, "session folder (reads SESSION/reconstruction/mesh.ply)");
  cmd->add_option("--mesh", args->mesh, "a closed triangle mesh in the table frame (.ply .obj .stl .off)");
  cmd->add_option("--mesh-unit", args->mesh_unit, "unit of the mesh file")
      ->check(CLI::IsMember({"m", "mm"}))
      ->capture_default_str();
  cmd->add_option("--max-opening-mm", args->max_opening_mm, "the gripper's maximum opening d_max, mm")
      ->check(CLI::Range(1.0, 2000.0))
      ->capture_default_str();
  cmd->add_option("--friction", args->friction, "Coulomb friction mu of the finger pads")
      ->check(CLI::Range(0.01, 2.0))
      ->capture_default_str();
  cmd->add_option("--axes", args->axes, "size K of the ranked panel")->check(CLI::Range(1, 100))->capture_default_str();
  cmd->add_option("--out", args->out, "axes.json to write (default for a session: SESSION/plan/axes.json)");
  cmd->add_option("--render", args->render, "also draw the mesh and its axes from three viewpoints to this PNG");
  cmd->add_option("--robot-from-table", args->robot_from_table,
                  "JSON {\"R\": [9], \"t\": [3]} mapping table to robot coordinates (default identity)");
  cmd->add_option("--profile", args->profile,
                  "planner profile: scan (a reconstruction: pad-scale normals, area-weighted influences; the default for "
                  "a SESSION) or cad (the paper as written; the default for --mesh); --option overrides either")
      ->check(CLI::IsMember({"cad", "scan"}));
  cmd->add_option("--option", args->options,
                  "any planner option by name, NAME=VALUE (docs/nga.md), e.g. --option parallelism_deg=20");
  return cmd;
}

}  // namespace

void RegisterPlanCommand(CLI::App& app, CommandAction& action) {
  auto args = std::make_shared<PlanArgs>();
  CLI::App* cmd = AddPlanCommand(app, args);
  cmd->callback([&action, args] { action = [args] { return RunPlanStage(ToStageOptions(*args)); }; });
}

PlanStageOptions ParsePlanCommand(const std::vector<std::string>& args) {
  CLI::App app{"ngarig"};
  auto a = std::make_shared<PlanArgs>();
  AddPlanCommand(app, a);
  ParseStageArgs(app, args);
  return ToStageOptions(*a);
}

std::vector<std::string> PlanStageCommand(const PlanStageOptions& so) {
  std::vector<std::string> v = {"ngarig", "plan"};
  if (!so.session.empty()) v.push_back(so.session.string());
  if (!so.mesh.empty()) v.insert(v.end(), {"--mesh", so.mesh.string()});
  if (so.mesh_unit != "m") v.insert(v.end(), {"--mesh-unit", so.mesh_unit});
  if (!so.out.empty()) v.insert(v.end(), {"--out", so.out.string()});
  if (!so.render.empty()) v.insert(v.end(), {"--render", so.render.string()});
  v.insert(v.end(), {"--profile", planner::NgaProfileName(so.profile)});
  // Every planner option that differs from the profile's, by name (the table axes.json's "options" uses).
  const PlanStageOptions d = DefaultPlanStageOptions(so.profile);
  for (const std::string& name : planner::NgaOptionNames()) {
    const double value = planner::GetNgaOption(so.nga, name);
    if (value != planner::GetNgaOption(d.nga, name)) v.insert(v.end(), {"--option", name + "=" + CliNumber(value)});
  }
  if (!so.robot_from_table_file.empty()) v.insert(v.end(), {"--robot-from-table", so.robot_from_table_file.string()});
  return v;
}

}  // namespace ngarig::app
