# Integration tests through the real CLI: each script gets the mpdem executable as its first
# argument and works in a fresh temporary directory (see lib.sh).
set(MPDEM_CLI_TESTS
  cached_rerun change_param kill_resume concurrent_runs verify_repair crash_timeout
  user_errors lock_file inspect_export bench_engine bench_dem simd_variants progress_eta
  integrity index_damage gc_during_run disk_full output_paths kill_random subpipelines
  subpipeline_failures)
foreach(name ${MPDEM_CLI_TESTS})
  add_test(NAME cli.${name} COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/${name}.sh $<TARGET_FILE:mpdem>)
  set_tests_properties(cli.${name} PROPERTIES TIMEOUT 120 LABELS cli)
endforeach()
# Two tasks at once (see tests/CMakeLists.txt).
set_tests_properties(cli.kill_random cli.gc_during_run cli.subpipelines cli.subpipeline_failures PROPERTIES PROCESSORS 2)
# Two threads and two LAMMPS ranks (see tests/CMakeLists.txt).
set_tests_properties(cli.bench_dem PROPERTIES PROCESSORS 2)
# Status 77: a SIMD variant this CPU cannot run was not compared (reported as skipped).
set_tests_properties(cli.simd_variants PROPERTIES SKIP_RETURN_CODE 77)
