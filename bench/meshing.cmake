# meshing_bench: arteria-mesh's library (surface preparation, fluid + extruded wall, MSH
# output) beside a plain gmsh tetrahedralisation of the same capped lumen (run by
# bench/meshing.sh).
find_path(GMSH_BENCH_INCLUDE_DIR gmsh.h)
find_library(GMSH_BENCH_LIBRARY gmsh)
if(TARGET arteria_meshing AND GMSH_BENCH_LIBRARY AND GMSH_BENCH_INCLUDE_DIR)
  add_executable(meshing_bench meshing_bench.cpp)
  target_include_directories(meshing_bench PRIVATE ${GMSH_BENCH_INCLUDE_DIR})
  target_link_libraries(meshing_bench PRIVATE arteria_meshing ${GMSH_BENCH_LIBRARY})
  set_target_properties(meshing_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
endif()
