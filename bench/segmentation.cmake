# Segmentation timing: bench/segmentation.sh runs arteria-phantom and arteria-segment (no
# benchmark executable of its own) and elastix/transformix as the peer for the per-frame
# registrations; `cmake --build . --target bench_segmentation` runs it.
if(TARGET arteria-segment AND TARGET arteria-phantom)
  add_custom_target(bench_segmentation
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/segmentation.sh ${CMAKE_BINARY_DIR}/bin
            ${CMAKE_BINARY_DIR}/bench/segmentation
    DEPENDS arteria-segment arteria-phantom USES_TERMINAL)
endif()
