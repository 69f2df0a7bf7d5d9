include(GoogleTest)

# ngarig_add_gtest(<target>
#   MODULE <module>              ctest names become "<module>/<Suite>.<Test>"
#   LABELS <label>...            unit | integration | vcan | e2e | slow
#   SOURCES <file>...
#   LINKS <target>...
#   [TIMEOUT <seconds>])         per-test timeout (default 120)
# Tests are discovered at build time (gtest_discover_tests) so every TEST() is its own
# ctest entry with its labels. The working directory is the build tree; tests find the
# project's own test data through NGARIG_TEST_DATA_DIR (tests/data in the source tree).
function(ngarig_add_gtest target)
  cmake_parse_arguments(T "" "MODULE;TIMEOUT" "LABELS;SOURCES;LINKS" ${ARGN})
  if(NOT T_MODULE)
    message(FATAL_ERROR "ngarig_add_gtest(${target}): MODULE is required")
  endif()
  if(NOT T_LABELS)
    message(FATAL_ERROR "ngarig_add_gtest(${target}): LABELS is required (unit, integration, vcan, e2e, slow)")
  endif()
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 120)
  endif()
  add_executable(${target} ${T_SOURCES})
  target_link_libraries(${target} PRIVATE ${T_LINKS} ngarig_test_support GTest::gtest GTest::gmock ngarig_build_flags)
  gtest_discover_tests(${target}
    TEST_PREFIX "${T_MODULE}/"
    PROPERTIES LABELS "${T_LABELS}" TIMEOUT ${T_TIMEOUT}
    DISCOVERY_TIMEOUT 60)
endfunction()

# ngarig_add_script_test(<name> LABELS ... COMMAND ...) — a ctest entry that runs a command
# (CLI end-to-end checks).
function(ngarig_add_script_test name)
  cmake_parse_arguments(T "" "TIMEOUT" "LABELS;COMMAND" ${ARGN})
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 120)
  endif()
  add_test(NAME ${name} COMMAND ${T_COMMAND})
  set_tests_properties(${name} PROPERTIES LABELS "${T_LABELS}" TIMEOUT ${T_TIMEOUT})
endfunction()
