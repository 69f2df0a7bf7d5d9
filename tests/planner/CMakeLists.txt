ngarig_add_gtest(planner_options_test MODULE planner LABELS unit
  SOURCES options_test.cc
  LINKS ngarig_reconstruction ngarig_nga)
