ngarig_add_gtest(acquisition_scan_options_test MODULE acquisition LABELS unit
  SOURCES scan_options_test.cc
  LINKS ngarig_acquisition)
ngarig_add_gtest(acquisition_test MODULE acquisition LABELS unit
  SOURCES frame_checks_test.cc session_test.cc file_system_test.cc cameras_test.cc scan_controller_test.cc
    scan_config_test.cc
  LINKS ngarig_acquisition nlohmann_json::nlohmann_json opencv_imgproc opencv_imgcodecs)
# The scan over the real stack: fw::Turntable + sim::SimDrive on a VirtualBus (ManualClock).
ngarig_add_gtest(acquisition_scan_sim_stack_test MODULE acquisition LABELS integration
  SOURCES scan_sim_stack_test.cc
  LINKS ngarig_acquisition ngarig_sim opencv_imgproc opencv_imgcodecs)
# `ngarig scan` through RunCli: exit codes, and short real-time scans of the in-process sim rig.
ngarig_add_gtest(acquisition_scan_cli_test MODULE acquisition LABELS integration
  SOURCES scan_cli_test.cc
  LINKS ngarig_app ngarig_acquisition)
