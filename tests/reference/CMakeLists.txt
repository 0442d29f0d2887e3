# Stored reference numbers (tests/reference/*.json, written by reference.py): plate forces of a
# small PD grain and the density curve of a small die compaction, compared exactly (see
# reference.py for the provenance each file records and why no tolerance is needed).
# After an intended change: python3 tests/reference/reference.py write build/bin/mpdem CASE
foreach(case pd_plate_forces dem_density)
  add_test(NAME reference.${case}
           COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/reference.py check ${MPDEM_EXE} ${case})
  set_tests_properties(reference.${case} PROPERTIES TIMEOUT 300 PROCESSORS 2 LABELS reference)
endforeach()
