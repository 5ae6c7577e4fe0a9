# registration: ShIRT-like non-rigid registration (METHOD.md §1) and its control-grid
# transform. Debian 12's libsuitesparse-dev (5.12) ships no CMake config for CHOLMOD.
find_path(CHOLMOD_INCLUDE_DIR cholmod.h PATH_SUFFIXES suitesparse REQUIRED)
find_library(CHOLMOD_LIBRARY cholmod REQUIRED)
find_library(SUITESPARSE_CONFIG_LIBRARY suitesparseconfig REQUIRED)

add_library(arteria_registration control_grid.cpp node_multigrid.cpp registration.cpp)
target_include_directories(arteria_registration PRIVATE ${CHOLMOD_INCLUDE_DIR})
target_link_libraries(arteria_registration
  PUBLIC arteria_core
  PRIVATE ${CHOLMOD_LIBRARY} ${SUITESPARSE_CONFIG_LIBRARY})

file(GLOB registration_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
if(registration_tests)
  arteria_add_tests(arteria_registration ${registration_tests})
endif()
