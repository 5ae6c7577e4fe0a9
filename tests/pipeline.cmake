# Images to stiffness end to end: phantom -> segment -> estimate, E per region within 10%
# of the truth and the strapped (stiffest) region found stiffest (issue 7). Measured on the
# default phantom: -0.9%, -1.7%, +0.5%, -1.9%, -2.7% (docs/assimilation.md).
if(TARGET arteria-estimate AND TARGET arteria-segment AND TARGET arteria-phantom)
  add_test(NAME pipeline_images_to_stiffness
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/pipeline_e2e.sh ${CMAKE_BINARY_DIR}/bin ${ARTERIA_TEST_PYTHON}
            ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/pipeline 0.1)
  set_tests_properties(pipeline_images_to_stiffness PROPERTIES TIMEOUT 900)
endif()
