# arteria-mesh end to end: analytic cylinder (volumes, interface, thickness, regions), a
# phantom truth surface, bad input. Oracles read the outputs with meshio and h5py.
if(TARGET arteria-mesh)
  foreach(mode cylinder phantom badinput)
    add_test(NAME mesh_${mode}
             COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/mesh_e2e.sh ${mode} $<TARGET_FILE:arteria-mesh>
                     $<IF:$<TARGET_EXISTS:arteria-phantom>,$<TARGET_FILE_DIR:arteria-mesh>/arteria-phantom,none>
                     ${ARTERIA_TEST_PYTHON} ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/mesh_${mode})
    set_tests_properties(mesh_${mode} PROPERTIES TIMEOUT 300 LABELS mesh)
  endforeach()
endif()
