# ROUKF benchmark: filter overhead against a model step, and ensemble engine speed-ups.
# A plain driver rather than Google Benchmark, because the MPI engine needs every rank in
# the same collective loop; bench/assimilation.sh runs it and prints the ratios.
if(TARGET arteria_assimilation)
  add_executable(assimilation_bench ${CMAKE_CURRENT_LIST_DIR}/assimilation_bench.cpp)
  target_link_libraries(assimilation_bench PRIVATE arteria_assimilation)
endif()
