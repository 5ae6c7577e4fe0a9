# libFuzzer targets: every core/*_fuzz.cpp becomes an executable fuzz-<name> in build/bin.
# Needs clang; scripts/fuzz.sh configures a separate build with ARTERIA_FUZZ=ON and
# -fsanitize=address,fuzzer-no-link on all code so that arteria_core is instrumented too.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "ARTERIA_FUZZ needs clang++ (configure with -DCMAKE_CXX_COMPILER=clang++)")
endif()
file(GLOB fuzz_sources CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/core/*_fuzz.cpp)
foreach(src ${fuzz_sources})
  get_filename_component(name ${src} NAME_WE)
  string(REGEX REPLACE "_fuzz$" "" name ${name})
  add_executable(fuzz-${name} ${src})
  target_link_libraries(fuzz-${name} PRIVATE arteria_core)
  target_compile_options(fuzz-${name} PRIVATE -fsanitize=fuzzer,address)
  target_link_options(fuzz-${name} PRIVATE -fsanitize=fuzzer,address)
endforeach()
