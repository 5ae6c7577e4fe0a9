# End-to-end tests of the command-line tools. Each stage registers its own in
# tests/<stage>.cmake (add_test with scripts under tests/), so stages never edit this file.
set(ARTERIA_TEST_PYTHON ${SYSTEM_PYTHON})
file(GLOB e2e_files CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cmake)
foreach(f ${e2e_files})
  include(${f})
endforeach()
