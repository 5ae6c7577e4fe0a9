# End-to-end tests of arteria-sdf (analytic distances, scipy EDT, bad input -> exit 2).
if(TARGET arteria-sdf)
  add_test(NAME sdf_cli
           COMMAND ${ARTERIA_TEST_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/sdf_cli.py
                   $<TARGET_FILE_DIR:arteria-sdf> ${CMAKE_CURRENT_BINARY_DIR}/sdf_cli)
  set_tests_properties(sdf_cli PROPERTIES TIMEOUT 300)
endif()
