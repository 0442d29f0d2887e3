# MPI executor tests (docs/design.md §7.5), with `mpirun -np 3` on this machine. The driver runs the
# scheduler/cache/executor path of `mpdem run` through the same seam (MpiRunSupport);
# mpi_tests.sh compares MPI and local runs, crash isolation, a killed worker and the rerun, and
# the failure paths: -np 1, every worker lost, a hung worker, --task-timeout, mixed builds.
find_package(MPI REQUIRED COMPONENTS CXX)
add_executable(mpi_run_driver mpi_run_driver.cpp)
target_include_directories(mpi_run_driver PRIVATE ${MPDEM_SOURCE_DIR}/engine/src)
target_link_libraries(mpi_run_driver PRIVATE mpdem::engine mpdem::calibrate mpdem::validate
                      SQLite::SQLite3 CLI11::CLI11 mpdem_warnings)
set(MPI_TEST_ENV "MPIEXEC=${MPIEXEC_EXECUTABLE}" "DRIVER=$<TARGET_FILE:mpi_run_driver>" "MPDEM=${MPDEM_EXE}")
foreach(t same_as_local_sleep same_as_local_pd crash_fails_alone killed_worker_then_rerun start_timeout
          one_rank all_workers_lost hung_worker task_timeout different_versions long_task)
  add_test(NAME engine_mpi.${t}
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/mpi_tests.sh ${t})
  set_tests_properties(engine_mpi.${t} PROPERTIES ENVIRONMENT "${MPI_TEST_ENV}" TIMEOUT 300
                       RUN_SERIAL TRUE)
endforeach()
# The real executable under mpirun (needs `--executor mpi` wired into `mpdem run`).
add_test(NAME engine_mpi.cli_run COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/mpi_cli_test.sh)
set_tests_properties(engine_mpi.cli_run PROPERTIES ENVIRONMENT "${MPI_TEST_ENV}" TIMEOUT 120 RUN_SERIAL TRUE)
# `mpdem bench engine --executor mpi --json` on a tiny sweep: consistent figures, no timing limits.
add_test(NAME engine_mpi.bench_json COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/mpi_bench_test.sh)
set_tests_properties(engine_mpi.bench_json PROPERTIES ENVIRONMENT "${MPI_TEST_ENV}" TIMEOUT 120 RUN_SERIAL TRUE)
