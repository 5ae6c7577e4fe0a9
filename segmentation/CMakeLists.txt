# segmentation: template -> reference -> every frame, one surface per frame (METHOD.md §2).
# OpenCV (overlay pictures) has no CMake package on Debian 12; found by hand.
find_path(ARTERIA_OPENCV_INCLUDE_DIR opencv2/core.hpp PATH_SUFFIXES opencv4 REQUIRED)
foreach(component core imgproc imgcodecs)
  find_library(ARTERIA_OPENCV_${component} opencv_${component} REQUIRED)
endforeach()

add_library(arteria_segmentation
  cylinder_template.cpp surface_check.cpp radius_profile.cpp overlay.cpp surface_refine.cpp
  segment_series.cpp static_segmentation.cpp temporal_rank.cpp)
# CGAL: isotropic remeshing of the static mode's lumen surface.
find_package(CGAL REQUIRED)
target_link_libraries(arteria_segmentation PUBLIC arteria_core arteria_registration arteria_distance
  PRIVATE CGAL::CGAL ${ARTERIA_OPENCV_core} ${ARTERIA_OPENCV_imgproc} ${ARTERIA_OPENCV_imgcodecs})
# SYSTEM: OpenCV 4.6's headers warn under C++20 (enum arithmetic); not ours to fix.
target_include_directories(arteria_segmentation SYSTEM PRIVATE ${ARTERIA_OPENCV_INCLUDE_DIR})

arteria_add_tests(arteria_segmentation
  cylinder_template_test.cpp surface_check_test.cpp radius_profile_test.cpp overlay_test.cpp
  segment_series_test.cpp surface_refine_test.cpp static_segmentation_test.cpp
  temporal_rank_test.cpp)
# The tests score segmentations against the phantom's closed-form truth.
if(TARGET arteria_segmentation_tests)
  target_link_libraries(arteria_segmentation_tests PRIVATE arteria_phantom
    ${ARTERIA_OPENCV_core} ${ARTERIA_OPENCV_imgcodecs})
  target_include_directories(arteria_segmentation_tests SYSTEM PRIVATE ${ARTERIA_OPENCV_INCLUDE_DIR})
endif()
