#pragma once
// Pictures of a plan: the mesh (software rasteriser, flat shading, z-buffer) with the panel's axes
// as thick segments coloured by rank, from three viewpoints side by side (front, top, oblique).
// Library ngarig_nga_render (OpenCV stays out of this header).
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "ngarig/planner/mesh.h"
#include "ngarig/planner/nga.h"

namespace ngarig::planner {

struct NgaRenderOptions {
  int view_width_px = 420;   // each of the three views
  int view_height_px = 420;
  bool draw_contacts = true;  // the chosen grasp's contacts and closing line
  std::string title;          // printed above the views (e.g. the mesh's name)
};

// 8-bit BGR, row-major, width * height * 3 bytes.
struct BgrImage {
  int width = 0, height = 0;
  std::vector<uint8_t> data;
};

// The colour (B, G, R) of rank k (1-based) in the pictures.
void RankColor(int rank, uint8_t bgr[3]);

BgrImage RenderAxes(const TriangleMesh& mesh, const NgaResult& result, const NgaRenderOptions& options = {});
// Renders and writes a PNG; throws std::runtime_error naming the path when it cannot.
void RenderAxesPng(const TriangleMesh& mesh, const NgaResult& result, const std::filesystem::path& png,
                   const NgaRenderOptions& options = {});

}  // namespace ngarig::planner
