# Test support library (test-only): temporary directories, seeds, data paths, a main.
add_library(ngarig_test_support STATIC support/src/support.cc support/src/gtest_main.cc)
target_include_directories(ngarig_test_support PUBLIC support/include)
target_link_libraries(ngarig_test_support PUBLIC GTest::gtest PRIVATE ngarig_build_flags)
target_compile_definitions(ngarig_test_support PRIVATE
  NGARIG_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data"
  NGARIG_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# One folder per module, mirroring the source tree.
add_subdirectory(doubles)
add_subdirectory(util)
add_subdirectory(firmware_iface)
add_subdirectory(calib)
add_subdirectory(acquisition)
add_subdirectory(planner)
add_subdirectory(sim)
add_subdirectory(eval)
add_subdirectory(vcan)
add_subdirectory(app)
add_subdirectory(e2e)
if(NGARIG_FUZZ)
  add_subdirectory(fuzz)
endif()

# docs/architecture.md's library table is the CMake targets', and every library links only the layers
# below its own (issue #17).
ngarig_add_script_test(architecture/LibrariesMatchTheDocsAndLinkOnlyDownwards LABELS unit
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/architecture_check.py ${PROJECT_SOURCE_DIR})
