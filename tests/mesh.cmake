# arteria-mesh end to end: analytic cylinder (volumes, interface, thickness, regions), a
# phantom truth surface, an arteria-segment surface of the phantom, bad input. Oracles
# read the outputs with meshio and h5py.
if(TARGET arteria-mesh)
  set(mesh_modes cylinder badinput)
  if(TARGET arteria-phantom)
    list(APPEND mesh_modes phantom)
    if(TARGET arteria-segment)
      list(APPEND mesh_modes segment)  # mesh_e2e.sh finds arteria-segment beside arteria-mesh
    endif()
  endif()
  foreach(mode ${mesh_modes})
    add_test(NAME mesh_${mode}
             COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/mesh_e2e.sh ${mode} $<TARGET_FILE:arteria-mesh>
                     $<TARGET_FILE_DIR:arteria-mesh>/arteria-phantom ${ARTERIA_TEST_PYTHON}
                     ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/mesh_${mode})
    set_tests_properties(mesh_${mode} PROPERTIES TIMEOUT 300 LABELS mesh)
  endforeach()
endif()
