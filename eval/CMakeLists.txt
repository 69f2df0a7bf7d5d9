# ngarig_eval: the reconstruction suite (issue #16) — ground-truth objects x materials x silhouette
# paths on the simulated rig, and the real Middlebury sets; used by `ngarig bench reconstruction` and
# tests/eval. It sits above sim and the planner (it renders and reconstructs), below app.
ngarig_module(ngarig_eval
  SOURCES
    src/reconstruction_suite.cc
  PUBLIC_LINKS
    ngarig_sim
    ngarig_reconstruction
    opencv_core
  PRIVATE_LINKS
    ngarig_nga
    fmt::fmt
    TBB::tbb
    nlohmann_json::nlohmann_json
    opencv_imgcodecs)

# Experiment tool (not installed): one suite case dumped for offline analysis (see its header).
add_executable(ngarig_suite_dump tools/suite_dump.cc)
target_link_libraries(ngarig_suite_dump PRIVATE ngarig_eval fmt::fmt nlohmann_json::nlohmann_json opencv_imgcodecs
                      ngarig_build_flags)
