# Runs the tiny pd manifest through the mpdem executable in a fresh directory and checks that
# it succeeds with both loading cases computed as tasks of their own.
file(REMOVE_RECURSE ${WORK_DIR})
file(MAKE_DIRECTORY ${WORK_DIR})
configure_file(${MANIFEST} ${WORK_DIR}/tiny_pd.json COPYONLY)
execute_process(COMMAND ${MPDEM_EXE} run tiny_pd.json --json WORKING_DIRECTORY ${WORK_DIR}
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "mpdem run failed (${rc}):\n${out}\n${err}")
endif()
# Both loading cases ran as tasks of their own and were computed (not failed or skipped).
foreach(label uniaxial triaxial)
  string(REGEX MATCH "\"label\":\"[a-z_]+\\[case=${label}\\]\"[^}]*\"status\":\"computed\"" hit "${out}")
  if(hit STREQUAL "")
    message(FATAL_ERROR "mpdem run --json does not show case ${label} computed:\n${out}\n${err}")
  endif()
endforeach()
