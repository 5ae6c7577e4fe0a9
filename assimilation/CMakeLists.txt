# assimilation: the ROUKF, the model interface, ensemble engines (serial, TBB threads, MPI),
# and Verdandi's ClampedBar as a test model.
add_library(arteria_assimilation
  sigma_points.cpp model.cpp ensemble.cpp roukf.cpp roukf_checkpoint.cpp clamped_bar.cpp)
target_link_libraries(arteria_assimilation PUBLIC arteria_core)

set(ARTERIA_HAVE_MPI OFF)
if(ARTERIA_WITH_MPI)
  find_package(MPI COMPONENTS C)
  if(MPI_C_FOUND)
    set(ARTERIA_HAVE_MPI ON)
    target_sources(arteria_assimilation PRIVATE ensemble_mpi.cpp)
    target_link_libraries(arteria_assimilation PUBLIC MPI::MPI_C)
    # The C API only: OpenMPI's deprecated C++ bindings would need libmpi_cxx.
    target_compile_definitions(arteria_assimilation PUBLIC ARTERIA_HAVE_MPI OMPI_SKIP_MPICXX=1
                               MPICH_SKIP_MPICXX=1)
  else()
    message(STATUS "assimilation: MPI not found, building without the MPI engine")
  endif()
endif()

if(ARTERIA_BUILD_TESTS)
  arteria_add_tests(arteria_assimilation
    sigma_points_test.cpp roukf_test.cpp ensemble_test.cpp clamped_bar_test.cpp
    checkpoint_test.cpp)
  target_compile_definitions(arteria_assimilation_tests PRIVATE
    ARTERIA_ASSIMILATION_TESTDATA="${CMAKE_CURRENT_SOURCE_DIR}/testdata")

  # The same estimation run by every engine, printed as hex doubles: the MPI run (2 ranks)
  # must match the serial one bit for bit.
  add_executable(assimilation_engine_check engine_check.cpp)
  target_link_libraries(assimilation_engine_check PRIVATE arteria_assimilation)
  set_target_properties(assimilation_engine_check PROPERTIES
    RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  if(ARTERIA_HAVE_MPI)
    add_test(NAME assimilation.mpi_engine_bit_identical
      COMMAND ${CMAKE_COMMAND}
        -DCHECK=$<TARGET_FILE:assimilation_engine_check>
        -DMPIEXEC=${MPIEXEC_EXECUTABLE}
        -DOUT=${CMAKE_CURRENT_BINARY_DIR}/engine_check
        -P ${CMAKE_CURRENT_SOURCE_DIR}/mpi_identity_test.cmake)
    set_tests_properties(assimilation.mpi_engine_bit_identical PROPERTIES TIMEOUT 120)
  endif()
endif()
