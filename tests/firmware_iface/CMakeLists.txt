ngarig_add_gtest(firmware_iface_can_frame_test MODULE firmware_iface LABELS unit
  SOURCES can_frame_test.cc
  LINKS ngarig_firmware_iface)
