# ngarig_mesh: triangle meshes (PLY/OBJ/STL/OFF) and their topology/geometry utilities, shared by the
# simulator, the reconstruction and the planner.
ngarig_module(ngarig_mesh
  SOURCES
    src/mesh.cc
    src/mesh_io.cc
    src/marching_cubes.cc
  PUBLIC_LINKS
    Eigen3::Eigen
  PRIVATE_LINKS
    ngarig_util)
