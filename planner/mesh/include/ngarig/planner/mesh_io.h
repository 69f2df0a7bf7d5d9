#pragma once
// Mesh files: PLY (ascii, binary little and big endian; per-vertex colours, per-vertex or per-corner
// texture coordinates), OBJ (v [r g b], vt, f with v, v/vt, v//vn, v/vt/vn and negative indices,
// mtllib/usemtl map_Kd for the texture), STL (ascii and binary) and OFF (OFF, COFF).
// Polygons are triangulated by ear clipping in their best-fit plane. Errors throw MeshFormatError
// naming the file and the line (text) or byte offset (binary).
#include <filesystem>
#include <string>

#include "ngarig/planner/mesh.h"

namespace ngarig::planner {

enum class MeshFileFormat { kAuto, kPly, kObj, kStl, kOff };

// The most vertices one polygon may have. Ear clipping is quadratic: one 200 000-gon of 4.5 MB ran
// past a minute (issue #22). Meshes for grasp planning are triangles or quads; a larger polygon is
// a MeshFormatError naming the face ("triangulate the mesh first"). Element counts in headers are
// also checked against what the rest of the file can hold before anything is reserved.
inline constexpr int kMaxPolygonVertices = 1024;

// The format from the file name's extension (.ply .obj .stl .off, any case); throws MeshFormatError
// for anything else.
MeshFileFormat MeshFormatFromPath(const std::filesystem::path& path);

struct MeshLoadOptions {
  MeshFileFormat format = MeshFileFormat::kAuto;  // kAuto: from the extension
  // STL stores every triangle's corners separately: merge exact duplicates so the mesh is
  // connected (default true). Other formats are loaded as they are.
  bool weld_stl = true;
  // Scale applied to positions on load (1 = the file is in metres; 0.001 for millimetres).
  double scale = 1.0;
};

TriangleMesh LoadMesh(const std::filesystem::path& path, const MeshLoadOptions& options = {});

struct MeshSaveOptions {
  MeshFileFormat format = MeshFileFormat::kAuto;  // kAuto: from the extension
  bool binary = true;  // PLY: binary little endian (else ascii); STL: binary (else ascii); OBJ/OFF: text
};

// Writes colours (PLY, OBJ's "v x y z r g b", OFF as COFF) and texture coordinates (PLY's "texcoord"
// face list, OBJ's vt) when the mesh has them; STL keeps geometry only.
void SaveMesh(const TriangleMesh& mesh, const std::filesystem::path& path, const MeshSaveOptions& options = {});

// Parsers over text already in memory (`name` is used in messages); used by the tests.
TriangleMesh ParseObj(const std::string& text, const std::string& name = "<obj>");
TriangleMesh ParseOff(const std::string& text, const std::string& name = "<off>");
TriangleMesh ParsePly(const std::string& bytes, const std::string& name = "<ply>");
TriangleMesh ParseStl(const std::string& bytes, const std::string& name = "<stl>", bool weld = true);

// Triangulates a simple polygon (indices into `vertices`) by ear clipping in its best-fit plane,
// keeping its orientation. Returns the triangles (n - 2 of them for n >= 3).
std::vector<Eigen::Vector3i> TriangulatePolygon(const std::vector<Eigen::Vector3d>& vertices,
                                                const std::vector<int>& polygon);

}  // namespace ngarig::planner
