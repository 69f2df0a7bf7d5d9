#pragma once
// The ground-truth object suite (issue #16): closed solids of known topology for the simulated rig, and
// the surface materials the reconstruction is measured on. Every built-in shape is a signed distance
// field meshed by marching cubes (a closed, oriented 2-manifold whatever the shape's genus); the teapot
// is the built-in Bezier teapot; the YCB objects are read from a folder when one is given.
//
// Frame: the table frame (z up, metres), standing on the plate (lowest point at z = 0), centred on the
// turntable axis. docs/sim-rig.md lists the objects and materials.
#include <filesystem>
#include <string>
#include <vector>

#include "ngarig/planner/mesh.h"
#include "ngarig/sim/rig.h"

namespace ngarig::sim {

struct SuiteObject {
  std::string name;         // "box", "mug", ..., "teapot", "ycb-mustard"
  std::string description;  // one line: the shape and what it tests
  planner::TriangleMesh mesh;  // table frame, metres; texture coordinates when the object has a texture
  int genus = 0;            // of the solid (what a reconstruction must keep)
  int components = 1;
  // Volume of the part no camera ring can see into (an open cavity's lower part is not counted here:
  // the evaluation finds what the views can see). Informational.
  std::string notes;
};

// The built-in shapes, in table order: box, cylinder, sphere, cone, torus, mug, bottle, plate, bracket,
// frame, dumbbell, teapot.
std::vector<std::string> BuiltInObjectNames();
// The YCB objects found under `ycb_dir` (e.g. ../shared/data/ycb: folders Ycb*/ with
// textured_simple_reoriented.obj), named "ycb-<name>"; empty when the folder is absent.
std::vector<std::string> YcbObjectNames(const std::filesystem::path& ycb_dir);
// One object by name. `mesh_step_m` is the marching-cubes spacing of the built-in shapes (default
// 1 mm: fine against 2 mm voxels). Throws std::invalid_argument for an unknown name or a missing file.
SuiteObject MakeSuiteObject(const std::string& name, const std::filesystem::path& ycb_dir = {},
                            double mesh_step_m = 0.001);

// The materials (RigConfig::object fields): "glaze" (the procedural ceramic glaze, fine texture),
// "smooth" (slowly varying colour over ~10 cm, dark and blue-ish tones included), "patches" (large
// uniform patches of flat colour, ~4 cm cells, some close to the plate's and the backdrop's colours),
// "glossy" (one uniform colour, strong highlights), "texture" (the mesh's own texture map; only for
// objects that have one), "dark" (uniform dark matte, near the plate's grey).
std::vector<std::string> SuiteMaterialNames();
bool MaterialApplies(const std::string& material, const SuiteObject& object);
// Sets rig.object.material, colour, specular and shininess for the named material. Throws
// std::invalid_argument for an unknown name.
void ApplyMaterial(const std::string& material, ObjectOptions& object);

}  // namespace ngarig::sim
