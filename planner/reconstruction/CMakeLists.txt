# ngarig_reconstruction: silhouettes, visual hull, voxel colouring, meshing. CGAL is PRIVATE.
ngarig_module(ngarig_reconstruction
  SOURCES
    src/reconstruction_options.cc
  PUBLIC_LINKS
    ngarig_calib
    Eigen3::Eigen
  PRIVATE_LINKS
    spdlog::spdlog)
