# fsi: the models the filter drives. Now the fast quasi-static tube wall model; next the 3D
# fluid-structure solver. Models implement assimilation::Model.
add_library(arteria_fsi pressure_table.cpp tube_wall_model.cpp)
target_link_libraries(arteria_fsi PUBLIC arteria_core arteria_assimilation arteria_distance)

arteria_add_tests(arteria_fsi pressure_table_test.cpp tube_wall_model_test.cpp)
if(TARGET arteria_fsi_tests)
  target_link_libraries(arteria_fsi_tests PRIVATE arteria_phantom)  # its file formats, as oracle
endif()
