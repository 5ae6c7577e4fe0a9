# Benchmarks: each in bench/<topic>.cmake (Google Benchmark executables) with a script
# bench/<topic>.sh that runs it beside the peers and prints ratios. Not part of ctest.
find_package(benchmark REQUIRED)
file(GLOB bench_files CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cmake)
foreach(f ${bench_files})
  include(${f})
endforeach()
