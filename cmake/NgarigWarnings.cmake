# Warning and sanitizer flags, applied through an INTERFACE target that every
# ngarig target links PRIVATE (so consumers of the libraries do not inherit them).
add_library(ngarig_build_flags INTERFACE)
target_compile_options(ngarig_build_flags INTERFACE
  $<$<COMPILE_LANG_AND_ID:CXX,GNU,Clang>:-Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wcast-align -Wformat=2>)
if(NGARIG_WARNINGS_AS_ERRORS)
  target_compile_options(ngarig_build_flags INTERFACE $<$<COMPILE_LANG_AND_ID:CXX,GNU,Clang>:-Werror>)
endif()
if(NGARIG_SANITIZE)
  target_compile_options(ngarig_build_flags INTERFACE -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  target_link_options(ngarig_build_flags INTERFACE -fsanitize=address,undefined)
  # Eigen turns its own aligned allocator on when it sees __SANITIZE_ADDRESS__ (Memory.h: glibc's
  # malloc is then not trusted to align), so an instrumented TU allocates with an offset pointer that
  # the packaged libceres (built without ASan, plain malloc/free) frees: "attempting free on address
  # which was not malloc()-ed" in every calibration (issue #22). glibc aligns to 16 bytes on x86-64,
  # Eigen's alignment here (no AVX): tell every TU so, as libceres was built.
  add_compile_definitions(EIGEN_MALLOC_ALREADY_ALIGNED=1)
endif()

if(NGARIG_TSAN)
  if(NGARIG_SANITIZE)
    message(FATAL_ERROR "NGARIG_TSAN and NGARIG_SANITIZE (ASan) cannot be combined: use two build folders")
  endif()
  target_compile_options(ngarig_build_flags INTERFACE -fsanitize=thread -fno-omit-frame-pointer)
  target_link_options(ngarig_build_flags INTERFACE -fsanitize=thread)
endif()

# ngarig_module(<target> SOURCES ... PUBLIC_LINKS ... PRIVATE_LINKS ...)
# One static library per module; public headers live in <module>/include/ngarig/<module>/.
function(ngarig_module target)
  cmake_parse_arguments(M "" "INCLUDE_DIR" "SOURCES;PUBLIC_LINKS;PRIVATE_LINKS" ${ARGN})
  add_library(${target} STATIC ${M_SOURCES})
  add_library(ngarig::${target} ALIAS ${target})
  if(NOT M_INCLUDE_DIR)
    set(M_INCLUDE_DIR ${CMAKE_CURRENT_SOURCE_DIR}/include)
  endif()
  target_include_directories(${target} PUBLIC ${M_INCLUDE_DIR} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
  target_link_libraries(${target} PUBLIC ${M_PUBLIC_LINKS} PRIVATE ${M_PRIVATE_LINKS} ngarig_build_flags)
  set_target_properties(${target} PROPERTIES POSITION_INDEPENDENT_CODE ON)
endfunction()
