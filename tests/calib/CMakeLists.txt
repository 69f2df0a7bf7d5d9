ngarig_add_gtest(calib_camera_test MODULE calib LABELS unit
  SOURCES camera_test.cc
  LINKS ngarig_calib opencv_calib3d)
# Board layouts, tag bitmaps and printable drawings (issue #4).
ngarig_add_gtest(calib_board_test MODULE calib LABELS unit
  SOURCES board_test.cc
  LINKS ngarig_calib apriltag::apriltag opencv_imgcodecs)
# Detection, turntable and intrinsic calibration against the simulator and real photos (issue #6).
ngarig_add_gtest(calib_calibrate_test MODULE calib LABELS unit
  SOURCES calibrate_test.cc
  LINKS ngarig_calib ngarig_sim opencv_imgcodecs opencv_imgproc opencv_aruco fmt::fmt
  TIMEOUT 600)
