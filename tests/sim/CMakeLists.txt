ngarig_add_gtest(sim_faults_test MODULE sim LABELS unit
  SOURCES sim_faults_test.cc
  LINKS ngarig_sim)
ngarig_add_gtest(sim_drive_test MODULE sim LABELS unit
  SOURCES sim_drive_test.cc
  LINKS ngarig_sim)
# The rendered rig (issue #4): teapot, renderer, ground truth, apriltag agreement, rig file, SimCamera, sessions.
ngarig_add_gtest(sim_render_test MODULE sim LABELS unit TIMEOUT 600
  SOURCES render_test.cc
  LINKS ngarig_sim apriltag::apriltag opencv_imgproc opencv_imgcodecs nlohmann_json::nlohmann_json)
# The panel export (issue #8) end to end on the virtual bus with fault injection; issue #9's start/status frames.
ngarig_add_gtest(sim_gripper_test MODULE sim LABELS unit
  SOURCES sim_gripper_test.cc
  LINKS ngarig_sim)
# The reconstruction suite's ground-truth objects and materials (issue #16).
ngarig_add_gtest(sim_objects_test MODULE sim LABELS unit
  SOURCES objects_test.cc
  LINKS ngarig_sim opencv_imgproc)
