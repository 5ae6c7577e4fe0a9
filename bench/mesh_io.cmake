# Mesh IO timing, run by bench/mesh_io.sh against meshio.
add_executable(mesh_io_bench ${CMAKE_CURRENT_SOURCE_DIR}/mesh_io_bench.cpp)
target_link_libraries(mesh_io_bench PRIVATE arteria_core)
