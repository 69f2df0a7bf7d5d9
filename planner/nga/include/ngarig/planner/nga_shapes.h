#pragma once
// Analytic closed test objects for the planner's tests and benchmarks (metres, table frame: z up,
// resting on the plate z = 0 and centred on the turntable axis unless said otherwise). Every mesh is
// closed and outward-oriented.
#include "ngarig/planner/mesh.h"

namespace ngarig::planner::shapes {

// A box sx x sy x sz on the plate (z in [0, sz]), its faces gridded with cells of at most `cell`.
TriangleMesh Box(double sx, double sy, double sz, double cell = 0.005);
// A cylinder of radius r and height h standing on the plate, axis z; `segments` around, the side
// and caps gridded to about the same size.
TriangleMesh Cylinder(double r, double h, int segments = 64);
// An icosphere of radius r resting on the plate (centre (0, 0, r)); `subdivisions` >= 0 gives
// 20 * 4^subdivisions triangles.
TriangleMesh Sphere(double r, int subdivisions = 3);
// The same sphere as a latitude/longitude ("UV") sphere: `segments` around, `rings` from pole to
// pole (triangle fans at the poles, long thin triangles near them).
TriangleMesh UvSphere(double r, int segments = 32, int rings = 16);
// The same surface with every triangle cut at a random interior point into three (`fraction` of the
// triangles, chosen at random from `seed`): the geometry unchanged, the tessellation not.
TriangleMesh SplitAtRandomPoints(const TriangleMesh& m, double fraction, unsigned seed);
// A solid torus segment: centre circle of radius R in the xz plane around `centre`, from angle a0 to
// a1 (radians, measured from +x towards +z), tube radius rt; the two ends capped flat.
TriangleMesh TorusSegment(const Eigen::Vector3d& centre, double R, double rt, double a0, double a1, int along = 48,
                          int around = 16);
// Both meshes in one (overlapping closed components are allowed: a handle welded into a body).
TriangleMesh Append(const TriangleMesh& a, const TriangleMesh& b);
// A solid mug: a cylinder (radius r, height h) with a C-shaped handle on its -x side whose ends
// sink into the body.
TriangleMesh Mug(double r = 0.04, double h = 0.1, int segments = 64);

}  // namespace ngarig::planner::shapes
