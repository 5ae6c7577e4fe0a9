# NIfTI series IO timing, run by bench/image_io.sh against nibabel.
add_executable(image_io_bench ${CMAKE_CURRENT_SOURCE_DIR}/image_io_bench.cpp)
target_link_libraries(image_io_bench PRIVATE arteria_core)
