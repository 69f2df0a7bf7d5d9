# The checks below every module (issue #22: YAML aliases, repeated keys).
ngarig_add_gtest(util_yaml_guard_test MODULE util LABELS unit
  SOURCES yaml_guard_test.cc
  LINKS ngarig_util yaml-cpp)
