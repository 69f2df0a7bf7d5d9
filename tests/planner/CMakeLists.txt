ngarig_add_gtest(planner_options_test MODULE planner LABELS unit
  SOURCES options_test.cc
  LINKS ngarig_reconstruction ngarig_nga)
ngarig_add_gtest(planner_mesh_test MODULE planner LABELS unit
  SOURCES mesh_test.cc
  LINKS ngarig_mesh)
ngarig_add_gtest(planner_nga_test MODULE planner LABELS unit
  SOURCES nga_test.cc
  LINKS ngarig_nga ngarig_nga_render nlohmann_json::nlohmann_json)
ngarig_add_gtest(planner_nga_teapot_test MODULE planner LABELS unit
  SOURCES nga_teapot_test.cc
  LINKS ngarig_nga ngarig_nga_render ngarig_sim nlohmann_json::nlohmann_json TBB::tbb)
ngarig_add_gtest(planner_reconstruction_test MODULE planner LABELS unit TIMEOUT 300
  SOURCES reconstruction_test.cc
  LINKS ngarig_reconstruction ngarig_test_doubles nlohmann_json::nlohmann_json opencv_imgcodecs opencv_imgproc)
ngarig_add_gtest(planner_nga_ycb_test MODULE planner LABELS unit
  SOURCES nga_ycb_test.cc
  LINKS ngarig_nga)
# Issue #7's targets on the simulated teapot and the Middlebury data sets (~1 min; skips Middlebury
# loudly without ../shared/data).
ngarig_add_gtest(planner_reconstruction_eval_test MODULE planner LABELS integration TIMEOUT 600
  SOURCES reconstruction_eval_test.cc
  LINKS ngarig_reconstruction ngarig_sim nlohmann_json::nlohmann_json opencv_imgproc)
ngarig_add_gtest(planner_nga_scan_profile_test MODULE planner LABELS unit
  SOURCES nga_scan_profile_test.cc
  LINKS ngarig_nga ngarig_sim)
ngarig_add_gtest(planner_reconstruction_observed_test MODULE planner LABELS unit
  SOURCES reconstruction_observed_test.cc
  LINKS ngarig_reconstruction)
# Issue #18: the same shape in several tessellations gives the same flags and top axis.
ngarig_add_gtest(planner_nga_tessellation_test MODULE planner LABELS unit
  SOURCES nga_tessellation_test.cc
  LINKS ngarig_nga ngarig_reconstruction ngarig_sim ngarig_test_doubles)
# Issue #18 item 4: the Ferrari–Canny epsilon of each axis's contacts.
ngarig_add_gtest(planner_grasp_quality_test MODULE planner LABELS unit
  SOURCES grasp_quality_test.cc
  LINKS ngarig_nga)
# The same epsilon recomputed from axes.json by an independent brute force (numpy, no hull library) on a
# box, the YCB soup can and, when present, ../shared/data/ycb.
ngarig_add_script_test(planner/axes_epsilon_matches_an_independent_brute_force LABELS unit TIMEOUT 300
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/grasp_quality_check.py $<TARGET_FILE:ngarig>
          ${CMAKE_CURRENT_BINARY_DIR}/grasp_quality_work)
