# registration_solver_bench: CHOLMOD against PCG on the level sizes that occur (Google
# Benchmark). bench/registration.sh runs the accuracy/speed comparison with the peers.
if(TARGET arteria_registration)
  add_executable(registration_solver_bench registration_solver_bench.cpp)
  target_include_directories(registration_solver_bench PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(registration_solver_bench PRIVATE arteria_registration benchmark::benchmark)
endif()
