#pragma once
// The default object: the Utah teapot, tessellated from Newell's 32 bicubic Bezier patches (shipped in
// sim/data/newell_teapot.bpt and compiled in, see sim/data/PROVENANCE.md) into a CLOSED solid of genus 1:
// the handle's hole is open, the spout is solid (capped at its tip), the lid/rim gap is closed by a flat
// annulus, and the handle and spout are trimmed where they enter the body and stitched into it.
//
// Frame: the table frame (z up, metres), base at z = 0, the body's axis on the turntable axis (x = y = 0),
// spout towards +x, handle towards -x. Scaled so the body's radius is `body_radius_m` (the paper's teapot:
// 11 cm, ../shared/seed). docs/sim-rig.md.
#include <Eigen/Core>
#include <array>
#include <string>
#include <vector>

#include "ngarig/planner/mesh.h"

namespace ngarig::sim {

// Bicubic Bezier patches in Newell's text format: patch count, one line of 16 comma-separated
// 1-based control point indices per patch (row-major 4 x 4), point count, "x, y, z" per point.
struct BezierPatches {
  std::vector<std::array<int, 16>> patches;  // 0-based indices into points
  std::vector<Eigen::Vector3d> points;
};
// Throws std::invalid_argument naming the line.
BezierPatches ParseBezierPatches(const std::string& text, const std::string& name = "<patches>");
// Newell's teapot (32 patches, 306 points), as shipped in sim/data/newell_teapot.bpt.
const BezierPatches& NewellTeapotPatches();
// Point (u, v) of patch p, u along the patch's rows, v along its columns; u, v may lie slightly
// outside [0, 1] (the polynomial is extended).
Eigen::Vector3d EvalPatch(const BezierPatches& set, int patch, double u, double v);

struct TeapotOptions {
  double body_radius_m = 0.11;  // radius of the body at its widest (Newell's 2.0 units), metres
  int around = 112;             // body segments around the axis, 16..1024
  int profile = 72;             // body segments along the profile (bottom centre to knob), 16..1024
  int tube_around = 24;         // handle and spout segments around their cross-section, 8..256 (even)
  int handle_along = 40;        // handle segments along its length, 4..1024
  int spout_along = 32;         // spout segments along its length, 4..1024
  // Newell's bottom patch is slightly convex: the teapot would touch the plate at one point and the
  // rim of its foot would float 0.15 units (8 mm at 11 cm) above it. true (default): a flat base disc at
  // z = 0 and a short vertical foot up to the body, which is vertical there (tangent-continuous).
  // false: Newell's bottom patch.
  bool flat_base = true;

  void Check() const;  // throws std::invalid_argument naming the field
};

// The closed teapot mesh (about 19.6k triangles with the defaults). Throws std::runtime_error if the
// construction fails its own checks (closed, manifold, oriented, genus 1, positive volume).
planner::TriangleMesh MakeTeapot(const TeapotOptions& options = {});

}  // namespace ngarig::sim
