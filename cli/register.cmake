# arteria-register: ShIRT-like registration and its `apply` subcommand.
arteria_add_tool(register register_main.cpp arteria_registration)
