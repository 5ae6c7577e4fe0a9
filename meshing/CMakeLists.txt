# meshing: fluid and wall volume meshes of a vessel from a segmented surface (CGAL for
# surface preparation, gmsh for tetrahedra and the extruded wall).
find_package(CGAL REQUIRED)
# libgmsh-dev 4.8 (Debian) ships no CMake config.
find_path(GMSH_INCLUDE_DIR gmsh.h REQUIRED)
find_library(GMSH_LIBRARY gmsh REQUIRED)

add_library(arteria_meshing vessel_surface.cpp volume_mesh.cpp)
target_include_directories(arteria_meshing PRIVATE ${GMSH_INCLUDE_DIR})
target_link_libraries(arteria_meshing PUBLIC arteria_core PRIVATE CGAL::CGAL ${GMSH_LIBRARY} TBB::tbb)

arteria_add_tests(arteria_meshing vessel_surface_test.cpp volume_mesh_test.cpp)
