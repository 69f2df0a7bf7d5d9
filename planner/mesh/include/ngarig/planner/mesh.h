#pragma once
// ngarig_mesh: a plain triangle mesh (metres) and the topology/geometry utilities the simulator,
// the reconstruction and the planner share. File formats are in mesh_io.h.
//
// Orientation: faces are counter-clockwise seen from outside, so face normals point outwards and
// the signed volume of a closed, outward-oriented mesh is positive.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace ngarig::planner {

// A malformed mesh file or an unusable mesh (exit code 2 in the CLI). The message names the file,
// the line (text formats) or byte offset (binary formats), what was wrong and what to do.
class MeshFormatError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

struct TriangleMesh {
  std::vector<Eigen::Vector3d> vertices;  // positions, metres
  std::vector<Eigen::Vector3i> faces;     // vertex indices, counter-clockwise seen from outside

  // Optional per-vertex colour, linear RGB in [0, 1]: empty, or one per vertex.
  std::vector<Eigen::Vector3f> colors;
  // Optional texture coordinates per face corner (as OBJ's vt): `uvs` holds the coordinates (u right,
  // v UP, as OBJ/PLY: v = 0 is the BOTTOM row of the texture image), `face_uvs` (empty, or one per face)
  // indexes into it for each corner.
  std::vector<Eigen::Vector2d> uvs;
  std::vector<Eigen::Vector3i> face_uvs;
  // Texture image of `uvs`, absolute or relative to the current directory; empty when none.
  std::string texture_path;

  bool HasColors() const { return !colors.empty() && colors.size() == vertices.size(); }
  bool HasUvs() const { return !face_uvs.empty() && face_uvs.size() == faces.size(); }

  // Throws MeshFormatError when an index is out of range or an attribute array has the wrong size.
  void Validate() const;
};

// ---- geometry -------------------------------------------------------------------------------

Eigen::AlignedBox3d BoundingBox(const TriangleMesh& m);
double SurfaceArea(const TriangleMesh& m);
// Signed volume by the divergence theorem (positive for a closed outward-oriented mesh; meaningless
// for open meshes).
double SignedVolume(const TriangleMesh& m);
// Unit face normals (zero for degenerate faces).
std::vector<Eigen::Vector3d> FaceNormals(const TriangleMesh& m);
// Unit vertex normals, the faces' normals weighted by the corner angle (zero where undefined).
std::vector<Eigen::Vector3d> VertexNormals(const TriangleMesh& m);
// Applies x -> T x to the vertices (normals follow automatically: they are not stored).
// A reflection (det < 0) also flips every face so the mesh stays outward-oriented.
void Transform(TriangleMesh& m, const Eigen::Affine3d& T);

// ---- cleaning -------------------------------------------------------------------------------

// Merges vertices closer than eps (metres; eps = 0 merges exact duplicates only), keeping the first
// vertex's attributes, then drops faces that became degenerate (two equal indices). Returns the
// number of vertices removed.
std::size_t WeldVertices(TriangleMesh& m, double eps);
// Drops faces with a repeated vertex index or an area <= area_eps (m^2). Returns the number dropped.
std::size_t RemoveDegenerateFaces(TriangleMesh& m, double area_eps = 0.0);
// Drops vertices no face uses. Returns the number dropped.
std::size_t RemoveUnreferencedVertices(TriangleMesh& m);

// ---- smoothing ------------------------------------------------------------------------------

// Taubin's lambda|mu smoothing (G. Taubin, "A signal processing approach to fair surface design",
// SIGGRAPH 1995): `iterations` pairs of umbrella-operator steps, x += lambda * L(x) then
// x += mu * L(x), with uniform weights over each vertex's edge neighbours. It removes the
// voxel staircase of a marching-cubes mesh without the shrinkage of plain Laplacian smoothing, and
// keeps the topology (only positions move). Defaults: lambda 0.5, mu -0.53 (pass band k_PB ~ 0.1).
// Boundary vertices (of an open mesh) stay fixed. Throws std::invalid_argument unless
// 0 < lambda < -mu and iterations >= 0.
void TaubinSmooth(TriangleMesh& m, int iterations, double lambda = 0.5, double mu = -0.53);

// ---- topology -------------------------------------------------------------------------------

// The undirected edges used by exactly one face, as (a, b) in that face's orientation.
std::vector<std::pair<int, int>> BoundaryEdges(const TriangleMesh& m);
// A connected-component label per face (faces sharing an edge are connected); returns the number
// of components and fills `labels` when given.
int ConnectedComponents(const TriangleMesh& m, std::vector<int>* labels = nullptr);

struct MeshTopology {
  std::size_t vertices = 0;            // referenced vertices
  std::size_t edges = 0;               // undirected edges
  std::size_t faces = 0;
  std::size_t boundary_edges = 0;      // edges with one face
  std::size_t nonmanifold_edges = 0;   // edges with three or more faces
  std::size_t misoriented_edges = 0;   // edges whose two faces traverse them in the same direction
  std::size_t nonmanifold_vertices = 0;  // vertices whose faces do not form one fan (a "bow tie")
  int components = 0;
  long euler = 0;                      // V - E + F
  bool closed = false;                 // no boundary edges and edge-manifold
  bool manifold = false;               // edge- and vertex-manifold
  bool oriented = false;               // consistently oriented (no misoriented edge)
  // Total genus, from euler = 2 * components - 2 * genus; only meaningful when closed, manifold and
  // oriented (-1 otherwise).
  int genus = -1;
};
MeshTopology AnalyzeTopology(const TriangleMesh& m);
long EulerCharacteristic(const TriangleMesh& m);
bool IsClosed(const TriangleMesh& m);
bool IsManifold(const TriangleMesh& m);

}  // namespace ngarig::planner
