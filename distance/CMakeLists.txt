# distance: exact signed distance to triangle surfaces (BVH, winding numbers,
# pseudonormals), distance volumes of meshes and label images (exact EDT), and the
# mesh-to-mesh observation operator of the assimilation.
find_package(CGAL REQUIRED)

add_library(arteria_distance
  mesh_distance.cpp
  distance_volume.cpp
  label_distance.cpp
  surface_distance.cpp)
target_link_libraries(arteria_distance PUBLIC arteria_core PRIVATE CGAL::CGAL TBB::tbb)
# Lets GCC keep the SIMD lanes' square roots and comparisons in vector instructions (it
# otherwise splits them lane by lane to set errno and to keep the exception flags of quiet
# comparisons). Neither changes a result: no rounding or reassociation is involved.
target_compile_options(arteria_distance PRIVATE -fno-math-errno -fno-trapping-math)

arteria_add_tests(arteria_distance
  mesh_distance_test.cpp
  cgal_oracle_test.cpp
  distance_volume_test.cpp
  label_distance_test.cpp
  surface_distance_test.cpp)
if(TARGET arteria_distance_tests)
  target_link_libraries(arteria_distance_tests PRIVATE CGAL::CGAL)
endif()
