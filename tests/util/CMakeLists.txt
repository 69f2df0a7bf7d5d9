# The checks below every module (issue #22: YAML aliases, repeated keys).
ngarig_add_gtest(util_yaml_guard_test MODULE util LABELS unit
  SOURCES yaml_guard_test.cc
  LINKS ngarig_util yaml-cpp)
# Every result file written whole or not at all (issue #17).
ngarig_add_gtest(util_atomic_write_test MODULE util LABELS unit
  SOURCES atomic_write_test.cc
  LINKS ngarig_util)
