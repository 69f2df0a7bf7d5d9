// The stages' effective options as JSON (run.json's stages[].options; ngarig/app/stages.h).
#include <nlohmann/json.hpp>

#include "ngarig/app/stages.h"

namespace ngarig::app {

using nlohmann::json;

json ToJson(const planner::ReconstructionOptions& o) {
  json region = nullptr;
  if (!o.region.isEmpty())
    region = {{"min", {o.region.min().x(), o.region.min().y(), o.region.min().z()}},
              {"max", {o.region.max().x(), o.region.max().y(), o.region.max().z()}}};
  const planner::SilhouetteOptions& s = o.silhouette;
  return {{"voxel_mm", o.voxel_mm},
          {"max_voxel_px", o.max_voxel_px},
          {"coarse_levels", o.coarse_levels},
          {"region_m", region},
          {"clip_silhouettes_to_region", o.clip_silhouettes_to_region},
          {"ground_plane", o.ground_plane},
          {"ground_margin_mm", o.ground_margin_mm},
          {"min_views", o.min_views},
          {"min_view_fraction", o.min_view_fraction},
          {"bbox_margin_mm", o.bbox_margin_mm},
          {"hull_veto_views", o.hull_veto_views},
          {"repair_silhouettes", o.repair_silhouettes},
          {"colouring", o.colouring},
          {"measure", planner::ConsistencyMeasureName(o.measure)},
          {"threshold", o.threshold},
          {"adaptive_threshold", o.adaptive_threshold},
          {"adaptive_gain", o.adaptive_gain},
          {"normalise_shading", o.normalise_shading},
          {"exclude_highlights", o.exclude_highlights},
          {"max_view_angle_deg", o.max_view_angle_deg},
          {"min_support", o.min_support},
          {"preserve_topology", o.preserve_topology},
          {"silhouette_rule", o.silhouette_rule},
          {"min_footprint_px", o.min_footprint_px},
          {"max_iterations", o.max_iterations},
          {"max_carved_fraction", o.max_carved_fraction},
          {"max_carve_depth_mm", o.max_carve_depth_mm},
          {"close_radius_mm", o.close_radius_mm},
          {"self_check", o.self_check},
          {"self_check_iou_margin", o.self_check_iou_margin},
          {"self_check_max_inconsistent", o.self_check_max_inconsistent},
          {"self_check_min_silhouette_agreement", o.self_check_min_silhouette_agreement},
          {"self_check_max_plate_gap_voxels", o.self_check_max_plate_gap_voxels},
          {"surface", planner::SurfaceMethodName(o.surface)},
          {"smooth", o.smooth},
          {"min_component_fraction", o.min_component_fraction},
          {"threads", o.threads},
          {"silhouette",
           {{"method", planner::SilhouetteMethodName(s.method)},
            {"background_chi2", s.background_chi2},
            {"shadow_min_ratio", s.shadow_min_ratio},
            {"shadow_max_ratio", s.shadow_max_ratio},
            {"background_inclusive", s.background_inclusive},
            {"dark_threshold", s.dark_threshold},
            {"dark_dilate_px", s.dark_dilate_px},
            {"dark_erode_px", s.dark_erode_px},
            {"region_radius_m", s.region_radius_m},
            {"region_height_m", s.region_height_m},
            {"colour_model_min_probability", s.colour_model_min_probability},
            {"open_px", s.open_px},
            {"close_px", s.close_px},
            {"min_blob_px", s.min_blob_px},
            {"max_hole_px", s.max_hole_px}}}};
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
