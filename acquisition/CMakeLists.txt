# ngarig_acquisition: cameras (V4L2, recorded frames), the scan controller, sessions on disk.
ngarig_module(ngarig_acquisition
  SOURCES
    src/scan_options.cc
    src/frame_checks.cc
    src/file_system.cc
    src/session.cc
    src/test_camera.cc
    src/recorded_camera.cc
    src/v4l2_camera.cc
    src/scan_controller.cc
    src/turntable_stage.cc
    src/scan_config.cc
    src/option_tables.cc
  PUBLIC_LINKS
    ngarig_firmware_iface
    ngarig_calib
    opencv_core
    yaml-cpp  # ngarig/acquisition/yaml_config.h exposes it (and fmt)
    ngarig_util
    fmt::fmt
  PRIVATE_LINKS
    spdlog::spdlog
    nlohmann_json::nlohmann_json
    opencv_imgproc
    opencv_imgcodecs)

# Google Benchmark programs (scan wall time on the simulated rig).
