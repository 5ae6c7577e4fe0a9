# Images to stiffness end to end: phantom -> segment -> estimate, E per region within 10%
# of the truth and the strapped (stiffest) region found stiffest (issue 7). Measured on the
# default phantom (segmentation with its temporal rank step, the blends between region cores
# in no region): -2.5, -3.5, +0.4, -3.5, -5.3% (session 11, with the reference smoothing; session 10
# -2.6, -3.5, +0.7, -3.2, -5.1%; before the phantom's exact cell
# response, the motion smoothing and the pooled wall level -4.5, -5.8, +1.9, -6.1, -6.9%,
# noise draws 1-6 then all within 6.9%; docs/assimilation.md).
if(TARGET arteria-estimate AND TARGET arteria-segment AND TARGET arteria-phantom)
  add_test(NAME pipeline_images_to_stiffness
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/pipeline_e2e.sh ${CMAKE_BINARY_DIR}/bin ${ARTERIA_TEST_PYTHON}
            ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/pipeline 0.1)
  set_tests_properties(pipeline_images_to_stiffness PROPERTIES TIMEOUT 900)
endif()
