# sdf_bench: distance/ against CGAL's AABB tree and OpenVDB's meshToLevelSet (run by
# bench/sdf.sh, which adds scipy's EDT). OpenVDB is a benchmark-only peer.
find_library(OPENVDB_LIBRARY openvdb)
find_path(OPENVDB_INCLUDE_DIR openvdb/openvdb.h)
find_library(IMATH_LIBRARY NAMES Imath Imath-3_1)  # OpenVDB's half type
find_package(CGAL QUIET)
if(OPENVDB_LIBRARY AND OPENVDB_INCLUDE_DIR AND CGAL_FOUND AND TARGET arteria_distance)
  add_executable(sdf_bench sdf_bench.cpp)
  target_include_directories(sdf_bench PRIVATE ${OPENVDB_INCLUDE_DIR})
  target_link_libraries(sdf_bench PRIVATE arteria_distance CGAL::CGAL ${OPENVDB_LIBRARY} ${IMATH_LIBRARY} TBB::tbb)
  set_target_properties(sdf_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
else()
  message(STATUS "sdf_bench: OpenVDB or CGAL not found, benchmark not built")
endif()
