# arteria-phantom and arteria-pvtest end to end: truth consistency, image vs truth, noise
# and bias statistics, the pressure-volume reference, determinism, bad input.
foreach(mode default determinism seed curved badinput)
  add_test(NAME phantom_${mode}
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/phantom_e2e.sh ${mode}
                   $<TARGET_FILE:arteria-phantom> $<TARGET_FILE:arteria-pvtest>
                   ${ARTERIA_TEST_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/oracles/phantom_check.py
                   ${CMAKE_CURRENT_BINARY_DIR}/phantom_${mode})
  set_tests_properties(phantom_${mode} PROPERTIES TIMEOUT 300 LABELS phantom)
endforeach()
