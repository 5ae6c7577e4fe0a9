# ctest driver: the MPI engine on 2 ranks must reproduce the serial engine bit for bit.
# -DCHECK=<assimilation_engine_check> -DMPIEXEC=<mpirun> -DOUT=<scratch directory>
file(MAKE_DIRECTORY ${OUT})
execute_process(COMMAND ${CHECK} --engine serial --out ${OUT}/serial.txt RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "serial run failed: ${rc}")
endif()
execute_process(COMMAND ${MPIEXEC} --allow-run-as-root --oversubscribe -np 2
                        ${CHECK} --engine mpi --out ${OUT}/mpi.txt RESULT_VARIABLE rc
                ERROR_VARIABLE log)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "mpirun -np 2 failed: ${rc}\n${log}")
endif()
# Rank 1 must have done real work, or the comparison would only compare serial with serial.
if(NOT log MATCHES "rank 1 ran [1-9][0-9]* particle steps")
  message(FATAL_ERROR "rank 1 propagated no particles:\n${log}")
endif()
message(STATUS "${log}")
execute_process(COMMAND ${CMAKE_COMMAND} -E compare_files ${OUT}/serial.txt ${OUT}/mpi.txt
                RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "MPI and serial estimates differ: ${OUT}/serial.txt vs ${OUT}/mpi.txt")
endif()
file(SIZE ${OUT}/serial.txt size)
message(STATUS "serial and MPI (2 ranks) identical, ${size} bytes compared")

# A model failing on rank 1 must surface on rank 0 as an error naming the rank, not a hang.
execute_process(COMMAND ${MPIEXEC} --allow-run-as-root --oversubscribe -np 2
                        ${CHECK} --engine mpi --out ${OUT}/failing.txt --fail-on-rank 1
                RESULT_VARIABLE rc ERROR_VARIABLE log TIMEOUT 60)
if(rc EQUAL 0 OR NOT log MATCHES "rank 1: failing model: synthetic failure")
  message(FATAL_ERROR "a failure on rank 1 was not reported by rank 0 (rc ${rc}):\n${log}")
endif()
message(STATUS "failure on rank 1 reported: ${log}")
