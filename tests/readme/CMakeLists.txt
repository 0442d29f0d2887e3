# Every command the README shows is executed (see run_readme_commands.sh for the two
# documented substitutions).
add_test(NAME readme_commands
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/run_readme_commands.sh ${MPDEM_SOURCE_DIR} ${MPDEM_EXE})
set_tests_properties(readme_commands PROPERTIES TIMEOUT 900 RUN_SERIAL TRUE)
add_test(NAME readme_stage_reference_current
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/check_stages_doc.sh ${MPDEM_SOURCE_DIR} ${MPDEM_EXE})
