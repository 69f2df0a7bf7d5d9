# ngarig_app: the command line (a library so tests can call it) and the `ngarig` executable.
configure_file(src/version.h.in ${CMAKE_CURRENT_BINARY_DIR}/generated/version.h @ONLY)
# The appliance loop of `ngarig serve` (its own threads) on its own: the CAN interface to the cell and
# the pipeline behind a callback, so its tests (and ThreadSanitizer, scripts/sanitize) need none of the
# reconstruction or calibration libraries.
ngarig_module(ngarig_appliance
  SOURCES
    src/appliance.cc
  PUBLIC_LINKS
    ngarig_firmware_iface
  PRIVATE_LINKS
    ngarig_acquisition
    spdlog::spdlog
    fmt::fmt)
ngarig_module(ngarig_app
  SOURCES
    src/cli.cc
    src/cmd_run.cc
    src/cmd_board.cc
    src/cmd_sim_render.cc
    src/cmd_sim_camera.cc
    src/cmd_scan.cc
    src/cmd_drive.cc
    src/cmd_sim.cc
    src/cmd_plan.cc
    src/cmd_reconstruct.cc
    src/cmd_calibrate.cc
    src/calibrate_stage.cc
    src/cmd_config.cc
    src/rig_config.cc
    src/report.cc
    src/cmd_serve.cc
    src/cmd_bench.cc
    src/cmd_bench_faults.cc
    src/cmd_export.cc
    src/cmd_canlog.cc
    src/stages.cc
    src/axes_records.cc
  PUBLIC_LINKS
    ngarig_appliance
    ngarig_firmware_iface
    ngarig_acquisition
    ngarig_calib
    ngarig_reconstruction
    ngarig_nga
    ngarig_sim
    ngarig_eval
  PRIVATE_LINKS
    ngarig_util
    CLI11::CLI11
    spdlog::spdlog
    nlohmann_json::nlohmann_json
    ngarig_nga_render
    TBB::tbb
    yaml-cpp
    opencv_imgcodecs
    opencv_imgproc
    opencv_calib3d)
target_include_directories(ngarig_app PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)

add_executable(ngarig src/main.cc)
target_link_libraries(ngarig PRIVATE ngarig_app ngarig_build_flags)
set_target_properties(ngarig PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
