# ngarig_util: header-only helpers below every module (no state, no heavy dependency).
add_library(ngarig_util INTERFACE)
add_library(ngarig::util ALIAS ngarig_util)
target_include_directories(ngarig_util INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ngarig_util INTERFACE yaml-cpp)
