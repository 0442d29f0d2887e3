# The bad-input corpus (run.sh): every case refused with exit 2, one line, cache unchanged.
add_test(NAME bad_input.corpus COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/run.sh $<TARGET_FILE:mpdem>)
set_tests_properties(bad_input.corpus PROPERTIES TIMEOUT 300 LABELS cli)
