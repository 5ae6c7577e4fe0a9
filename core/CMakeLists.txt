# core: images, meshes, IO, errors, logging, progress. The only library every stage shares.
# Sources are globbed so that adding foo.cpp / foo_test.cpp needs no edit here.
file(GLOB core_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(FILTER core_sources EXCLUDE REGEX "_(test|fuzz)\\.cpp$")
file(GLOB core_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)

add_library(arteria_core ${core_sources})
target_include_directories(arteria_core PUBLIC ${PROJECT_SOURCE_DIR} ${HDF5_C_INCLUDE_DIRS})
target_link_libraries(arteria_core
  PUBLIC Eigen3::Eigen spdlog::spdlog fmt::fmt nlohmann_json::nlohmann_json TBB::tbb
  PRIVATE nifti::nifti2 ZLIB::ZLIB ${HDF5_C_LIBRARIES})
target_compile_definitions(arteria_core PUBLIC SPDLOG_FMT_EXTERNAL)

# OpenCV (plot.cpp only). Debian 12's libopencv-*-dev ship no CMake config without the
# full libopencv-dev, so find the three modules directly.
find_path(OPENCV_INCLUDE_DIR opencv2/core.hpp PATH_SUFFIXES opencv4 REQUIRED)
find_library(OPENCV_CORE_LIBRARY opencv_core REQUIRED)
find_library(OPENCV_IMGPROC_LIBRARY opencv_imgproc REQUIRED)
find_library(OPENCV_IMGCODECS_LIBRARY opencv_imgcodecs REQUIRED)
target_include_directories(arteria_core SYSTEM PRIVATE ${OPENCV_INCLUDE_DIR})
target_link_libraries(arteria_core PRIVATE ${OPENCV_IMGCODECS_LIBRARY} ${OPENCV_IMGPROC_LIBRARY}
                      ${OPENCV_CORE_LIBRARY})

if(core_tests)
  arteria_add_tests(arteria_core ${core_tests})
endif()
