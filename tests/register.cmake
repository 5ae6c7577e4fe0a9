# arteria-register end to end: synthetic oblique pair (accuracy, --points vs the dense
# field, apply reproduces the outputs), a real T1 from python3-nibabel pulled back through
# a known field with a bias, bad input, and a registration that loses its overlap. Oracles: nibabel + scipy.
if(TARGET arteria-register)
  foreach(mode synthetic real badinput failure)
    add_test(NAME register_${mode}
             COMMAND ${ARTERIA_TEST_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/register_e2e.py ${mode}
                     $<TARGET_FILE:arteria-register> ${CMAKE_CURRENT_BINARY_DIR}/register_${mode})
    set_tests_properties(register_${mode} PROPERTIES TIMEOUT 300 LABELS register)
  endforeach()
endif()
