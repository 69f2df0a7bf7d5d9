ngarig_add_gtest(calib_camera_test MODULE calib LABELS unit
  SOURCES camera_test.cc
  LINKS ngarig_calib opencv_calib3d)
