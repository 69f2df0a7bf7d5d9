cmake_minimum_required(VERSION 3.25)
project(ngarig VERSION 0.1.0
  DESCRIPTION "Turntable scan-and-plan appliance: CiA 402 over SocketCAN, AprilTag calibration, voxel colouring, Natural Grasping Axis"
  LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(NGARIG_WARNINGS_AS_ERRORS "Treat compiler warnings as errors (CI builds)" OFF)
option(NGARIG_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(NGARIG_TSAN "Build with ThreadSanitizer (the threaded suites: scripts/sanitize)" OFF)
option(NGARIG_FUZZ "Build libFuzzer targets (needs clang)" OFF)
option(NGARIG_BUILD_TESTS "Build the tests" ON)
option(NGARIG_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(NgarigWarnings)
include(NgarigDependencies)
if(NGARIG_FUZZ)
  # Instrument all code for coverage-guided fuzzing (the fuzzer mains link -fsanitize=fuzzer).
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
  # As for the asan preset (cmake/NgarigWarnings.cmake): Eigen's allocator as the packaged libceres has it,
  # so the calibration code (scripts/sanitize runs its tests in this build) frees what it allocated.
  add_compile_definitions(EIGEN_MALLOC_ALREADY_ALIGNED=1)
endif()

# Modules, in dependency order (see docs/architecture.md). Each folder defines
# exactly one library target per module (planner has two: reconstruction and nga).
add_subdirectory(util)
add_subdirectory(firmware_iface)
add_subdirectory(calib)
add_subdirectory(acquisition)
add_subdirectory(planner)
add_subdirectory(sim)
add_subdirectory(eval)
add_subdirectory(app)
if(NGARIG_BUILD_BENCHMARKS)
  add_subdirectory(bench)  # above every module (bench/CMakeLists.txt)
endif()

if(NGARIG_BUILD_TESTS)
  enable_testing()
  include(NgarigTesting)
  add_subdirectory(tests)
endif()
