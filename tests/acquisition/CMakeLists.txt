ngarig_add_gtest(acquisition_scan_options_test MODULE acquisition LABELS unit
  SOURCES scan_options_test.cc
  LINKS ngarig_acquisition)
ngarig_add_gtest(acquisition_test MODULE acquisition LABELS unit
  SOURCES frame_checks_test.cc session_test.cc file_system_test.cc cameras_test.cc scan_controller_test.cc
    scan_config_test.cc
  LINKS ngarig_acquisition ngarig_test_doubles nlohmann_json::nlohmann_json opencv_imgproc opencv_imgcodecs)
# The scan over the real stack: fw::Turntable + sim::SimDrive on a VirtualBus (ManualClock).
ngarig_add_gtest(acquisition_scan_sim_stack_test MODULE acquisition LABELS integration
  SOURCES scan_sim_stack_test.cc
  LINKS ngarig_acquisition ngarig_test_doubles ngarig_sim opencv_imgproc opencv_imgcodecs)
# `ngarig scan` through RunCli: exit codes, and short real-time scans of the in-process sim rig.
ngarig_add_gtest(acquisition_scan_cli_test MODULE acquisition LABELS integration
  SOURCES scan_cli_test.cc
  LINKS ngarig_app ngarig_acquisition)
# `ngarig scan --can` over a vcan against `ngarig sim drive` as a separate process (label vcan:
# tests/vcan/run-vcan-suite runs it; skipped without the interface).
ngarig_add_gtest(acquisition_scan_vcan_test MODULE vcan LABELS vcan TIMEOUT 600
  SOURCES scan_vcan_test.cc
  LINKS ngarig_app ngarig_acquisition ngarig_firmware_iface ngarig_sim)
target_compile_definitions(acquisition_scan_vcan_test PRIVATE NGARIG_BIN="$<TARGET_FILE:ngarig>")
add_dependencies(acquisition_scan_vcan_test ngarig)
