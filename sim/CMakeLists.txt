# ngarig_sim: the simulated rig — virtual CAN bus, CiA 402 drive, rendered camera, gripper controller.
# Newell's teapot patches (sim/data) are compiled in: the default object needs no files at run time.
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/data/newell_teapot.bpt NGARIG_TEAPOT_PATCHES)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/data/newell_teapot.bpt)
configure_file(src/teapot_data.cc.in ${CMAKE_CURRENT_BINARY_DIR}/generated/teapot_data.cc @ONLY)
ngarig_module(ngarig_sim
  SOURCES
    src/teapot.cc
    src/objects.cc
    src/rig.cc
    src/render.cc
    src/render_bvh.cc
    src/render_trace.cc
    src/render_sensor.cc
    src/render_camera.cc
    src/render_session.cc
    src/sim_camera_adapter.cc
    ${CMAKE_CURRENT_BINARY_DIR}/generated/teapot_data.cc
    src/sim_drive.cc
    src/sim_drive_od.cc
    src/sim_drive_options.cc
    src/sim_drive_profile.cc
    src/sim_drive_runner.cc
    src/sim_drive_sdo.cc
    src/sim_faults.cc
    src/sim_gripper.cc
  PUBLIC_LINKS
    ngarig_firmware_iface
    ngarig_acquisition
    ngarig_calib
    ngarig_mesh
    opencv_core
  PRIVATE_LINKS
    ngarig_util
    TBB::tbb
    spdlog::spdlog
    nlohmann_json::nlohmann_json
    opencv_imgproc
    opencv_imgcodecs)

# Google Benchmark programs (the simulated drive).
