# ngarig_nga: mega-surfaces, facing couples, the quadratic criterion, positioning, confining, grasp
# checks, the Ferrari–Canny epsilon, axes.json (docs/nga.md). ngarig_nga_render: the plan's pictures (OpenCV, kept apart so the
# planner itself needs only Eigen).
ngarig_module(ngarig_nga
  SOURCES
    src/nga_options.cc
    src/nga_prepare.cc
    src/nga_surfaces.cc
    src/nga_criterion.cc
    src/nga_geometry.cc
    src/nga_planner.cc
    src/nga_json.cc
    src/nga_shapes.cc
    src/grasp_quality.cc
  PUBLIC_LINKS
    ngarig_util  # ngarig/util/input_error.h in public headers
    Eigen3::Eigen
    ngarig_mesh
  PRIVATE_LINKS
    spdlog::spdlog
    TBB::tbb
    Qhull::qhull_r  # grasp_quality.cc: the wrench hull
    nlohmann_json::nlohmann_json)

ngarig_module(ngarig_nga_render
  SOURCES
    src/nga_render.cc
  PUBLIC_LINKS
    ngarig_nga
  PRIVATE_LINKS
    ngarig_util
    opencv_core
    opencv_imgproc
    opencv_imgcodecs)

# Google Benchmark programs (planner speed on 5k / 20k / 80k triangles).
