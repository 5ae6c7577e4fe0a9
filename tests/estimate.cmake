# arteria-estimate end to end: phantom truth surfaces → stiffness per region (the filter and
# the wall model against the phantom's own E), the output contract, engines agreeing bit for
# bit, checkpoint restart, and bad input.
if(TARGET arteria-estimate AND TARGET arteria-phantom)
  foreach(mode truth engines restart badinput)
    add_test(NAME estimate_${mode}
             COMMAND ${ARTERIA_TEST_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/estimate_e2e.py ${mode}
                     ${CMAKE_BINARY_DIR}/bin ${CMAKE_CURRENT_BINARY_DIR}/estimate_${mode})
    set_tests_properties(estimate_${mode} PROPERTIES TIMEOUT 300 LABELS estimate)
  endforeach()
endif()
