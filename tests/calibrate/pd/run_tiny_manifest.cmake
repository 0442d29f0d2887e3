# Runs the tiny pd manifest through the mpdem executable in a fresh directory and checks that
# it succeeds and that `mpdem show` lists both loading cases.
file(REMOVE_RECURSE ${WORK_DIR})
file(MAKE_DIRECTORY ${WORK_DIR})
configure_file(${MANIFEST} ${WORK_DIR}/tiny_pd.json COPYONLY)
execute_process(COMMAND ${MPDEM_EXE} run tiny_pd.json WORKING_DIRECTORY ${WORK_DIR}
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "mpdem run failed (${rc}):\n${out}\n${err}")
endif()
execute_process(COMMAND ${MPDEM_EXE} show tiny_pd.json WORKING_DIRECTORY ${WORK_DIR}
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "mpdem show failed (${rc}):\n${out}\n${err}")
endif()
foreach(label uniaxial triaxial)
  string(FIND "${out}" "${label}" at)
  if(at EQUAL -1)
    message(FATAL_ERROR "mpdem show does not mention case ${label}:\n${out}")
  endif()
endforeach()
