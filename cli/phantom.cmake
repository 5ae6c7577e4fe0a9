# arteria-phantom (synthetic experiment) and arteria-pvtest (mechanical reference test).
arteria_add_tool(phantom phantom_main.cpp arteria_phantom)
arteria_add_tool(pvtest pvtest_main.cpp arteria_phantom)
