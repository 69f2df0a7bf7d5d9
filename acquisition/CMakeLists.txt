# ngarig_acquisition: cameras (V4L2, recorded frames), the scan controller, sessions on disk.
ngarig_module(ngarig_acquisition
  SOURCES
    src/scan_options.cc
  PUBLIC_LINKS
    ngarig_firmware_iface
    ngarig_calib
  PRIVATE_LINKS
    spdlog::spdlog
    nlohmann_json::nlohmann_json)
