# arteria-mesh: fluid and wall volume meshes from a segmented surface.
if(TARGET arteria_meshing)
  arteria_add_tool(mesh mesh_main.cpp arteria_meshing)
endif()
