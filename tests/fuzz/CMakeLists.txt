# libFuzzer targets (configure with the `fuzz` preset: clang, NGARIG_FUZZ=ON).
# Each target has a seed corpus in corpus/<name>/; scripts/test runs each for a few seconds.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "NGARIG_FUZZ needs clang (cmake --preset fuzz)")
endif()
add_custom_target(ngarig_fuzzers)  # builds every fuzzer, nothing else
function(ngarig_add_fuzzer name)
  cmake_parse_arguments(F "" "" "SOURCES;LINKS" ${ARGN})
  add_executable(fuzz_${name} ${F_SOURCES})
  target_compile_options(fuzz_${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(fuzz_${name} PRIVATE ${F_LINKS})
  add_dependencies(ngarig_fuzzers fuzz_${name})
endfunction()

ngarig_add_fuzzer(candump_line SOURCES candump_line_fuzz.cc LINKS ngarig_firmware_iface)
ngarig_add_fuzzer(candump_log SOURCES candump_log_fuzz.cc LINKS ngarig_firmware_iface)
ngarig_add_fuzzer(virtual_bus_faults SOURCES virtual_bus_faults_fuzz.cc LINKS ngarig_firmware_iface)
ngarig_add_fuzzer(session_loader SOURCES session_loader_fuzz.cc LINKS ngarig_acquisition)
ngarig_add_fuzzer(mesh_loader SOURCES mesh_loader_fuzz.cc LINKS ngarig_mesh ngarig_nga spdlog::spdlog)
ngarig_add_fuzzer(canopen_frames SOURCES canopen_frames_fuzz.cc LINKS ngarig_firmware_iface)
ngarig_add_fuzzer(gripper_frames SOURCES gripper_frames_fuzz.cc LINKS ngarig_sim)
