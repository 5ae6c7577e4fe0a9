# Shared plumbing of the command-line tools (output directory contract, exit codes),
# then one thin main per stage: arteria-<stage>.
add_library(arteria_cli app.cpp)
target_link_libraries(arteria_cli PUBLIC arteria_core CLI11::CLI11)

# arteria_add_tool(<stage> <source> <libraries...>) builds build/bin/arteria-<stage>.
function(arteria_add_tool stage source)
  add_executable(arteria-${stage} ${source})
  target_link_libraries(arteria-${stage} PRIVATE arteria_cli ${ARGN})
endfunction()

file(GLOB tool_files CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cmake)
foreach(f ${tool_files})
  include(${f})
endforeach()

arteria_add_tests(arteria_cli app_test.cpp)
