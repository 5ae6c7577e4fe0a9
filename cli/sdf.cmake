arteria_add_tool(sdf sdf_main.cpp arteria_distance)
