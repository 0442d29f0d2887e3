# Tests of the peridynamic single grain (docs/design.md §3). Closed forms first (test_lps), then the
# plate runs (test_plate_confinement), the stage (test_pd_stage) and, labelled slow, the
# resolution study that data/pd/convergence.md records.
add_executable(test_pd test_plates.cpp test_lps.cpp test_plate_confinement.cpp test_step_solver.cpp test_pd_stage.cpp)
target_link_libraries(test_pd PRIVATE mpdem::calibrate GTest::gtest_main mpdem_warnings)
target_include_directories(test_pd PRIVATE ${MPDEM_SOURCE_DIR}/calibrate/src)
gtest_discover_tests(test_pd TEST_PREFIX "pd." TEST_FILTER "-*Threads*" DISCOVERY_TIMEOUT 60
                     PROPERTIES LABELS "pd")
gtest_discover_tests(test_pd TEST_PREFIX "pd." TEST_FILTER "*Threads*" DISCOVERY_TIMEOUT 60
                     PROPERTIES LABELS "pd" PROCESSORS 2)

# Resolution study and full-size runs: `ctest -L slow`. Prints the table of data/pd/convergence.md.
add_executable(test_pd_slow test_pd_slow.cpp)
target_link_libraries(test_pd_slow PRIVATE mpdem::calibrate GTest::gtest_main mpdem_warnings)
gtest_discover_tests(test_pd_slow TEST_PREFIX "pd_slow." DISCOVERY_TIMEOUT 60
                     PROPERTIES LABELS "slow;pd" TIMEOUT 3600 PROCESSORS 2)

# CLI level: a tiny pd manifest through the mpdem executable.
add_test(NAME pd.cli_tiny_manifest
         COMMAND ${CMAKE_COMMAND} -DMPDEM_EXE=${MPDEM_EXE} -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/cli_tiny
                 -DMANIFEST=${CMAKE_CURRENT_SOURCE_DIR}/tiny_pd.json
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/run_tiny_manifest.cmake)
set_tests_properties(pd.cli_tiny_manifest PROPERTIES LABELS "pd")
