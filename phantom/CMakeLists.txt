# phantom: the synthetic in-vitro experiment (tube mechanics, cine MR formation, ground
# truth) and the mechanical pressure-volume reference test.
add_library(arteria_phantom tube_model.cpp mr_image.cpp pressure_volume.cpp phantom.cpp)
target_link_libraries(arteria_phantom PUBLIC arteria_core)

arteria_add_tests(arteria_phantom tube_model_test.cpp mr_image_test.cpp
                  pressure_volume_test.cpp phantom_test.cpp)
