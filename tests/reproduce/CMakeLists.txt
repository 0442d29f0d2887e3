# reproduce, drift and report extraction through the real CLI (issue 4 "Lock, reproduce,
# drift", issue 6 "Report"). cli_tests.sh drives $MPDEM on small util.sleep manifests and
# a synthetic fit summary.
foreach(t reproduce_identical reproduce_tampered drift_own_and_perturbed drift_bad_input report_files)
  add_test(NAME reproduce.${t} COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli_tests.sh ${t})
  set_tests_properties(reproduce.${t} PROPERTIES ENVIRONMENT "MPDEM=${MPDEM_EXE}" TIMEOUT 120)
endforeach()
# TMPHARNESS
add_executable(zz_tmp_harness zz_tmp_harness.cpp)
target_include_directories(zz_tmp_harness PRIVATE ${MPDEM_SOURCE_DIR}/engine/src)
target_link_libraries(zz_tmp_harness PRIVATE mpdem::engine mpdem::calibrate mpdem::validate CLI11::CLI11)
